#pragma once
// How a frame's camera pose and object transforms go into FrameMsg and come back out: written
// once here so the master's packing and the node's unpacking cannot drift apart (an index
// order swapped on one side would transpose every moving object's matrix).

#include "speculum/common/frustum.h"
#include "speculum/protocol/messages.h"

#include <glm/glm.hpp>

#include <array>

namespace speculum::protocol {

CameraMsg toCameraMsg(const CameraPose& pose);
CameraPose cameraPoseOf(const CameraMsg& camera);

// Column-major: element 4 * c + r is column c, row r (glm's m[c][r]), as ObjectTransformMsg
// documents. Exact: doubles are copied, never converted.
std::array<double, 16> packMatrix(const glm::dmat4& m);
glm::dmat4 unpackMatrix(const std::array<double, 16>& packed);

} // namespace speculum::protocol

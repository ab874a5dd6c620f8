#include "speculum/protocol/frame_packing.h"

#include <cstddef>

namespace speculum::protocol {

CameraMsg toCameraMsg(const CameraPose& pose) {
    CameraMsg m;
    m.position = {pose.position.x, pose.position.y, pose.position.z};
    m.yawDeg = pose.yawDeg;
    m.pitchDeg = pose.pitchDeg;
    m.rollDeg = pose.rollDeg;
    return m;
}

CameraPose cameraPoseOf(const CameraMsg& camera) {
    CameraPose pose;
    pose.position = {camera.position[0], camera.position[1], camera.position[2]};
    pose.yawDeg = camera.yawDeg;
    pose.pitchDeg = camera.pitchDeg;
    pose.rollDeg = camera.rollDeg;
    return pose;
}

std::array<double, 16> packMatrix(const glm::dmat4& m) {
    std::array<double, 16> packed{};
    for (int c = 0; c < 4; ++c) {
        for (int r = 0; r < 4; ++r) {
            packed[static_cast<std::size_t>(c) * 4 + static_cast<std::size_t>(r)] = m[c][r];
        }
    }
    return packed;
}

glm::dmat4 unpackMatrix(const std::array<double, 16>& packed) {
    glm::dmat4 m;
    for (int c = 0; c < 4; ++c) {
        for (int r = 0; r < 4; ++r) {
            m[c][r] = packed[static_cast<std::size_t>(c) * 4 + static_cast<std::size_t>(r)];
        }
    }
    return m;
}

} // namespace speculum::protocol

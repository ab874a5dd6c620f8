#pragma once
// Off-axis (generalised perspective) frusta from screen geometry and eye (Kooima 2008).
// All math in double: the eye and scene may sit 1e5 units from the origin, and single
// precision there loses millimetres. Renderers take camera-relative float matrices.

#include "speculum/common/wall.h"

#include <glm/glm.hpp>

namespace speculum {

// A screen rectangle in some frame: lower-left, lower-right, upper-left corners.
struct ScreenRect {
    glm::dvec3 lowerLeft;
    glm::dvec3 lowerRight;
    glm::dvec3 upperLeft;
};

struct Frustum {
    glm::dmat4 projection; // OpenGL clip space, depth [-1, 1]
    glm::dmat4 view;       // world -> eye-aligned screen frame, eye at origin
    glm::dvec3 eyeWorld;   // eye position in world space
    // view * translate(eyeWorld): rotation only. Rendering uses model matrices made relative to
    // eyeWorld in double, then this, so large world coordinates keep their precision.
    glm::dmat4 viewRotation;
    double left, right, bottom, top, nearPlane, farPlane; // at the near plane
};

// `f` with its near-plane extents set from `extents` (RenderFrustum: tangents in f's eye frame);
// eye, view and depth range kept, projection rebuilt. Contract: left < right, bottom < top.
Frustum withExtents(const Frustum& f, const RenderFrustum& extents);
// The other way: f's extents as tangents (left / near, ...).
RenderFrustum extentsOf(const Frustum& f);

// Frustum through `rect` from `eye`; both in the same frame. Fails (contract) on a degenerate
// rectangle or an eye on the screen plane.
Frustum offAxisFrustum(const ScreenRect& rect, const glm::dvec3& eye, double nearPlane,
                       double farPlane);

// Screen rectangle (rig space) covered by the given wall pixels on a planar screen.
ScreenRect planarPixelRect(const WallConfig& wall, const PixelRect& px);

// Camera pose: rig space -> world space (the camera path moves the whole rig).
struct CameraPose {
    glm::dvec3 position{0.0};
    double yawDeg = 0.0;   // about world +Y, 0 looks down -Z
    double pitchDeg = 0.0; // about the rig's +X
    double rollDeg = 0.0;
    glm::dmat4 rigToWorld() const;
};

// Frustum of wall pixels `px` for the given camera pose.
Frustum tileFrustum(const WallConfig& wall, const PixelRect& px, const CameraPose& camera);
// Frustum of tile `id`.
Frustum tileFrustum(const WallConfig& wall, int tileId, const CameraPose& camera);
// Frustum of the whole wall (the single-render reference).
Frustum wallFrustum(const WallConfig& wall, const CameraPose& camera);

} // namespace speculum

// Generalised perspective projection (Kooima, "Generalized Perspective Projection", 2008).
// Each tile's frustum goes through its own piece of the physical screen from the shared eye,
// so the tiles stitch into exactly the image a single frustum through the whole wall gives.

#include "speculum/common/frustum.h"

#include "speculum/common/check.h"

#include <glm/ext/matrix_clip_space.hpp>
#include <glm/ext/matrix_transform.hpp>
#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <cmath>

namespace speculum {

namespace {

// Screen edges shorter than this cannot give a direction (a 1-pixel tile on a 1 mm-per-pixel
// wall is still 1e-3 m, nine orders above).
constexpr double kMinEdgeLength = 1e-12;
// Eye-to-plane distance below which the frustum is degenerate. Rig coordinates up to ~1e6 m
// round to ~2e-10 m, so 1e-9 m separates "on the plane" from rounding noise while allowing any
// physically meaningful eye (config validation demands > 1e-6 m).
constexpr double kMinEyeDistance = 1e-9;

glm::dvec3 transformPoint(const glm::dmat4& m, const glm::dvec3& p) {
    return glm::dvec3(m * glm::dvec4(p, 1.0));
}

} // namespace

Frustum offAxisFrustum(const ScreenRect& rect, const glm::dvec3& eye, double nearPlane,
                       double farPlane) {
    SPECULUM_CHECK(nearPlane > 0.0 && farPlane > nearPlane && std::isfinite(farPlane))
        << "offAxisFrustum: need 0 < near < far, got near " << nearPlane << ", far " << farPlane;
    const glm::dvec3 right = rect.lowerRight - rect.lowerLeft;
    const glm::dvec3 up = rect.upperLeft - rect.lowerLeft;
    SPECULUM_CHECK(glm::length(right) > kMinEdgeLength && glm::length(up) > kMinEdgeLength)
        << "offAxisFrustum: degenerate screen rectangle";
    const glm::dvec3 vr = glm::normalize(right);
    const glm::dvec3 vu = glm::normalize(up);
    const glm::dvec3 cr = glm::cross(vr, vu);
    SPECULUM_CHECK(glm::length(cr) > kMinEdgeLength)
        << "offAxisFrustum: screen rectangle edges are parallel";
    const glm::dvec3 vn = glm::normalize(cr);

    const glm::dvec3 va = rect.lowerLeft - eye;
    const glm::dvec3 vb = rect.lowerRight - eye;
    const glm::dvec3 vc = rect.upperLeft - eye;
    const double d = -glm::dot(va, vn);
    // Wall config validation rejects such eyes, so reaching this is a programming error.
    SPECULUM_CHECK(d > kMinEyeDistance)
        << "offAxisFrustum: eye is on or behind the screen plane (distance " << d << " m)";

    Frustum f;
    f.nearPlane = nearPlane;
    f.farPlane = farPlane;
    const double scale = nearPlane / d;
    f.left = glm::dot(vr, va) * scale;
    f.right = glm::dot(vr, vb) * scale;
    f.bottom = glm::dot(vu, va) * scale;
    f.top = glm::dot(vu, vc) * scale;
    // Explicit RH / depth [-1, 1] so a GLM_FORCE_DEPTH_ZERO_TO_ONE elsewhere cannot change it.
    f.projection = glm::frustumRH_NO(f.left, f.right, f.bottom, f.top, nearPlane, farPlane);

    // Rows vr, vu, vn: world directions into the screen-aligned frame. Without this the
    // frustum would only be right for screens facing +Z.
    glm::dmat4 m(1.0);
    m[0] = glm::dvec4(vr, 0.0);
    m[1] = glm::dvec4(vu, 0.0);
    m[2] = glm::dvec4(vn, 0.0);
    f.viewRotation = glm::transpose(m);
    f.view = f.viewRotation * glm::translate(glm::dmat4(1.0), -eye);
    f.eyeWorld = eye;
    return f;
}

ScreenRect planarPixelRect(const WallConfig& wall, const PixelRect& px) {
    const PlanarScreen& s = wall.planar;
    const glm::dvec3 n = glm::normalize(s.normal);
    // up x normal is +X for the default (+Y up, +Z normal) screen; up' is `up` projected onto
    // the plane, so a slightly tilted `up` still gives an orthonormal screen frame.
    const glm::dvec3 right = glm::normalize(glm::cross(s.up, n));
    const glm::dvec3 up = glm::cross(n, right);
    // Metres per pixel from screen size over total pixels: scaledDown() keeps the metres.
    const double mx = s.width / wall.totalWidth();
    const double my = s.height / wall.totalHeight();

    ScreenRect r;
    r.lowerLeft = s.center + right * (px.x * mx - s.width / 2.0) +
                  up * (s.height / 2.0 - (px.y + px.height) * my);
    r.lowerRight = r.lowerLeft + right * (px.width * mx);
    r.upperLeft = r.lowerLeft + up * (px.height * my);
    return r;
}

glm::dmat4 CameraPose::rigToWorld() const {
    // Rig coordinates here are relative to the viewer's eye (tileFrustum subtracts wall.eye),
    // so `position` is where the eye is in the world.
    glm::dmat4 m = glm::translate(glm::dmat4(1.0), position);
    m = glm::rotate(m, glm::radians(yawDeg), glm::dvec3(0.0, 1.0, 0.0));
    m = glm::rotate(m, glm::radians(pitchDeg), glm::dvec3(1.0, 0.0, 0.0));
    m = glm::rotate(m, glm::radians(rollDeg), glm::dvec3(0.0, 0.0, 1.0));
    return m;
}

Frustum tileFrustum(const WallConfig& wall, const PixelRect& px, const CameraPose& camera) {
    SPECULUM_CHECK(wall.screenType == ScreenType::Planar)
        << "tileFrustum: only planar screens are supported so far (dome projection is not "
           "implemented yet)";
    const ScreenRect rig = planarPixelRect(wall, px);
    // Rotate eye-relative corners only and add camera.position to the view afterwards: going
    // through world coordinates of 1e5 m and subtracting the eye again would cost ~1e-11 m in
    // the frustum extents, so the frustum would depend on where the camera is.
    const glm::dmat4 rotation =
        CameraPose{glm::dvec3(0.0), camera.yawDeg, camera.pitchDeg, camera.rollDeg}.rigToWorld();
    ScreenRect eyeRelative;
    eyeRelative.lowerLeft = transformPoint(rotation, rig.lowerLeft - wall.eye);
    eyeRelative.lowerRight = transformPoint(rotation, rig.lowerRight - wall.eye);
    eyeRelative.upperLeft = transformPoint(rotation, rig.upperLeft - wall.eye);
    Frustum f = offAxisFrustum(eyeRelative, glm::dvec3(0.0), wall.nearPlane, wall.farPlane);
    // Same as offAxisFrustum on the world-space rectangle from camera.rigToWorld().
    f.eyeWorld = camera.position;
    f.view = f.viewRotation * glm::translate(glm::dmat4(1.0), -camera.position);
    return f;
}

Frustum tileFrustum(const WallConfig& wall, int tileId, const CameraPose& camera) {
    return tileFrustum(wall, wall.tileRect(tileId), camera);
}

Frustum wallFrustum(const WallConfig& wall, const CameraPose& camera) {
    return tileFrustum(wall, PixelRect{0, 0, wall.totalWidth(), wall.totalHeight()}, camera);
}

Frustum withExtents(const Frustum& f, const RenderFrustum& e) {
    SPECULUM_CHECK(e.left < e.right && e.bottom < e.top)
        << "withExtents: extents [" << e.left << ", " << e.right << "] x [" << e.bottom << ", "
        << e.top << "]";
    Frustum out = f;
    out.left = e.left * f.nearPlane;
    out.right = e.right * f.nearPlane;
    out.bottom = e.bottom * f.nearPlane;
    out.top = e.top * f.nearPlane;
    out.projection =
        glm::frustumRH_NO(out.left, out.right, out.bottom, out.top, out.nearPlane, out.farPlane);
    return out;
}

RenderFrustum extentsOf(const Frustum& f) {
    return {f.left / f.nearPlane, f.right / f.nearPlane, f.bottom / f.nearPlane,
            f.top / f.nearPlane};
}

} // namespace speculum

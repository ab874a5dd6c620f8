#include "speculum/display/dome_projection.h"

#include <glm/gtc/matrix_transform.hpp>

#include <cmath>
#include <limits>

namespace speculum::display {

Expected<DomeProjection> domeProjection(const WallConfig& wall, int tileId,
                                        const ProjectorModel& projector) {
    SPECULUM_CHECK(wall.screenType == ScreenType::Dome) << "domeProjection: not a dome wall";
    SPECULUM_CHECK(tileId >= 0 && tileId < wall.nodeCount()) << "domeProjection: tile " << tileId;
    SPECULUM_CHECK(projector.intrinsics().width == wall.tileWidth &&
                   projector.intrinsics().height == wall.tileHeight)
        << "domeProjection: projector " << projector.intrinsics().width << "x"
        << projector.intrinsics().height << " for " << wall.tileWidth << "x" << wall.tileHeight
        << " tiles";
    const DomeModel dome = makeDomeModel(wall);
    const int w = wall.tileWidth;
    const int h = wall.tileHeight;
    // The patch: a grid over the projector's image, borders included (where the extremes are).
    constexpr int kSamples = 33;
    std::vector<glm::dvec3> patch;
    for (int j = 0; j < kSamples; ++j) {
        for (int i = 0; i < kSamples; ++i) {
            glm::dvec2 px(-0.5 + w * i / double(kSamples - 1), -0.5 + h * j / double(kSamples - 1));
            if (auto p = projector.screenPoint(dome, px)) {
                patch.push_back(*p);
            }
        }
    }
    if (patch.size() < 3) {
        return makeError("domeProjection: projector " + std::to_string(tileId) +
                         " does not light the dome");
    }
    DomeProjection out;
    out.rigFrustum = domeTileFrustum(wall, dome, patch, wall.eye);
    // A real projector sits a little off its nominal pose; its true patch must still fall
    // inside the frustum the node renders, or a calibrated table has nothing to fetch at the
    // patch's rim. 4 % on each side covers the rig's pose errors (0.5 deg ~ 1.5 % of the field).
    constexpr double kMargin = 0.04;
    Frustum& f = out.rigFrustum;
    const double cx = 0.5 * (f.left + f.right), cy = 0.5 * (f.bottom + f.top);
    const double hx = 0.5 * (f.right - f.left) * (1.0 + kMargin);
    const double hy = 0.5 * (f.top - f.bottom) * (1.0 + kMargin);
    f.left = cx - hx;
    f.right = cx + hx;
    f.bottom = cy - hy;
    f.top = cy + hy;
    f.projection = glm::frustum(f.left, f.right, f.bottom, f.top, f.nearPlane, f.farPlane);
    const glm::dmat4 clipFromRig = out.rigFrustum.projection * out.rigFrustum.view;
    out.warp = WarpLut{w, h, std::vector<float>(static_cast<size_t>(w) * h * 3)};
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            float* t = out.warp.at(x, y);
            t[0] = t[1] = nan;
            t[2] = 0.0f;
            auto p = projector.screenPoint(dome, glm::dvec2(x, y));
            if (!p) {
                continue; // off the dome: black
            }
            glm::dvec4 clip = clipFromRig * glm::dvec4(*p, 1.0);
            if (!(clip.w > 0.0)) {
                continue;
            }
            double u = 0.5 * (clip.x / clip.w + 1.0);
            double v = 0.5 * (1.0 - clip.y / clip.w);
            t[0] = static_cast<float>(u);
            t[1] = static_cast<float>(v);
            // The frustum bounds the sampled patch; pixels between samples can sit a hair
            // outside it, where the lookup clamps to the edge: still the right colour.
            constexpr double kEdge = 1e-3;
            bool inside = u > -kEdge && u < 1.0 + kEdge && v > -kEdge && v < 1.0 + kEdge;
            t[2] = inside ? 1.0f : 0.0f;
            out.confidentPixels += inside;
        }
    }
    return out;
}

Expected<DomeProjection> nominalDomeProjection(const WallConfig& wall, int tileId) {
    return domeProjection(wall, tileId, nominalDomeProjector(wall, makeDomeModel(wall), tileId));
}

Frustum rigFrustumToWorld(const Frustum& rig, const CameraPose& camera) {
    // p_world = camera.position + R (p_rig - eye): the eye goes to the camera position.
    const glm::dmat4 rotation =
        CameraPose{glm::dvec3(0.0), camera.yawDeg, camera.pitchDeg, camera.rollDeg}.rigToWorld();
    Frustum f = rig;
    f.viewRotation = rig.viewRotation * glm::transpose(rotation);
    f.eyeWorld = camera.position;
    f.view = f.viewRotation * glm::translate(glm::dmat4(1.0), -camera.position);
    return f;
}

} // namespace speculum::display

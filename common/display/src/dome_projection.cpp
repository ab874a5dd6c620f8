#include "speculum/display/dome_projection.h"

#include <glm/gtc/matrix_transform.hpp>

#include <algorithm>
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
    // patch's rim. 4 % on each side covers the rig's pose errors (0.5 deg ~ 1.5 % of the field);
    // larger ones are what the calibration's re-fitted render_frustum is for.
    constexpr double kMargin = 0.04;
    const RenderFrustum e = extentsOf(out.rigFrustum);
    const double cx = 0.5 * (e.left + e.right), cy = 0.5 * (e.bottom + e.top);
    const double hx = 0.5 * (e.right - e.left) * (1.0 + kMargin);
    const double hy = 0.5 * (e.top - e.bottom) * (1.0 + kMargin);
    out.rigFrustum = withExtents(out.rigFrustum, {cx - hx, cx + hx, cy - hy, cy + hy});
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

WarpLut warpInFrustum(const WarpLut& lut, const Frustum& from, const Frustum& to,
                      FrustumEdge edge) {
    // Both frusta share the eye: only the projection onto the near plane changes.
    const glm::dmat4 unproject = glm::inverse(from.projection * from.view);
    const glm::dmat4 clipFromRig = to.projection * to.view;
    WarpLut out = lut;
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int y = 0; y < lut.height; ++y) {
        for (int x = 0; x < lut.width; ++x) {
            const float* in = lut.at(x, y);
            float* o = out.at(x, y);
            bool ok = in[2] > 0.0f && !std::isnan(in[0]) && !std::isnan(in[1]);
            if (ok) {
                const glm::dvec4 far =
                    unproject * glm::dvec4(2.0 * in[0] - 1.0, 1.0 - 2.0 * in[1], 1.0, 1.0);
                const glm::dvec4 clip = clipFromRig * glm::dvec4(glm::dvec3(far) / far.w, 1.0);
                ok = clip.w > 0.0;
                if (ok) {
                    o[0] = static_cast<float>(0.5 * (clip.x / clip.w + 1.0));
                    o[1] = static_cast<float>(0.5 * (1.0 - clip.y / clip.w));
                    ok = edge == FrustumEdge::Keep ||
                         (o[0] >= 0.0f && o[0] <= 1.0f && o[1] >= 0.0f && o[1] <= 1.0f);
                }
            }
            if (!ok) {
                o[0] = o[1] = nan;
                o[2] = 0.0f;
            }
        }
    }
    return out;
}

Frustum renderFrustum(const WallConfig& wall, int tileId, const Frustum& nominal) {
    for (const ProjectorConfig& p : wall.projectors) {
        if (p.id == tileId && p.renderFrustum) {
            return withExtents(nominal, *p.renderFrustum);
        }
    }
    return nominal;
}

std::optional<Frustum> boundingRenderFrustum(const WarpLut& table, const Frustum& tableFrustum,
                                             const Frustum& nominal, double marginPx) {
    const glm::dmat4 unproject = glm::inverse(tableFrustum.projection * tableFrustum.view);
    // Lines of sight within ~0.06 degrees of the nominal view plane cannot be held by a frustum
    // of that axis at any finite extent; they are left out (and stay black).
    constexpr double kMinDepth = 1e-3;
    double xMin = std::numeric_limits<double>::infinity(), xMax = -xMin;
    double yMin = xMin, yMax = -xMin;
    for (int y = 0; y < table.height; ++y) {
        for (int x = 0; x < table.width; ++x) {
            const float* t = table.at(x, y);
            if (!(t[2] > 0.0f) || std::isnan(t[0]) || std::isnan(t[1])) {
                continue;
            }
            const glm::dvec4 far =
                unproject * glm::dvec4(2.0 * t[0] - 1.0, 1.0 - 2.0 * t[1], 1.0, 1.0);
            const glm::dvec3 d =
                glm::dvec3(nominal.view * glm::dvec4(glm::dvec3(far) / far.w, 1.0));
            const double depth = -d.z;
            if (!(depth > kMinDepth * glm::length(d))) {
                continue;
            }
            xMin = std::min(xMin, d.x / depth);
            xMax = std::max(xMax, d.x / depth);
            yMin = std::min(yMin, d.y / depth);
            yMax = std::max(yMax, d.y / depth);
        }
    }
    if (!(xMax > xMin && yMax > yMin)) {
        return std::nullopt;
    }
    const double mx = marginPx * (xMax - xMin) / table.width;
    const double my = marginPx * (yMax - yMin) / table.height;
    return withExtents(nominal, {xMin - mx, xMax + mx, yMin - my, yMax + my});
}

} // namespace speculum::display

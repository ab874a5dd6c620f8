#include "eye_screen.h"

#include "speculum/calibration/eye_view.h"
#include "speculum/common/check.h"
#include "speculum/common/color.h"
#include "speculum/common/cube_map.h"
#include "speculum/display/dome_projection.h"
#include "speculum/display/projector_calibration.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <sstream>

namespace speculum::eval::detail {

namespace {

// Bilinear in linear light between pixel centres, clamped to the edge (the faces are rendered
// a little wider than 90 degrees, so the clamp never reaches content that matters).
glm::dvec3 sampleLinear(const ImageRGBF& img, double x, double y) {
    x = std::clamp(x, 0.0, static_cast<double>(img.width - 1));
    y = std::clamp(y, 0.0, static_cast<double>(img.height - 1));
    const int x0 = std::min(static_cast<int>(x), img.width - 1);
    const int y0 = std::min(static_cast<int>(y), img.height - 1);
    const int x1 = std::min(x0 + 1, img.width - 1);
    const int y1 = std::min(y0 + 1, img.height - 1);
    const double tx = x - x0, ty = y - y0;
    auto at = [&img](int px, int py) {
        const float* p = &img.pixels[(static_cast<size_t>(py) * static_cast<size_t>(img.width) +
                                      static_cast<size_t>(px)) *
                                     3];
        return glm::dvec3(p[0], p[1], p[2]);
    };
    return (1.0 - ty) * ((1.0 - tx) * at(x0, y0) + tx * at(x1, y0)) +
           ty * ((1.0 - tx) * at(x0, y1) + tx * at(x1, y1));
}

// The dome: a wide camera at the eye aimed into the front half, the nominal projectors' warps,
// and a reference from six cube faces around the eye (a 150-degree view has no single
// perspective render).
class DomeEyeScreen : public EyeScreen {
public:
    explicit DomeEyeScreen(WallConfig wall) : mWall(std::move(wall)) {}

    display::ViewerCamera camera(const EyeViewOptions& o) const override {
        // 150 degrees: most of the projected front half from the eye.
        constexpr double kDefaultFovDeg = 150.0;
        return {o.cameraWidth, o.cameraHeight > 0 ? o.cameraHeight : o.cameraWidth,
                o.cameraFovDeg > 0.0 ? o.cameraFovDeg : kDefaultFovDeg, 0.0, o.cameraElevationDeg};
    }

    std::string aim(const display::ViewerCamera& c) const override {
        std::ostringstream s;
        s << "aimed at azimuth 0, elevation " << c.elevationDeg << " deg";
        return s.str();
    }

    Expected<NominalTile> nominalTile(int tileId) const override {
        auto p = display::nominalDomeProjection(mWall, tileId);
        if (!p) {
            return p.error();
        }
        return NominalTile{p->rigFrustum, std::move(p->warp)};
    }

    // Six cube faces (oriented by cubeFaceBasis, right = s axis, up = t axis; image row 0 is
    // +up, column 0 is -right, the readback order), sampled along each camera pixel's line of
    // sight. `extent` is half a face in tangent units, widened by one texel each side so
    // bilinear taps at the face's border read rendered content instead of clamping.
    Reference reference(node::Renderer& renderer, const CameraPose& pose,
                        const calibration::SimRig& rig, const std::vector<glm::dvec3>& dirs,
                        const std::vector<NominalTile>& nominal,
                        const EyeViewOptions& options) const override {
        const int faceRes = faceResolution(options, nominal);
        const double extent = static_cast<double>(faceRes) / (faceRes - 2);
        std::array<ImageRGBF, kCubeFaceCount> faces;
        for (int k = 0; k < kCubeFaceCount; ++k) {
            const CubeFaceBasis face = cubeFaceBasis(static_cast<CubeFace>(k));
            ScreenRect rect;
            rect.lowerLeft = mWall.eye + face.forward - extent * face.sAxis - extent * face.tAxis;
            rect.lowerRight = mWall.eye + face.forward + extent * face.sAxis - extent * face.tAxis;
            rect.upperLeft = mWall.eye + face.forward - extent * face.sAxis + extent * face.tAxis;
            const Frustum rigFace =
                offAxisFrustum(rect, mWall.eye, mWall.nearPlane, mWall.farPlane);
            (void)renderer.render(display::rigFrustumToWorld(rigFace, pose), faceRes, faceRes);
            faces[static_cast<size_t>(k)] = linearImageFromSrgb8(renderer.readback());
        }
        const int width = rig.camera.intrinsics().width, height = rig.camera.intrinsics().height;
        Reference out{{width, height, std::vector<float>(dirs.size() * 3, 0.0f)}, ""};
        for (size_t i = 0; i < dirs.size(); ++i) {
            const glm::dvec3& d = dirs[i];
            if (!std::isfinite(d.x)) {
                continue;
            }
            const CubeFace k = majorFace(d);
            const CubeFaceBasis face = cubeFaceBasis(k);
            const glm::dvec3 q = d / glm::dot(d, face.forward);
            const double s = glm::dot(q, face.sAxis) / extent;
            const double u = glm::dot(q, face.tAxis) / extent;
            const glm::dvec3 c =
                sampleLinear(faces[static_cast<size_t>(k)], 0.5 * (s + 1.0) * faceRes - 0.5,
                             0.5 * (1.0 - u) * faceRes - 0.5);
            for (int ch = 0; ch < 3; ++ch) {
                out.image.pixels[i * 3 + static_cast<size_t>(ch)] = static_cast<float>(c[ch]);
            }
        }
        out.description = "six " + std::to_string(faceRes) + "x" + std::to_string(faceRes) +
                          " cube faces rendered from the eye";
        return out;
    }

private:
    // The tiles' finest angular pixel at their centre, so the reference is at least as sharp
    // as what a projector can show.
    int faceResolution(const EyeViewOptions& options,
                       const std::vector<NominalTile>& nominal) const {
        if (options.cubeResolution > 0) {
            return options.cubeResolution;
        }
        double pixel = 1e30;
        for (const auto& p : nominal) {
            const Frustum& f = p.rigFrustum;
            pixel = std::min({pixel, (f.right - f.left) / f.nearPlane / mWall.tileWidth,
                              (f.top - f.bottom) / f.nearPlane / mWall.tileHeight});
        }
        // 2 = the face's extent in tangent units; +2 for the widening. 8192: GL limits.
        return std::clamp(static_cast<int>(std::ceil(2.0 / pixel)) + 2, 16, 8192);
    }

    WallConfig mWall;
};

// A planar wall: the planar rig's pinhole camera at the eye aimed at the wall's centre
// (makePlanarSimCamera), the tiles' Kooima frusta with no warp (identity tables), and a
// reference that is one perspective render through that same pinhole, pixel for pixel.
class PlanarEyeScreen : public EyeScreen {
public:
    explicit PlanarEyeScreen(WallConfig wall) : mWall(std::move(wall)) {}

    display::ViewerCamera camera(const EyeViewOptions& o) const override {
        // Tangents of the wall's corners off the camera axis, through a provisional camera
        // (any size: only directions are read).
        const ProjectorModel probe = calibration::makePlanarSimCamera(mWall, 1000, 1000, 90.0);
        const Intrinsics& in = probe.intrinsics();
        double tx = 0.0, ty = 0.0;
        for (const glm::dvec2 corner : {glm::dvec2(0.0, 0.0), glm::dvec2(mWall.totalWidth(), 0.0),
                                        glm::dvec2(0.0, mWall.totalHeight()),
                                        glm::dvec2(mWall.totalWidth(), mWall.totalHeight())}) {
            const auto px = probe.project(calibration::planarWallPoint(mWall, corner));
            SPECULUM_CHECK(px.has_value()) << "PlanarEyeScreen: a wall corner is behind the eye";
            tx = std::max(tx, std::abs(px->x - in.cx) / in.fx);
            ty = std::max(ty, std::abs(px->y - in.cy) / in.fy);
        }
        // 5 %: a dark rim round the wall, so its edges are in the picture.
        constexpr double kMargin = 1.05;
        const double fovDeg = o.cameraFovDeg > 0.0
                                  ? o.cameraFovDeg
                                  : 2.0 * std::atan(kMargin * tx) * 180.0 / std::numbers::pi;
        // Square pixels (fx = fy): the height that frames the wall's as the width frames its.
        const int height =
            o.cameraHeight > 0
                ? o.cameraHeight
                : std::max(1, static_cast<int>(std::lround(o.cameraWidth * ty / tx)));
        return {o.cameraWidth, height, fovDeg, 0.0, 0.0};
    }

    std::string aim(const display::ViewerCamera&) const override {
        return "a pinhole aimed at the wall's centre";
    }

    Expected<NominalTile> nominalTile(int tileId) const override {
        auto f = display::nominalTileRigFrustum(mWall, tileId);
        if (!f) {
            return f.error();
        }
        // The node's planar tile: its pixels are the projector's (no warp; the renderer skips
        // an identity table as it skips none).
        return NominalTile{*f, display::WarpLut::identity(mWall.tileWidth, mWall.tileHeight)};
    }

    // The image plane at unit distance along the camera axis, its rectangle the camera's outer
    // pixel edges, rendered at the camera's size: render pixel (u, v) is camera pixel (u, v)
    // (row 0 at the top in both), so no resampling enters the reference.
    Reference reference(node::Renderer& renderer, const CameraPose& pose,
                        const calibration::SimRig& rig, const std::vector<glm::dvec3>& dirs,
                        const std::vector<NominalTile>&, const EyeViewOptions&) const override {
        const ProjectorModel& cam = rig.camera;
        const int width = cam.intrinsics().width, height = cam.intrinsics().height;
        const glm::dvec3 axis = glm::transpose(cam.pose().rotation)[2];
        auto corner = [&](double u, double v) {
            const Expected<Ray> ray = cam.pixelRay(glm::dvec2(u, v));
            SPECULUM_CHECK(ray.ok())
                << "PlanarEyeScreen: the pinhole has no ray at " << u << ", " << v;
            return cam.pose().position + ray->direction / glm::dot(ray->direction, axis);
        };
        ScreenRect rect;
        rect.lowerLeft = corner(-0.5, height - 0.5);
        rect.lowerRight = corner(width - 0.5, height - 0.5);
        rect.upperLeft = corner(-0.5, -0.5);
        const Frustum f =
            offAxisFrustum(rect, cam.pose().position, mWall.nearPlane, mWall.farPlane);
        (void)renderer.render(display::rigFrustumToWorld(f, pose), width, height);
        Reference out{linearImageFromSrgb8(renderer.readback()), ""};
        // Beyond the wall the view is black; so is the reference, for the images.
        for (size_t i = 0; i < dirs.size(); ++i) {
            if (!std::isfinite(dirs[i].x)) {
                std::fill_n(out.image.pixels.begin() + static_cast<std::ptrdiff_t>(i * 3), 3, 0.0f);
            }
        }
        out.description = "one " + std::to_string(width) + "x" + std::to_string(height) +
                          " perspective render from the eye through the eye camera's pinhole";
        return out;
    }

private:
    WallConfig mWall;
};

} // namespace

std::unique_ptr<EyeScreen> makeEyeScreen(const WallConfig& wall) {
    if (wall.screenType == ScreenType::Planar) {
        return std::make_unique<PlanarEyeScreen>(wall);
    }
    return std::make_unique<DomeEyeScreen>(wall);
}

} // namespace speculum::eval::detail

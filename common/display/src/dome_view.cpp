#include "speculum/display/dome_view.h"

#include "speculum/common/check.h"
#include "speculum/common/color.h"
#include "speculum/display/dome_projection.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

namespace speculum::display {

namespace {
constexpr double kDegToRad = std::numbers::pi / 180.0;
} // namespace

ProjectorModel makeWideCamera(const DomeModel& dome, const glm::dvec3& position, int width,
                              int height, double fovDeg, double azimuthRad, double elevationRad) {
    SPECULUM_CHECK(width >= 1 && height >= 1) << "makeWideCamera: size " << width << "x" << height;
    SPECULUM_CHECK(fovDeg > 0.0 && fovDeg < 180.0) << "makeWideCamera: fov " << fovDeg;
    // Straight up leaves "dome right" undefined; 1e-9 rad is far below any useful aim.
    constexpr double kMinZenithDistance = 1e-9;
    SPECULUM_CHECK(std::isfinite(azimuthRad) && std::isfinite(elevationRad) &&
                   elevationRad < 0.5 * std::numbers::pi - kMinZenithDistance &&
                   elevationRad > -0.5 * std::numbers::pi + kMinZenithDistance)
        << "makeWideCamera: aim azimuth " << azimuthRad << ", elevation " << elevationRad;
    SPECULUM_CHECK(std::isfinite(position.x) && std::isfinite(position.y) &&
                   std::isfinite(position.z))
        << "makeWideCamera: position not finite";
    // Undistorted radius of the image's side edge, and how strongly the lens pulls it in:
    // u = k1 r^2 at the edge grows towards -1 as the field widens (mild for a normal lens,
    // halving the edge radius at 150 deg, where a pinhole would waste the centre).
    const double rEdge = std::tan(0.5 * fovDeg * kDegToRad);
    const double u = -rEdge * rEdge / (1.0 + rEdge * rEdge);
    Distortion d;
    d.k1 = u / (rEdge * rEdge);
    // d/dr of r (1 + k1 r^2 + k1^2 r^4 / 2) = 1 + 3 x + 2.5 x^2 (x = k1 r^2) >= 0.1 > 0.
    d.k2 = 0.5 * d.k1 * d.k1;
    const double rEdgeDistorted = rEdge * (1.0 + u + 0.5 * u * u);
    Intrinsics in;
    in.width = width;
    in.height = height;
    in.fx = 0.5 * width / rEdgeDistorted;
    in.fy = in.fx;
    in.cx = 0.5 * (width - 1);
    in.cy = 0.5 * (height - 1);

    const glm::dvec3 z = dome.domeDirection(azimuthRad, elevationRad);
    const glm::dvec3 x = glm::normalize(glm::cross(z, dome.zenith)); // dome right
    const glm::dvec3 y = glm::cross(z, x);                           // image down
    Pose pose;
    pose.position = position;
    pose.rotation = glm::transpose(glm::dmat3(x, y, z));
    return ProjectorModel(in, d, pose);
}

ProjectorModel makeViewerCamera(const DomeModel& dome, const glm::dvec3& eye,
                                const ViewerCamera& camera) {
    return makeWideCamera(dome, eye, camera.width, camera.height, camera.fovDeg,
                          camera.azimuthDeg * kDegToRad, camera.elevationDeg * kDegToRad);
}

DomeViewMapping buildDomeViewMapping(const DomeModel& dome, const ProjectorModel& camera,
                                     const std::vector<ProjectorModel>& projectors) {
    const Intrinsics& ci = camera.intrinsics();
    DomeViewMapping m;
    m.cameraWidth = ci.width;
    m.cameraHeight = ci.height;
    m.projectorCount = static_cast<int>(projectors.size());
    const size_t n = static_cast<size_t>(ci.width) * static_cast<size_t>(ci.height);
    m.domePoints.assign(n, glm::dvec3(std::numeric_limits<double>::quiet_NaN()));
    m.tapStart.reserve(n + 1);
    m.tapStart.push_back(0);
    for (int v = 0; v < ci.height; ++v) {
        for (int u = 0; u < ci.width; ++u) {
            const size_t i =
                static_cast<size_t>(v) * static_cast<size_t>(ci.width) + static_cast<size_t>(u);
            if (auto point = camera.screenPoint(dome, glm::dvec2(u, v))) {
                m.domePoints[i] = *point;
                for (int j = 0; j < m.projectorCount; ++j) {
                    const ProjectorModel& proj = projectors[static_cast<size_t>(j)];
                    auto px = proj.project(*point);
                    if (px && proj.contains(*px)) {
                        m.taps.push_back({j, *px});
                    }
                }
            }
            m.tapStart.push_back(static_cast<std::uint32_t>(m.taps.size()));
        }
    }
    return m;
}

ImageRGBF composite(const DomeViewMapping& mapping, const std::vector<ImageRGBF>& projectorImages) {
    SPECULUM_CHECK(projectorImages.size() == static_cast<size_t>(mapping.projectorCount))
        << "composite: " << projectorImages.size() << " images for " << mapping.projectorCount
        << " projectors";
    for (size_t j = 0; j < projectorImages.size(); ++j) {
        const ImageRGBF& img = projectorImages[j];
        SPECULUM_CHECK(img.width >= 0 && img.height >= 0 &&
                       img.pixels.size() ==
                           static_cast<size_t>(img.width) * static_cast<size_t>(img.height) * 3)
            << "composite: image " << j << " has " << img.pixels.size() << " values for "
            << img.width << "x" << img.height << " RGB";
    }
    const size_t n =
        static_cast<size_t>(mapping.cameraWidth) * static_cast<size_t>(mapping.cameraHeight);
    ImageRGBF out{mapping.cameraWidth, mapping.cameraHeight, std::vector<float>(n * 3, 0.0f)};
    for (size_t i = 0; i < n; ++i) {
        for (int c = 0; c < 3; ++c) {
            double sum = 0.0;
            for (std::uint32_t t = mapping.tapStart[i]; t < mapping.tapStart[i + 1]; ++t) {
                const DomeViewMapping::Tap& tap = mapping.taps[t];
                const ImageRGBF& img = projectorImages[static_cast<size_t>(tap.projector)];
                sum += bilinearBlackOutside(img.pixels, img.width, img.height, 3, c, tap.pixel.x,
                                            tap.pixel.y);
            }
            out.pixels[i * 3 + static_cast<size_t>(c)] = static_cast<float>(sum);
        }
    }
    return out;
}

std::vector<glm::dvec3> eyeDirections(const DomeViewMapping& mapping, const glm::dvec3& eye) {
    // An eye closer than this to the dome point it looks at has no direction to speak of; the
    // eye sits well inside the dome, metres from its surface.
    constexpr double kMinDistance = 1e-9;
    std::vector<glm::dvec3> dirs(mapping.domePoints.size(),
                                 glm::dvec3(std::numeric_limits<double>::quiet_NaN()));
    for (size_t i = 0; i < dirs.size(); ++i) {
        const glm::dvec3& p = mapping.domePoints[i];
        if (!std::isfinite(p.x)) {
            continue;
        }
        const glm::dvec3 d = p - eye;
        const double len = glm::length(d);
        if (len > kMinDistance) {
            dirs[i] = d / len;
        }
    }
    return dirs;
}

std::vector<std::uint8_t> coverage(const DomeViewMapping& mapping) {
    const size_t n = mapping.tapStart.empty() ? 0 : mapping.tapStart.size() - 1;
    std::vector<std::uint8_t> out(n, 0);
    for (size_t i = 0; i < n; ++i) {
        out[i] = static_cast<std::uint8_t>(
            std::min<std::uint32_t>(mapping.tapStart[i + 1] - mapping.tapStart[i], 255));
    }
    return out;
}

void averageOverlaps(ImageRGBF& view, const std::vector<std::uint8_t>& coverage) {
    SPECULUM_CHECK(view.pixels.size() == coverage.size() * 3)
        << "averageOverlaps: " << view.pixels.size() / 3 << " pixels, coverage of "
        << coverage.size();
    for (size_t i = 0; i < coverage.size(); ++i) {
        if (coverage[i] > 1) {
            for (size_t c = 0; c < 3; ++c) {
                view.pixels[i * 3 + c] /= static_cast<float>(coverage[i]);
            }
        }
    }
}

ImageRGBF warpOnCpu(const WarpLut& table, const ImageRGBF& tile) {
    SPECULUM_CHECK(tile.width > 0 && tile.height > 0 &&
                   tile.pixels.size() == static_cast<size_t>(tile.width) * tile.height * 3)
        << "warpOnCpu: tile " << tile.width << "x" << tile.height;
    SPECULUM_CHECK(table.width > 0 && table.height > 0 &&
                   table.data.size() == static_cast<size_t>(table.width) * table.height * 3)
        << "warpOnCpu: table " << table.width << "x" << table.height;
    ImageRGBF out{table.width, table.height,
                  std::vector<float>(static_cast<size_t>(table.width) * table.height * 3, 0.0f)};
    auto texel = [&](int x, int y, int c) {
        x = std::clamp(x, 0, tile.width - 1);
        y = std::clamp(y, 0, tile.height - 1);
        return static_cast<double>(tile.pixels[(static_cast<size_t>(y) * tile.width + x) * 3 + c]);
    };
    for (int y = 0; y < table.height; ++y) {
        for (int x = 0; x < table.width; ++x) {
            const float* t = table.at(x, y);
            if (!(t[2] > 0.0f) || !std::isfinite(t[0]) || !std::isfinite(t[1])) {
                continue; // off the screen or unmeasured: the GPU pass shows black there too
            }
            // u = 0 is the tile's left edge; pixel centres sit at integers.
            const double px = static_cast<double>(t[0]) * tile.width - 0.5;
            const double py = static_cast<double>(t[1]) * tile.height - 0.5;
            const int x0 = static_cast<int>(std::floor(px));
            const int y0 = static_cast<int>(std::floor(py));
            const double fx = px - x0;
            const double fy = py - y0;
            float* o = &out.pixels[(static_cast<size_t>(y) * table.width + x) * 3];
            for (int c = 0; c < 3; ++c) {
                const double top = texel(x0, y0, c) * (1 - fx) + texel(x0 + 1, y0, c) * fx;
                const double bottom =
                    texel(x0, y0 + 1, c) * (1 - fx) + texel(x0 + 1, y0 + 1, c) * fx;
                o[c] = static_cast<float>((top * (1 - fy) + bottom * fy) * t[2]);
            }
        }
    }
    return out;
}

Expected<DomeEyeView> domeEyeView(const WallConfig& wall, const std::vector<ImageRGBA8>& tiles,
                                  const ViewerCamera& camera) {
    using Clock = std::chrono::steady_clock;
    if (wall.screenType != ScreenType::Dome) {
        return makeError("domeEyeView: wall '" + wall.name + "' is not a dome");
    }
    if (tiles.size() != static_cast<size_t>(wall.nodeCount())) {
        return makeError("domeEyeView: " + std::to_string(tiles.size()) + " tiles for " +
                         std::to_string(wall.nodeCount()) + " projectors");
    }
    const auto t0 = Clock::now();
    const DomeModel dome = makeDomeModel(wall);
    const DomeViewMapping mapping = buildDomeViewMapping(
        dome, makeViewerCamera(dome, wall.eye, camera), nominalDomeProjectors(wall, dome));
    const auto t1 = Clock::now();
    std::vector<ImageRGBF> projectorImages;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        const ImageRGBA8& tile = tiles[static_cast<size_t>(id)];
        if (tile.width != wall.tileWidth || tile.height != wall.tileHeight ||
            tile.pixels.size() != static_cast<size_t>(tile.width) * tile.height * 4) {
            return makeError("domeEyeView: tile " + std::to_string(id) + " is " +
                             std::to_string(tile.width) + "x" + std::to_string(tile.height) +
                             ", the wall's tiles are " + std::to_string(wall.tileWidth) + "x" +
                             std::to_string(wall.tileHeight));
        }
        auto projection = nominalDomeProjection(wall, id);
        if (!projection) {
            return makeError("domeEyeView: " + projection.error().message);
        }
        // The node rendered its tile with the frustum the calibration stored, if any: the
        // nominal table follows it there.
        const Frustum rendered = renderFrustum(wall, id, projection->rigFrustum);
        const WarpLut warp =
            extentsOf(rendered) == extentsOf(projection->rigFrustum)
                ? std::move(projection->warp)
                : warpInFrustum(projection->warp, projection->rigFrustum, rendered);
        projectorImages.push_back(warpOnCpu(warp, linearImageFromSrgb8(tile)));
    }
    ImageRGBF view = composite(mapping, projectorImages);
    const std::vector<std::uint8_t> count = coverage(mapping);
    averageOverlaps(view, count);
    DomeEyeView out;
    for (std::uint8_t c : count) {
        out.litPixels += c > 0;
        out.overlapPixels += c > 1;
    }
    out.image = srgb8ImageFromLinear(view);
    const auto t2 = Clock::now();
    out.buildMs = std::chrono::duration<double, std::milli>(t1 - t0).count();
    out.compositeMs = std::chrono::duration<double, std::milli>(t2 - t1).count();
    return out;
}

} // namespace speculum::display

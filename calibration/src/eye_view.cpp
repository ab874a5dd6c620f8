#include "speculum/calibration/eye_view.h"

#include "speculum/calibration/dome_projection.h"
#include "speculum/common/check.h"
#include "speculum/common/dome.h"
#include "speculum/common/projector.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <string>
#include <cmath>
#include <limits>
#include <numbers>

namespace speculum::calibration {

namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

const std::array<float, 256>& srgbToLinear255() {
    static const std::array<float, 256> table = [] {
        std::array<float, 256> t{};
        for (int i = 0; i < 256; ++i) {
            const double c = i / 255.0;
            const double l = c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
            t[static_cast<size_t>(i)] = static_cast<float>(255.0 * l);
        }
        return t;
    }();
    return table;
}

std::uint8_t linear255ToSrgb8(double v) {
    // NaN (no light computed) encodes as black, like anything below 0.
    const double l = v > 0.0 ? std::min(v / 255.0, 1.0) : 0.0;
    const double c = l <= 0.0031308 ? l * 12.92 : 1.055 * std::pow(l, 1.0 / 2.4) - 0.055;
    return static_cast<std::uint8_t>(std::lround(c * 255.0));
}

} // namespace

SimRig viewerRig(const SimRig& rig, const glm::dvec3& eye, const ViewerCamera& camera) {
    SimRig out = rig;
    out.camera = makeSimCameraAt(rig.dome, eye, camera.width, camera.height, camera.fovDeg,
                                 camera.azimuthDeg * kDegToRad, camera.elevationDeg * kDegToRad);
    return out;
}

SimRig idealRig(const WallConfig& wall, const ViewerCamera& camera) {
    SPECULUM_CHECK(wall.screenType == ScreenType::Dome) << "idealRig: not a dome wall";
    const DomeModel dome = makeDomeModel(wall);
    std::vector<ProjectorModel> nominal;
    nominal.reserve(static_cast<size_t>(wall.nodeCount()));
    for (int id = 0; id < wall.nodeCount(); ++id) {
        nominal.push_back(nominalDomeProjector(wall, dome, id));
    }
    const ProjectorModel cam =
        makeSimCameraAt(dome, wall.eye, camera.width, camera.height, camera.fovDeg,
                        camera.azimuthDeg * kDegToRad, camera.elevationDeg * kDegToRad);
    return SimRig{dome, nominal, nominal, cam, RigEffects{}, 1};
}

RigEffects geometricEffects(const RigEffects& effects) {
    RigEffects out;
    out.poseError = effects.poseError;
    out.lensDistortion = effects.lensDistortion;
    return out;
}

ImageRGBF renderCameraViewRgb(const SimRig& rig, const SimMapping& mapping,
                              const std::vector<ImageRGBF>& projectorImages, int frameIndex) {
    SPECULUM_CHECK(projectorImages.size() == rig.trueProjectors.size())
        << "renderCameraViewRgb: " << projectorImages.size() << " images for "
        << rig.trueProjectors.size() << " projectors";
    std::vector<GreyImage> channel(projectorImages.size());
    for (size_t j = 0; j < projectorImages.size(); ++j) {
        const ImageRGBF& img = projectorImages[j];
        SPECULUM_CHECK(img.width >= 0 && img.height >= 0 &&
                       img.pixels.size() ==
                           static_cast<size_t>(img.width) * static_cast<size_t>(img.height) * 3)
            << "renderCameraViewRgb: image " << j << " has " << img.pixels.size() << " values for "
            << img.width << "x" << img.height << " RGB";
        // renderCameraView checks each image against its projector's size.
        channel[j] = GreyImage{
            img.width, img.height,
            std::vector<float>(static_cast<size_t>(img.width) * static_cast<size_t>(img.height))};
    }
    const int w = rig.camera.intrinsics().width;
    const int h = rig.camera.intrinsics().height;
    ImageRGBF out{w, h, std::vector<float>(static_cast<size_t>(w) * static_cast<size_t>(h) * 3)};
    for (size_t c = 0; c < 3; ++c) {
        for (size_t j = 0; j < projectorImages.size(); ++j) {
            const std::vector<float>& src = projectorImages[j].pixels;
            std::vector<float>& dst = channel[j].pixels;
            for (size_t k = 0; k < dst.size(); ++k) {
                dst[k] = src[k * 3 + c];
            }
        }
        // Same frame index for every channel: see the header.
        const GreyImage view = renderCameraView(rig, mapping, channel, frameIndex);
        for (size_t k = 0; k < view.pixels.size(); ++k) {
            out.pixels[k * 3 + c] = view.pixels[k];
        }
    }
    return out;
}

std::vector<glm::dvec3> eyeDirections(const SimMapping& mapping, const glm::dvec3& eye) {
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

std::vector<std::uint8_t> coverage(const SimMapping& mapping) {
    const size_t n = mapping.tapStart.empty() ? 0 : mapping.tapStart.size() - 1;
    std::vector<std::uint8_t> out(n, 0);
    for (size_t i = 0; i < n; ++i) {
        out[i] = static_cast<std::uint8_t>(
            std::min<std::uint32_t>(mapping.tapStart[i + 1] - mapping.tapStart[i], 255));
    }
    return out;
}

ImageRGBF linearFromSrgb8(const ImageRGBA8& image) {
    const std::array<float, 256>& table = srgbToLinear255();
    const size_t n = static_cast<size_t>(image.width) * static_cast<size_t>(image.height);
    SPECULUM_CHECK(image.pixels.size() == n * 4)
        << "linearFromSrgb8: " << image.pixels.size() << " bytes for " << image.width << "x"
        << image.height << " RGBA";
    ImageRGBF out{image.width, image.height, std::vector<float>(n * 3)};
    for (size_t i = 0; i < n; ++i) {
        for (size_t c = 0; c < 3; ++c) {
            out.pixels[i * 3 + c] = table[image.pixels[i * 4 + c]];
        }
    }
    return out;
}

ImageRGBA8 srgb8FromLinear(const ImageRGBF& image) {
    const size_t n = static_cast<size_t>(image.width) * static_cast<size_t>(image.height);
    SPECULUM_CHECK(image.pixels.size() == n * 3)
        << "srgb8FromLinear: " << image.pixels.size() << " values for " << image.width << "x"
        << image.height << " RGB";
    ImageRGBA8 out{image.width, image.height, std::vector<std::uint8_t>(n * 4, 255)};
    for (size_t i = 0; i < n; ++i) {
        for (size_t c = 0; c < 3; ++c) {
            out.pixels[i * 4 + c] = linear255ToSrgb8(image.pixels[i * 3 + c]);
        }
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
    const SimRig rig = idealRig(wall, camera);
    const SimMapping mapping = buildSimMapping(rig);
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
        projectorImages.push_back(warpOnCpu(projection->warp, linearFromSrgb8(tile)));
    }
    ImageRGBF view = renderCameraViewRgb(rig, mapping, projectorImages);
    const std::vector<std::uint8_t> count = coverage(mapping);
    averageOverlaps(view, count);
    DomeEyeView out;
    for (std::uint8_t c : count) {
        out.litPixels += c > 0;
        out.overlapPixels += c > 1;
    }
    out.image = srgb8FromLinear(view);
    const auto t2 = Clock::now();
    out.buildMs = std::chrono::duration<double, std::milli>(t1 - t0).count();
    out.compositeMs = std::chrono::duration<double, std::milli>(t2 - t1).count();
    return out;
}

} // namespace speculum::calibration

#include "speculum/node/eye_view.h"

#include "speculum/display/dome_projection.h"
#include "speculum/calibration/eye_view.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/display/warp_lut.h"
#include "speculum/common/check.h"
#include "speculum/common/color.h"
#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/gl_context.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

namespace speculum::node {

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Gain of the error images: a 16 DN error shows as 64, visible without saturating the common
// small ones.
constexpr int kErrorGain = 4;

// One face of the reference cube around the eye, in rig space: `forward` is the face's axis,
// `right` x `up` = -forward (a GL camera looking along forward). Image row 0 is +up, column 0
// is -right (readback order).
struct CubeFace {
    glm::dvec3 forward, right, up;
};

constexpr std::array<CubeFace, 6> kFaces = {{
    {{1, 0, 0}, {0, 0, 1}, {0, 1, 0}},
    {{-1, 0, 0}, {0, 0, -1}, {0, 1, 0}},
    {{0, 1, 0}, {1, 0, 0}, {0, 0, 1}},
    {{0, -1, 0}, {1, 0, 0}, {0, 0, -1}},
    {{0, 0, 1}, {-1, 0, 0}, {0, 1, 0}},
    {{0, 0, -1}, {1, 0, 0}, {0, 1, 0}},
}};

int faceOf(const glm::dvec3& d) {
    const glm::dvec3 a = glm::abs(d);
    if (a.x >= a.y && a.x >= a.z) {
        return d.x >= 0.0 ? 0 : 1;
    }
    if (a.y >= a.z) {
        return d.y >= 0.0 ? 2 : 3;
    }
    return d.z >= 0.0 ? 4 : 5;
}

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

std::vector<std::uint8_t> maskOf(const std::vector<std::uint8_t>& coverage) {
    std::vector<std::uint8_t> mask(coverage.size());
    for (size_t i = 0; i < coverage.size(); ++i) {
        mask[i] = static_cast<std::uint8_t>(std::min<int>(coverage[i], 2));
    }
    return mask;
}

std::string formatError(const EyeViewError& e) {
    std::ostringstream s;
    s << std::fixed << std::setprecision(2) << std::setw(7) << e.meanDn << " | " << std::setw(6)
      << e.p95Dn << " | " << std::setw(5) << e.maxDn;
    return s.str();
}

} // namespace

ImageRGBA8 eyeViewErrorImage(const ImageRGBA8& a, const ImageRGBA8& b,
                             const std::vector<std::uint8_t>& mask, int gain) {
    const size_t n = static_cast<size_t>(a.width) * static_cast<size_t>(a.height);
    SPECULUM_CHECK(a.width == b.width && a.height == b.height && a.pixels.size() == n * 4 &&
                   b.pixels.size() == n * 4 && mask.size() == n)
        << "eyeViewErrorImage: " << a.width << "x" << a.height << " vs " << b.width << "x"
        << b.height << ", mask " << mask.size();
    ImageRGBA8 out{a.width, a.height, std::vector<std::uint8_t>(n * 4, 0)};
    for (size_t i = 0; i < n; ++i) {
        std::uint8_t* o = &out.pixels[i * 4];
        o[3] = 255;
        if (mask[i] == 1) {
            for (size_t c = 0; c < 3; ++c) {
                const int d = std::abs(int(a.pixels[i * 4 + c]) - int(b.pixels[i * 4 + c]));
                o[c] = static_cast<std::uint8_t>(std::min(255, d * gain));
            }
        } else if (mask[i] >= 2) {
            o[2] = 96; // overlap: excluded from the figures
        }
    }
    return out;
}

EyeViewError eyeViewError(const ImageRGBA8& a, const ImageRGBA8& b,
                          const std::vector<std::uint8_t>& mask) {
    const size_t n = static_cast<size_t>(a.width) * static_cast<size_t>(a.height);
    SPECULUM_CHECK(a.width == b.width && a.height == b.height && a.pixels.size() == n * 4 &&
                   b.pixels.size() == n * 4 && mask.size() == n)
        << "eyeViewError: " << a.width << "x" << a.height << " vs " << b.width << "x" << b.height
        << ", mask " << mask.size();
    // 8-bit differences: a histogram gives the exact percentile.
    std::array<long, 256> histogram{};
    double sum = 0.0;
    long count = 0;
    for (size_t i = 0; i < n; ++i) {
        if (mask[i] != 1) {
            continue;
        }
        for (size_t c = 0; c < 3; ++c) {
            const int d = std::abs(int(a.pixels[i * 4 + c]) - int(b.pixels[i * 4 + c]));
            ++histogram[static_cast<size_t>(d)];
            sum += d;
            ++count;
        }
    }
    EyeViewError e;
    if (count == 0) {
        return e;
    }
    e.meanDn = sum / static_cast<double>(count);
    // Smallest d with at least 95 % of the samples at or below it.
    const long rank = static_cast<long>(std::ceil(0.95 * static_cast<double>(count)));
    long seen = 0;
    bool havePercentile = false;
    for (int d = 0; d < 256; ++d) {
        const long h = histogram[static_cast<size_t>(d)];
        seen += h;
        if (!havePercentile && seen >= rank) {
            e.p95Dn = d;
            havePercentile = true;
        }
        if (h > 0) {
            e.maxDn = d;
        }
    }
    return e;
}

std::string EyeViewResult::report() const {
    std::ostringstream out;
    out << context;
    out << std::fixed << std::setprecision(4);
    out << "camera pixels: " << cameraPixels << "; lit by a projector: " << litPixels
        << " (fraction " << litFraction << "); lit by exactly one: " << singlePixels
        << "; lit by two or more: " << overlapPixels
        << " (excluded: overlaps are not blended yet, so doubly lit pixels are brighter by "
           "design)\n";
    out << "reference: six " << cubeResolution << "x" << cubeResolution
        << " cube faces rendered from the eye; non-uniform fraction " << referenceNonUniform
        << "\n";
    out << "simulated effects in the composite: ";
    for (size_t i = 0; i < effects.size(); ++i) {
        out << (i ? ", " : "") << effects[i];
    }
    out << (effects.empty() ? "none" : "") << "\n";
    out << "|view - reference| in DN of the 8-bit sRGB-encoded images, all channels of the "
        << singlePixels << " pixels lit by exactly one projector:\n";
    out << "warp       |  mean  |  p95   |  max\n";
    out << "nominal    | " << formatError(nominal) << "\n";
    if (calibrated) {
        out << "calibrated | " << formatError(*calibrated) << "\n";
    }
    out << "with overlaps averaged (the ideal blend; view-*-blended.png), all channels of all "
        << litPixels << " lit pixels:\n";
    out << "warp       |  mean  |  p95   |  max\n";
    out << "nominal    | " << formatError(nominalBlended) << "\n";
    if (calibratedBlended) {
        out << "calibrated | " << formatError(*calibratedBlended) << "\n";
    }
    out << "legend: error-*.png = |view - reference| x" << kErrorGain
        << " per channel on single-lit pixels; dark blue = lit by two or more projectors "
           "(excluded; error-*-blended.png includes them); black = unlit or no screen\n";
    out << std::setprecision(1) << "times: camera mapping " << mappingMs << " ms, tiles " << tilesMs
        << " ms, composite " << compositeMs << " ms, reference " << referenceMs << " ms\n";
    return out.str();
}

Expected<EyeViewResult> renderEyeView(const EyeViewOptions& options) {
    auto say = [&](const std::string& s) {
        if (options.progress) {
            options.progress(s);
        }
    };
    auto fail = [](const std::string& what) -> Error {
        return makeError("renderEyeView: " + what);
    };
    if (options.scaleDivisor < 1) {
        return fail("scale divisor " + std::to_string(options.scaleDivisor) + " must be >= 1");
    }
    if (options.cameraWidth < 1 || options.cameraHeight < 1 || !(options.cameraFovDeg > 0.0) ||
        !(options.cameraFovDeg < 180.0) || !(std::abs(options.cameraElevationDeg) < 89.0)) {
        return fail("eye camera " + std::to_string(options.cameraWidth) + "x" +
                    std::to_string(options.cameraHeight) + ", fov " +
                    std::to_string(options.cameraFovDeg) + " deg, elevation " +
                    std::to_string(options.cameraElevationDeg) +
                    " deg: needs sizes >= 1, 0 < fov < 180, |elevation| < 89");
    }
    auto loaded = loadWallConfig(options.wallFile);
    if (!loaded) {
        return fail(loaded.error().message);
    }
    if (loaded->screenType != ScreenType::Dome) {
        return fail("wall '" + options.wallFile.string() + "' is not a dome (screen.type)");
    }
    const WallConfig wall =
        options.scaleDivisor > 1 ? loaded->scaledDown(options.scaleDivisor) : loaded.value();
    const int n = wall.nodeCount();

    const display::ViewerCamera cam{options.cameraWidth, options.cameraHeight,
                                        options.cameraFovDeg, 0.0, options.cameraElevationDeg};
    std::optional<calibration::SimRig> loadedRig;
    if (options.rigFile.empty()) {
        loadedRig = calibration::idealRig(wall, cam);
    } else {
        auto parsed = calibration::loadRig(options.rigFile, wall);
        if (!parsed) {
            return fail(parsed.error().message);
        }
        loadedRig = calibration::viewerRig(parsed.value(), wall.eye, cam);
        if (!options.photometricEffects) {
            loadedRig->effects = calibration::geometricEffects(loadedRig->effects);
        }
    }
    const calibration::SimRig& rig = *loadedRig;

    // Calibrated tables, each of the (scaled) projector size.
    std::vector<display::WarpLut> calibratedTables;
    if (!options.calibratedWallFile.empty()) {
        auto cal = loadWallConfig(options.calibratedWallFile);
        if (!cal) {
            return fail(cal.error().message);
        }
        for (int id = 0; id < n; ++id) {
            const ProjectorConfig* p = nullptr;
            for (const ProjectorConfig& q : cal->projectors) {
                if (q.id == id) {
                    p = &q;
                }
            }
            if (!p || p->calibration.empty()) {
                return fail("calibrated wall '" + options.calibratedWallFile.string() +
                            "' names no table for projector " + std::to_string(id));
            }
            auto lut = display::readPfm(cal->resolve(p->calibration));
            if (!lut) {
                return fail(lut.error().message);
            }
            if (lut->width != wall.tileWidth || lut->height != wall.tileHeight) {
                return fail("table '" + cal->resolve(p->calibration).string() + "' is " +
                            std::to_string(lut->width) + "x" + std::to_string(lut->height) +
                            ", the projectors at scale 1/" + std::to_string(options.scaleDivisor) +
                            " are " + std::to_string(wall.tileWidth) + "x" +
                            std::to_string(wall.tileHeight) + " (pass the calibration's --scale)");
            }
            calibratedTables.push_back(std::move(lut.value()));
        }
    }

    auto scene =
        options.sceneFile.empty() ? Expected<Scene>(defaultScene()) : loadScene(options.sceneFile);
    if (!scene) {
        return fail(scene.error().message);
    }

    EyeViewResult result;
    result.effects = rig.effects.enabled();
    {
        std::ostringstream ctx;
        ctx << "eye view of wall '" << wall.name << "' ("
            << (options.wallFile.empty() ? "" : options.wallFile.string()) << ", scale 1/"
            << options.scaleDivisor << ": " << n << " projectors of " << wall.tileWidth << "x"
            << wall.tileHeight << "), scene '" << scene->name << "', frame " << options.frame
            << "\nrig: "
            << (options.rigFile.empty() ? std::string("ideal (true projectors = nominal)")
                                        : options.rigFile.string())
            << "; calibrated tables: "
            << (options.calibratedWallFile.empty() ? std::string("none")
                                                   : options.calibratedWallFile.string())
            << "\neye camera: " << options.cameraWidth << "x" << options.cameraHeight << ", "
            << options.cameraFovDeg << " deg across, at the eye (" << wall.eye.x << ", "
            << wall.eye.y << ", " << wall.eye.z << "), aimed at azimuth 0, elevation "
            << options.cameraElevationDeg << " deg\n";
        result.context = ctx.str();
    }

    say("building the eye camera's mapping (" + std::to_string(options.cameraWidth) + "x" +
        std::to_string(options.cameraHeight) + ")");
    auto t0 = Clock::now();
    const calibration::SimMapping mapping = calibration::buildSimMapping(rig);
    const std::vector<glm::dvec3> dirs = display::eyeDirections(mapping, wall.eye);
    const std::vector<std::uint8_t> coverage = display::coverage(mapping);
    const std::vector<std::uint8_t> mask = maskOf(coverage);
    // Every lit pixel counts once the overlaps are averaged.
    std::vector<std::uint8_t> litMask(coverage.size());
    for (size_t i = 0; i < coverage.size(); ++i) {
        litMask[i] = coverage[i] > 0 ? 1 : 0;
    }
    result.mappingMs = msSince(t0);
    result.cameraPixels = static_cast<long>(mask.size());
    for (std::uint8_t m : mask) {
        result.litPixels += m >= 1;
        result.singlePixels += m == 1;
        result.overlapPixels += m >= 2;
    }
    result.litFraction = result.cameraPixels ? static_cast<double>(result.litPixels) /
                                                   static_cast<double>(result.cameraPixels)
                                             : 0.0;

    std::vector<display::DomeProjection> nominal;
    for (int id = 0; id < n; ++id) {
        auto p = display::nominalDomeProjection(wall, id);
        if (!p) {
            return fail(p.error().message);
        }
        nominal.push_back(std::move(p.value()));
    }

    auto gl = GlContext::createHeadless();
    if (!gl) {
        return fail(gl.error().message);
    }
    auto created = Renderer::create(*scene, options.settings);
    if (!created) {
        return fail(created.error().message);
    }
    Renderer& renderer = *created.value();
    const double t = options.frame / scene->fps;
    for (size_t i = 0; i < scene->objects.size(); ++i) {
        renderer.setModelMatrix(i, scene->objects[i].modelAt(t));
    }
    const CameraPose pose = scene->cameraAt(t);

    // Every node's tile exactly as speculum-node renders it: nominal dome frustum moved by the
    // frame's camera pose, then the warp pass.
    t0 = Clock::now();
    std::vector<ImageRGBF> nominalImages, calibratedImages;
    for (int id = 0; id < n; ++id) {
        const auto& p = nominal[static_cast<size_t>(id)];
        const Frustum frustum = display::rigFrustumToWorld(p.rigFrustum, pose);
        renderer.setWarp(p.warp);
        (void)renderer.render(frustum, wall.tileWidth, wall.tileHeight);
        nominalImages.push_back(linearImageFromSrgb8(renderer.readback()));
        if (!calibratedTables.empty()) {
            renderer.setWarp(calibratedTables[static_cast<size_t>(id)]);
            (void)renderer.render(frustum, wall.tileWidth, wall.tileHeight);
            calibratedImages.push_back(linearImageFromSrgb8(renderer.readback()));
        }
        say("node " + std::to_string(id) + ": tile rendered and warped (nominal" +
            (calibratedTables.empty() ? "" : ", calibrated") + ")");
    }
    renderer.clearWarp();
    result.tilesMs = msSince(t0);

    say("compositing through the rig's true projectors into the eye camera");
    t0 = Clock::now();
    // Returns the view as the camera sees it (overlaps add up) and stores the blended one.
    auto composite = [&](const std::vector<ImageRGBF>& images, ImageRGBA8& blended) {
        ImageRGBF view = calibration::renderCameraViewRgb(rig, mapping, images, options.frame);
        ImageRGBA8 summed = srgb8ImageFromLinear(view);
        display::averageOverlaps(view, coverage);
        blended = srgb8ImageFromLinear(view);
        return summed;
    };
    result.nominalView = composite(nominalImages, result.nominalBlendedView);
    if (!calibratedImages.empty()) {
        result.calibratedBlendedView.emplace();
        result.calibratedView = composite(calibratedImages, *result.calibratedBlendedView);
    }
    result.compositeMs = msSince(t0);

    // Reference: the scene from the eye into six cube faces, sampled along each camera pixel's
    // line of sight. Face size: the tiles' finest angular pixel at their centre, so the
    // reference is at least as sharp as what a projector can show.
    t0 = Clock::now();
    int faceRes = options.cubeResolution;
    if (faceRes <= 0) {
        double pixel = 1e30;
        for (const auto& p : nominal) {
            const Frustum& f = p.rigFrustum;
            pixel = std::min({pixel, (f.right - f.left) / f.nearPlane / wall.tileWidth,
                              (f.top - f.bottom) / f.nearPlane / wall.tileHeight});
        }
        // 2 = the face's extent in tangent units; +2 for the widening below. 8192: GL limits.
        faceRes = std::clamp(static_cast<int>(std::ceil(2.0 / pixel)) + 2, 16, 8192);
    }
    result.cubeResolution = faceRes;
    // Half a face in tangent units, widened by one texel each side so bilinear taps at the
    // face's border read rendered content instead of clamping.
    const double extent = static_cast<double>(faceRes) / (faceRes - 2);
    std::array<ImageRGBF, 6> faces;
    for (size_t k = 0; k < kFaces.size(); ++k) {
        const CubeFace& face = kFaces[k];
        SPECULUM_CHECK(glm::dot(glm::cross(face.right, face.up), face.forward) < -0.5)
            << "renderEyeView: cube face " << k << " is not a right-handed camera";
        ScreenRect rect;
        rect.lowerLeft = wall.eye + face.forward - extent * face.right - extent * face.up;
        rect.lowerRight = wall.eye + face.forward + extent * face.right - extent * face.up;
        rect.upperLeft = wall.eye + face.forward - extent * face.right + extent * face.up;
        const Frustum rigFace = offAxisFrustum(rect, wall.eye, wall.nearPlane, wall.farPlane);
        (void)renderer.render(display::rigFrustumToWorld(rigFace, pose), faceRes, faceRes);
        faces[k] = linearImageFromSrgb8(renderer.readback());
    }
    say("reference: six " + std::to_string(faceRes) + "x" + std::to_string(faceRes) +
        " cube faces rendered from the eye");
    ImageRGBF reference{options.cameraWidth, options.cameraHeight,
                        std::vector<float>(dirs.size() * 3, 0.0f)};
    for (size_t i = 0; i < dirs.size(); ++i) {
        const glm::dvec3& d = dirs[i];
        if (!std::isfinite(d.x)) {
            continue;
        }
        const int k = faceOf(d);
        const CubeFace& face = kFaces[static_cast<size_t>(k)];
        const glm::dvec3 q = d / glm::dot(d, face.forward);
        const double s = glm::dot(q, face.right) / extent;
        const double u = glm::dot(q, face.up) / extent;
        const glm::dvec3 c =
            sampleLinear(faces[static_cast<size_t>(k)], 0.5 * (s + 1.0) * faceRes - 0.5,
                         0.5 * (1.0 - u) * faceRes - 0.5);
        for (int ch = 0; ch < 3; ++ch) {
            reference.pixels[i * 3 + static_cast<size_t>(ch)] = static_cast<float>(c[ch]);
        }
    }
    result.reference = srgb8ImageFromLinear(reference);
    result.referenceNonUniform = nonUniformFraction(result.reference);
    result.referenceMs = msSince(t0);

    result.nominal = eyeViewError(result.nominalView, result.reference, mask);
    result.errorNominal = eyeViewErrorImage(result.nominalView, result.reference, mask, kErrorGain);
    result.nominalBlended = eyeViewError(result.nominalBlendedView, result.reference, litMask);
    result.errorNominalBlended =
        eyeViewErrorImage(result.nominalBlendedView, result.reference, litMask, kErrorGain);
    if (result.calibratedView) {
        result.calibrated = eyeViewError(*result.calibratedView, result.reference, mask);
        result.errorCalibrated =
            eyeViewErrorImage(*result.calibratedView, result.reference, mask, kErrorGain);
        result.calibratedBlended =
            eyeViewError(*result.calibratedBlendedView, result.reference, litMask);
        result.errorCalibratedBlended =
            eyeViewErrorImage(*result.calibratedBlendedView, result.reference, litMask, kErrorGain);
    }

    if (!options.outDir.empty()) {
        std::error_code ec;
        std::filesystem::create_directories(options.outDir, ec);
        if (ec) {
            return fail("cannot create '" + options.outDir.string() + "': " + ec.message());
        }
        std::vector<std::pair<const char*, const ImageRGBA8*>> files = {
            {"view-reference.png", &result.reference},
            {"view-nominal.png", &result.nominalView},
            {"error-nominal.png", &result.errorNominal},
            {"view-nominal-blended.png", &result.nominalBlendedView},
            {"error-nominal-blended.png", &result.errorNominalBlended}};
        if (result.calibratedView) {
            files.push_back({"view-calibrated.png", &*result.calibratedView});
            files.push_back({"error-calibrated.png", &*result.errorCalibrated});
            files.push_back({"view-calibrated-blended.png", &*result.calibratedBlendedView});
            files.push_back({"error-calibrated-blended.png", &*result.errorCalibratedBlended});
        }
        for (const auto& [name, image] : files) {
            if (auto s = writeImage(*image, options.outDir / name); !s) {
                return fail(s.error().message);
            }
        }
        const auto reportFile = options.outDir / "report.txt";
        std::ofstream(reportFile) << result.report();
        if (!std::ifstream(reportFile)) {
            return fail("cannot write '" + reportFile.string() + "'");
        }
        say("wrote " + std::to_string(files.size()) + " images and report.txt to " +
            options.outDir.string());
    }
    return result;
}

} // namespace speculum::node

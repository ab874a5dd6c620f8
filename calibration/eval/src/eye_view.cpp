#include "speculum/eval/eye_view.h"

#include "eye_screen.h"

#include "speculum/display/dome_projection.h"
#include "speculum/calibration/eye_view.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/display/projector_calibration.h"
#include "speculum/display/warp_lut.h"
#include "speculum/common/check.h"
#include "speculum/common/color.h"
#include "speculum/common/cube_map.h"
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

namespace speculum::eval {

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Gain of the error images: a 16 DN error shows as 64, visible without saturating the common
// small ones.
constexpr int kErrorGain = 4;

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
    // One table: the nominal row, and the calibrated one where there is a calibration (labelled
    // "calib+col" when its colour correction took part, as in every table but the first).
    const auto table = [&](const EyeViewError& nominalError,
                           const std::optional<EyeViewError>& calibratedError, bool withColour,
                           const char* calibratedNote = "") {
        out << "warp       |  mean  |  p95   |  max\n";
        out << "nominal    | " << formatError(nominalError) << "\n";
        if (calibratedError) {
            out << (withColour ? "calib+col  | " : "calibrated | ") << formatError(*calibratedError)
                << calibratedNote << "\n";
        }
    };
    out << "camera pixels: " << cameraPixels << "; lit by a projector: " << litPixels
        << " (fraction " << litFraction << "); lit by exactly one: " << singlePixels
        << "; lit by two or more: " << overlapPixels
        << " (excluded from the first table: without a colour correction doubly lit pixels "
           "are brighter by design; the tables after it include them)\n";
    out << "reference: " << referenceDescription << "; non-uniform fraction " << referenceNonUniform
        << "\n";
    out << "simulated effects in the composite: ";
    for (size_t i = 0; i < effects.size(); ++i) {
        out << (i ? ", " : "") << effects[i];
    }
    out << (effects.empty() ? "none" : "") << "\n";
    out << "|view - reference| in DN of the 8-bit sRGB-encoded images, all channels of the "
        << singlePixels << " pixels lit by exactly one projector:\n";
    table(nominal, calibrated, false);
    out << "as shown (overlaps as the projectors add them: the blend maps' work when the "
           "calibration wrote a colour correction"
        << (colourCorrected ? ", as here" : "; none here") << "), all channels of all " << litPixels
        << " lit pixels:\n";
    table(nominalAllLit, calibratedAllLit, colourCorrected);
    out << "the same after one exposure gain per view (fitted: a viewer adapts to the wall's "
           "level; nominal gain "
        << std::setprecision(3) << nominalGain;
    if (calibratedMatched) {
        out << ", calibrated " << calibratedGain;
    }
    out << std::setprecision(4) << "):\n";
    table(nominalMatched, calibratedMatched, colourCorrected);
    out << "with overlaps averaged (the ideal blend; view-*-blended.png), all channels of all "
        << litPixels << " lit pixels:\n";
    table(nominalBlended, calibratedBlended, colourCorrected,
          colourCorrected ? "  (its own blend maps: the view as shown)" : "");
    out << "the " << singlePixels
        << " pixels lit by exactly one projector after one gain per view fitted over them "
           "(nominal gain "
        << std::setprecision(3) << nominalSingleGain;
    if (calibratedSingleMatched) {
        out << ", calibrated " << calibratedSingleGain;
    }
    out << std::setprecision(4) << "):\n";
    table(nominalSingleMatched, calibratedSingleMatched, colourCorrected);
    out << "legend: error-*.png = |view - reference| x" << kErrorGain
        << " per channel on single-lit pixels; dark blue = lit by two or more projectors "
           "(excluded; error-*-blended.png includes them); black = unlit or no screen\n";
    out << std::setprecision(1) << "times: camera mapping " << mappingMs << " ms, tiles " << tilesMs
        << " ms, composite " << compositeMs << " ms, reference " << referenceMs << " ms\n";
    return out.str();
}

namespace {

Error fail(const std::string& what) {
    return makeError("renderEyeView: " + what);
}

Status checkOptions(const EyeViewOptions& options) {
    if (options.scaleDivisor < 1) {
        return fail("scale divisor " + std::to_string(options.scaleDivisor) + " must be >= 1");
    }
    if (options.cameraWidth < 1 || options.cameraHeight < 0 || !(options.cameraFovDeg >= 0.0) ||
        !(options.cameraFovDeg < 180.0) || !(std::abs(options.cameraElevationDeg) < 89.0)) {
        return fail("eye camera " + std::to_string(options.cameraWidth) + "x" +
                    std::to_string(options.cameraHeight) + ", fov " +
                    std::to_string(options.cameraFovDeg) + " deg, elevation " +
                    std::to_string(options.cameraElevationDeg) +
                    " deg: needs width >= 1, height >= 0 (0: the screen's default), 0 <= fov < "
                    "180 (0: the screen's default), |elevation| < 89");
    }
    return {};
}

// The wall (a dome or a planar wall) at the requested scale.
Expected<WallConfig> loadWall(const EyeViewOptions& options) {
    auto loaded = loadWallConfig(options.wallFile);
    if (!loaded) {
        return fail(loaded.error().message);
    }
    return options.scaleDivisor > 1 ? loaded->scaledDown(options.scaleDivisor) : loaded.value();
}

// The ideal rig, or the rig file's (geometric effects only unless photometric ones are asked
// for), with the camera moved to the viewer's eye.
Expected<calibration::SimRig> loadEyeRig(const EyeViewOptions& options, const WallConfig& wall,
                                         const display::ViewerCamera& cam) {
    if (options.rigFile.empty()) {
        return calibration::idealRig(wall, cam);
    }
    auto parsed = calibration::loadRig(options.rigFile, wall);
    if (!parsed) {
        return fail(parsed.error().message);
    }
    calibration::SimRig rig = calibration::viewerRig(parsed.value(), wall, cam);
    if (!options.photometricEffects) {
        rig.effects = calibration::geometricEffects(rig.effects);
    }
    return rig;
}

// The calibrated wall's tables, one per projector, each of the (scaled) projector size; none
// without a calibrated wall.
Expected<std::vector<display::WarpLut>>
loadCalibratedTables(const EyeViewOptions& options, const WallConfig& wall,
                     std::vector<display::ColourCorrection>* colours,
                     std::vector<Frustum>* frusta) {
    std::vector<display::WarpLut> tables;
    if (options.calibratedWallFile.empty()) {
        return tables;
    }
    auto cal = loadWallConfig(options.calibratedWallFile);
    if (!cal) {
        return fail(cal.error().message);
    }
    for (int id = 0; id < wall.nodeCount(); ++id) {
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
        // The calibrated wall at the projectors' native size, its tables resampled to this
        // run's scale as a node does (display::loadProjectorCalibration).
        WallConfig scaled = wall;
        scaled.projectors = cal->projectors;
        auto loaded = display::loadProjectorCalibration(
            scaled, id, std::filesystem::absolute(options.calibratedWallFile).parent_path());
        if (!loaded) {
            return fail(loaded.error().message);
        }
        tables.push_back(std::move((*loaded)->warp));
        // The frustum the table is expressed in: the render_frustum the calibration stored.
        auto frustum = display::tileRigFrustum(scaled, id);
        if (!frustum) {
            return fail(frustum.error().message);
        }
        frusta->push_back(*frustum);
        if (colours != nullptr) {
            colours->push_back((*loaded)->colour
                                   ? std::move(*(*loaded)->colour)
                                   : display::ColourCorrection{wall.tileWidth, wall.tileHeight});
        }
    }
    return tables;
}

// report()'s head: what was rendered.
std::string describeRun(const EyeViewOptions& options, const WallConfig& wall, const Scene& scene,
                        const display::ViewerCamera& cam, const detail::EyeScreen& screen) {
    std::ostringstream ctx;
    ctx << "eye view of " << (wall.screenType == ScreenType::Planar ? "planar" : "dome")
        << " wall '" << wall.name << "' ("
        << (options.wallFile.empty() ? "" : options.wallFile.string()) << ", scale 1/"
        << options.scaleDivisor << ": " << wall.nodeCount() << " projectors of " << wall.tileWidth
        << "x" << wall.tileHeight << "), scene '" << scene.name << "', frame " << options.frame
        << "\nrig: "
        << (options.rigFile.empty() ? std::string("ideal (true projectors = nominal)")
                                    : options.rigFile.string())
        << "; calibrated tables: "
        << (options.calibratedWallFile.empty() ? std::string("none")
                                               : options.calibratedWallFile.string())
        << "\neye camera: " << cam.width << "x" << cam.height << ", " << cam.fovDeg
        << " deg across, at the eye (" << wall.eye.x << ", " << wall.eye.y << ", " << wall.eye.z
        << "), " << screen.aim(cam) << "\n";
    return ctx.str();
}

// Where each eye-camera pixel looks and how many projectors light it.
struct CameraMapping {
    calibration::SimMapping mapping;
    std::vector<glm::dvec3> dirs;
    std::vector<std::uint8_t> coverage;
    std::vector<std::uint8_t> mask;    // 1: lit by exactly one projector, 2: by more
    std::vector<std::uint8_t> litMask; // 1: lit at all (every lit pixel counts once averaged)
};

CameraMapping buildCameraMapping(const calibration::SimRig& rig, const WallConfig& wall,
                                 EyeViewResult& result) {
    CameraMapping m{calibration::buildSimMapping(rig), {}, {}, {}, {}};
    m.dirs = display::eyeDirections(m.mapping, wall.eye);
    m.coverage = display::coverage(m.mapping);
    m.mask = maskOf(m.coverage);
    m.litMask.resize(m.coverage.size());
    for (size_t i = 0; i < m.coverage.size(); ++i) {
        m.litMask[i] = m.coverage[i] > 0 ? 1 : 0;
    }
    result.cameraPixels = static_cast<long>(m.mask.size());
    for (std::uint8_t v : m.mask) {
        result.litPixels += v >= 1;
        result.singlePixels += v == 1;
        result.overlapPixels += v >= 2;
    }
    result.litFraction = result.cameraPixels ? static_cast<double>(result.litPixels) /
                                                   static_cast<double>(result.cameraPixels)
                                             : 0.0;
    return m;
}

struct ProjectorImages {
    std::vector<ImageRGBF> nominal;
    std::vector<ImageRGBF> calibrated; // empty without calibrated tables
};

// Every node's tile exactly as speculum-node renders it: the tile's rig frustum moved by the
// frame's camera pose, then the warp pass; the nominal frustum and table, and the calibrated
// table in the frustum the calibration stored with it.
ProjectorImages renderProjectorImages(node::Renderer& renderer, const WallConfig& wall,
                                      const std::vector<detail::NominalTile>& nominal,
                                      const std::vector<display::WarpLut>& calibrated,
                                      const std::vector<Frustum>& calibratedFrusta,
                                      const std::vector<display::ColourCorrection>& colours,
                                      const CameraPose& pose,
                                      const std::function<void(const std::string&)>& say) {
    ProjectorImages images;
    for (size_t id = 0; id < nominal.size(); ++id) {
        const Frustum frustum = display::rigFrustumToWorld(nominal[id].rigFrustum, pose);
        renderer.setWarp(nominal[id].warp);
        (void)renderer.render(frustum, wall.tileWidth, wall.tileHeight);
        images.nominal.push_back(linearImageFromSrgb8(renderer.readback()));
        if (!calibrated.empty()) {
            renderer.setWarp(calibrated[id]);
            if (id < colours.size()) {
                // Failing here is a shader that does not build: a bug, not an input.
                const Status s = renderer.setColourCorrection(colours[id]);
                SPECULUM_CHECK(s.ok()) << s.error().message;
            }
            (void)renderer.render(display::rigFrustumToWorld(calibratedFrusta[id], pose),
                                  wall.tileWidth, wall.tileHeight);
            images.calibrated.push_back(linearImageFromSrgb8(renderer.readback()));
            renderer.clearColourCorrection();
        }
        say("node " + std::to_string(id) + ": tile rendered and warped (nominal" +
            (calibrated.empty() ? "" : ", calibrated") + ")");
    }
    renderer.clearWarp();
    return images;
}

// The views through the rig's true projectors: as the camera sees them (overlaps add up) and
// with overlaps averaged. A colour-corrected view's overlaps are already weighted by its blend
// maps: averaging them again would halve them, so its "blended" view is the view as shown.
void compositeViews(const calibration::SimRig& rig, const CameraMapping& m,
                    const ProjectorImages& images, int frame, EyeViewResult& result) {
    auto composite = [&](const std::vector<ImageRGBF>& projected, ImageRGBA8& blended,
                         bool average) {
        ImageRGBF view = calibration::renderCameraViewRgb(rig, m.mapping, projected, frame);
        ImageRGBA8 summed = srgb8ImageFromLinear(view);
        if (average) {
            display::averageOverlaps(view, m.coverage);
        }
        blended = srgb8ImageFromLinear(view);
        return summed;
    };
    result.nominalView = composite(images.nominal, result.nominalBlendedView, true);
    if (!images.calibrated.empty()) {
        result.calibratedBlendedView.emplace();
        result.calibratedView =
            composite(images.calibrated, *result.calibratedBlendedView, !result.colourCorrected);
    }
}

// |view - reference| after one gain on the view's linear light (least squares over the lit
// pixels): a viewer adapts to a wall's overall level, and a photometric correction trades
// brightness for uniformity, so the figure compares the picture, not the projectors' lumens.
EyeViewError exposureMatchedError(const ImageRGBA8& view, const ImageRGBA8& reference,
                                  const std::vector<std::uint8_t>& mask, double& gain) {
    double vr = 0.0, vv = 0.0;
    for (size_t i = 0; i < mask.size(); ++i) {
        if (mask[i] != 1) {
            continue;
        }
        for (size_t c = 0; c < 3; ++c) {
            const double v = linearFromSrgb8(view.pixels[i * 4 + c]);
            vr += v * linearFromSrgb8(reference.pixels[i * 4 + c]);
            vv += v * v;
        }
    }
    gain = vv > 0.0 ? vr / vv : 1.0;
    ImageRGBA8 scaled = view;
    for (size_t i = 0; i < mask.size(); ++i) {
        for (size_t c = 0; c < 3; ++c) {
            scaled.pixels[i * 4 + c] =
                srgb8FromLinear(gain * linearFromSrgb8(view.pixels[i * 4 + c]));
        }
    }
    return eyeViewError(scaled, reference, mask);
}

void measureErrors(const CameraMapping& m, EyeViewResult& result) {
    result.nominalMatched =
        exposureMatchedError(result.nominalView, result.reference, m.litMask, result.nominalGain);
    if (result.calibratedView) {
        double gain = 1.0;
        result.calibratedMatched =
            exposureMatchedError(*result.calibratedView, result.reference, m.litMask, gain);
        result.calibratedGain = gain;
    }
    result.nominalSingleMatched = exposureMatchedError(result.nominalView, result.reference, m.mask,
                                                       result.nominalSingleGain);
    if (result.calibratedView) {
        result.calibratedSingleMatched = exposureMatchedError(
            *result.calibratedView, result.reference, m.mask, result.calibratedSingleGain);
    }
    result.nominal = eyeViewError(result.nominalView, result.reference, m.mask);
    result.nominalAllLit = eyeViewError(result.nominalView, result.reference, m.litMask);
    if (result.calibratedView) {
        result.calibratedAllLit = eyeViewError(*result.calibratedView, result.reference, m.litMask);
    }
    result.errorNominal =
        eyeViewErrorImage(result.nominalView, result.reference, m.mask, kErrorGain);
    result.nominalBlended = eyeViewError(result.nominalBlendedView, result.reference, m.litMask);
    result.errorNominalBlended =
        eyeViewErrorImage(result.nominalBlendedView, result.reference, m.litMask, kErrorGain);
    if (result.calibratedView) {
        result.calibrated = eyeViewError(*result.calibratedView, result.reference, m.mask);
        result.errorCalibrated =
            eyeViewErrorImage(*result.calibratedView, result.reference, m.mask, kErrorGain);
        result.calibratedBlended =
            eyeViewError(*result.calibratedBlendedView, result.reference, m.litMask);
        result.errorCalibratedBlended = eyeViewErrorImage(*result.calibratedBlendedView,
                                                          result.reference, m.litMask, kErrorGain);
    }
}

Status writeOutputs(const EyeViewResult& result, const std::filesystem::path& outDir,
                    const std::function<void(const std::string&)>& say) {
    std::error_code ec;
    std::filesystem::create_directories(outDir, ec);
    if (ec) {
        return fail("cannot create '" + outDir.string() + "': " + ec.message());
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
        if (auto s = writeImage(*image, outDir / name); !s) {
            return fail(s.error().message);
        }
    }
    const auto reportFile = outDir / "report.txt";
    std::ofstream(reportFile) << result.report();
    if (!std::ifstream(reportFile)) {
        return fail("cannot write '" + reportFile.string() + "'");
    }
    say("wrote " + std::to_string(files.size()) + " images and report.txt to " + outDir.string());
    return {};
}

} // namespace

Expected<EyeViewResult> renderEyeView(const EyeViewOptions& options) {
    auto say = [&](const std::string& s) {
        if (options.progress) {
            options.progress(s);
        }
    };
    SPECULUM_TRY(checkOptions(options));
    auto wall = loadWall(options);
    if (!wall) {
        return wall.error();
    }
    const std::unique_ptr<detail::EyeScreen> screen = detail::makeEyeScreen(*wall);
    const display::ViewerCamera cam = screen->camera(options);
    auto rig = loadEyeRig(options, *wall, cam);
    if (!rig) {
        return rig.error();
    }
    std::vector<display::ColourCorrection> colours;
    std::vector<Frustum> calibratedFrusta;
    auto calibratedTables = loadCalibratedTables(options, *wall, &colours, &calibratedFrusta);
    if (!calibratedTables) {
        return calibratedTables.error();
    }
    auto scene =
        options.sceneFile.empty() ? Expected<Scene>(defaultScene()) : loadScene(options.sceneFile);
    if (!scene) {
        return fail(scene.error().message);
    }

    EyeViewResult result;
    result.effects = rig->effects.enabled();
    result.context = describeRun(options, *wall, *scene, cam, *screen);

    say("building the eye camera's mapping (" + std::to_string(cam.width) + "x" +
        std::to_string(cam.height) + ")");
    auto t0 = Clock::now();
    const CameraMapping mapping = buildCameraMapping(*rig, *wall, result);
    result.mappingMs = msSince(t0);

    std::vector<detail::NominalTile> nominal;
    for (int id = 0; id < wall->nodeCount(); ++id) {
        auto p = screen->nominalTile(id);
        if (!p) {
            return fail(p.error().message);
        }
        nominal.push_back(std::move(p.value()));
    }

    auto gl = node::GlContext::createHeadless();
    if (!gl) {
        return fail(gl.error().message);
    }
    auto created = node::Renderer::create(*scene, options.settings);
    if (!created) {
        return fail(created.error().message);
    }
    node::Renderer& renderer = *created.value();
    const double t = options.frame / scene->fps;
    for (size_t i = 0; i < scene->objects.size(); ++i) {
        renderer.setModelMatrix(i, scene->objects[i].modelAt(t));
    }
    const CameraPose pose = scene->cameraAt(t);

    t0 = Clock::now();
    const ProjectorImages images = renderProjectorImages(
        renderer, *wall, nominal, *calibratedTables, calibratedFrusta, colours, pose, say);
    for (const auto& c : colours) {
        result.colourCorrected = result.colourCorrected || !c.isIdentity();
    }
    result.tilesMs = msSince(t0);

    say("compositing through the rig's true projectors into the eye camera");
    t0 = Clock::now();
    compositeViews(*rig, mapping, images, options.frame, result);
    result.compositeMs = msSince(t0);

    t0 = Clock::now();
    const detail::Reference reference =
        screen->reference(renderer, pose, *rig, mapping.dirs, nominal, options);
    result.referenceDescription = reference.description;
    say("reference: " + reference.description);
    result.reference = srgb8ImageFromLinear(reference.image);
    result.referenceNonUniform = nonUniformFraction(result.reference);
    result.referenceMs = msSince(t0);

    measureErrors(mapping, result);
    if (!options.outDir.empty()) {
        SPECULUM_TRY(writeOutputs(result, options.outDir, say));
    }
    return result;
}

} // namespace speculum::eval

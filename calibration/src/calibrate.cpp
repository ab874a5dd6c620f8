#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/photometric.h"
#include "speculum/display/colour_correction.h"

#include "speculum/calibration/dome_fit.h"
#include "speculum/calibration/planar_fit.h"
#include "speculum/display/dome_projection.h"
#include "speculum/display/projector_calibration.h"
#include "speculum/calibration/structured_light.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/display/warp_lut.h"

#include "speculum/common/check.h"
#include "speculum/common/image.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

namespace speculum::calibration {

namespace {

void compare(const display::WarpLut& a, const display::WarpLut& truth, long& n, double& rms,
             double& maxErr, double* p99 = nullptr) {
    double sum = 0.0;
    n = 0;
    maxErr = 0.0;
    std::vector<double> errors;
    for (int y = 0; y < a.height; ++y) {
        for (int x = 0; x < a.width; ++x) {
            const float* p = a.at(x, y);
            const float* t = truth.at(x, y);
            if (!(p[2] > 0.0f && t[2] > 0.0f)) {
                continue;
            }
            double dx = (double(p[0]) - t[0]) * a.width;
            double dy = (double(p[1]) - t[1]) * a.height;
            double e = std::sqrt(dx * dx + dy * dy);
            sum += e * e;
            maxErr = std::max(maxErr, e);
            ++n;
            if (p99) {
                errors.push_back(e);
            }
        }
    }
    rms = n ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
    if (p99) {
        *p99 = 0.0;
        if (!errors.empty()) {
            const auto k =
                static_cast<std::ptrdiff_t>(0.99 * static_cast<double>(errors.size() - 1));
            std::nth_element(errors.begin(), errors.begin() + k, errors.end());
            *p99 = errors[static_cast<size_t>(k)];
        }
    }
}

// Bilinear lookup of a table at a (true) projector pixel; false where any tap is unconfident.
bool sampleTable(const display::WarpLut& lut, const glm::dvec2& pixel, glm::dvec2& uv) {
    int x0 = static_cast<int>(std::floor(pixel.x));
    int y0 = static_cast<int>(std::floor(pixel.y));
    if (x0 < 0 || y0 < 0 || x0 + 1 >= lut.width || y0 + 1 >= lut.height) {
        return false;
    }
    double fx = pixel.x - x0, fy = pixel.y - y0;
    uv = glm::dvec2(0.0);
    for (int j = 0; j < 2; ++j) {
        for (int i = 0; i < 2; ++i) {
            const float* t = lut.at(x0 + i, y0 + j);
            if (!(t[2] > 0.0f)) {
                return false;
            }
            double w = (i ? fx : 1.0 - fx) * (j ? fy : 1.0 - fy);
            uv += w * glm::dvec2(t[0], t[1]);
        }
    }
    return true;
}

// Line of sight from the eye for a table's tile uv in `frustum`.
glm::dvec3 sightOf(const Frustum& frustum, const glm::dvec2& uv) {
    glm::dvec4 far = glm::inverse(frustum.projection * frustum.view) *
                     glm::dvec4(2.0 * uv.x - 1.0, 1.0 - 2.0 * uv.y, 1.0, 1.0);
    return glm::normalize(glm::dvec3(far) / far.w - frustum.eyeWorld);
}

// Test content on the sphere of directions from the eye: grid lines every 5 degrees of
// azimuth and elevation, 1 degree wide with smooth edges, so projectors of any resolution here
// can show them and the comparison measures alignment rather than aliasing.
float gridContent(const glm::dvec3& dir) {
    constexpr double kStepDeg = 5.0;
    constexpr double kLineDeg = 1.0;
    double az = std::atan2(dir.x, -dir.z) * 180.0 / M_PI;
    double el = std::asin(std::clamp(dir.y, -1.0, 1.0)) * 180.0 / M_PI;
    auto line = [&](double a) {
        double d = std::abs(a / kStepDeg - std::round(a / kStepDeg)) * kStepDeg;
        double t = std::clamp(1.0 - d / kLineDeg, 0.0, 1.0);
        return t * t * (3.0 - 2.0 * t);
    };
    double v = std::max(line(az) * std::cos(el * M_PI / 180.0) + 0.0, line(el));
    return static_cast<float>(40.0 + 180.0 * std::clamp(v, 0.0, 1.0));
}

ImageRGBA8 toImage(const GreyImage& g, double scale) {
    ImageRGBA8 out{g.width, g.height, std::vector<std::uint8_t>(g.pixels.size() * 4, 255)};
    for (size_t i = 0; i < g.pixels.size(); ++i) {
        auto v = static_cast<std::uint8_t>(std::clamp(g.pixels[i] * scale, 0.0, 255.0));
        out.pixels[i * 4] = out.pixels[i * 4 + 1] = out.pixels[i * 4 + 2] = v;
    }
    return out;
}

} // namespace

namespace {

// What measureProjectors needs to show, capture and fit one projector.
struct MeasureContext {
    const WallConfig& wall;
    const std::vector<glm::dvec3>& cameraDomePoints;
    int cameraWidth;
    int cameraHeight;
    const display::PatternConfig& patterns;
    const display::PatternLayout& layout;
    display::PatternDisplay& display;
    CameraSource& camera;
    const MeasureOptions& options;

    void say(const std::string& s) const {
        if (options.progress) {
            options.progress(s);
        }
    }
};

// Every frame of the sequence shown on projector `id` and captured, in display::PatternLayout
// order.
Expected<std::vector<GreyImage>> captureSequence(const MeasureContext& ctx, int id,
                                                 const std::string& who) {
    const int count = ctx.layout.count();
    const int every = std::max(1, ctx.options.progressEvery);
    std::vector<GreyImage> captures;
    captures.reserve(static_cast<size_t>(count));
    for (int k = 0; k < count; ++k) {
        const display::PatternSpec spec = display::patternSpecAt(ctx.layout, k);
        const std::string what = who + " (node " + std::to_string(id) + "): pattern " +
                                 std::to_string(k + 1) + "/" + std::to_string(count);
        if (auto st = ctx.display.show(id, spec); !st) {
            return makeError("measureProjectors: " + what + " (" + display::describePattern(spec) +
                             "): " + st.error().message);
        }
        auto frame = ctx.camera.capture();
        if (!frame) {
            return makeError("measureProjectors: " + what + ": " + frame.error().message);
        }
        if (frame->width != ctx.cameraWidth || frame->height != ctx.cameraHeight) {
            return makeError("measureProjectors: " + what + ": " + ctx.camera.describe() +
                             " delivered " + std::to_string(frame->width) + "x" +
                             std::to_string(frame->height) + ", the camera model is " +
                             std::to_string(ctx.cameraWidth) + "x" +
                             std::to_string(ctx.cameraHeight));
        }
        captures.push_back(std::move(frame.value()));
        if ((k + 1) % every == 0 || k + 1 == count) {
            ctx.say(what);
        }
    }
    return captures;
}

// Projector pixel -> dome point of every valid decoded camera pixel that sees the screen,
// weighted by the decoder's confidence.
std::vector<DomeCorrespondence> domeCorrespondences(const CorrespondenceMap& decoded,
                                                    const std::vector<glm::dvec3>& domePoints) {
    std::vector<DomeCorrespondence> corrs;
    for (size_t c = 0; c < decoded.pixels.size(); ++c) {
        const auto& d = decoded.pixels[c];
        const glm::dvec3& dome = domePoints[c];
        if (d.flag != CorrespondenceFlag::Valid || !std::isfinite(dome.x)) {
            continue;
        }
        // The decoder's pixel i spans [i, i + 1); the models put pixel centres at integers.
        corrs.push_back({d.projector - glm::dvec2(0.5), dome, double(d.confidence)});
    }
    return corrs;
}

// Projector `id` shown, captured and decoded.
Expected<CorrespondenceMap> decodeProjector(const MeasureContext& ctx, int id) {
    const std::string who =
        "projector " + std::to_string(id + 1) + "/" + std::to_string(ctx.wall.nodeCount());
    auto captures = captureSequence(ctx, id, who);
    if (!captures) {
        return captures.error();
    }
    auto decoded = decodeStructuredLight(ctx.patterns, captures.value(), ctx.options.decode);
    if (!decoded) {
        return makeError("measureProjectors: " + who + ": " + decoded.error().message);
    }
    return decoded;
}

// Pixels of `fitted` (the table in the fitted model's own frustum) that land on the dome, and
// those of them `table` (the same in the node's frustum) leaves black.
void countLost(const display::WarpLut& fitted, const display::WarpLut& table, long& lit,
               long& lost) {
    lit = lost = 0;
    for (int y = 0; y < fitted.height; ++y) {
        for (int x = 0; x < fitted.width; ++x) {
            if (fitted.at(x, y)[2] > 0.0f) {
                ++lit;
                lost += !(table.at(x, y)[2] > 0.0f);
            }
        }
    }
}

// The node renders with the frustum re-fitted to what the projector lights: from `fitted` (the
// fitted table in `fittedFrustum`'s uv, confident wherever the projector lights the screen,
// uv beyond [0, 1] kept) and m.nominalFrustum, m's render frustum, its extents for the wall
// file, its table expressed in it, and the lit pixels lost with it and with the nominal one.
void refitRenderFrustum(const display::WarpLut& fitted, const Frustum& fittedFrustum,
                        ProjectorMeasurement& m) {
    countLost(fitted, display::warpInFrustum(fitted, fittedFrustum, m.nominalFrustum), m.litPixels,
              m.nominalLostPixels);
    auto refit = display::boundingRenderFrustum(fitted, fittedFrustum, m.nominalFrustum,
                                                kRenderFrustumMarginPx);
    m.renderFrustum = refit ? *refit : m.nominalFrustum;
    m.renderExtents.reset();
    if (refit) {
        m.renderExtents = extentsOf(*refit);
    }
    m.table = display::warpInFrustum(fitted, fittedFrustum, m.renderFrustum);
    countLost(fitted, m.table, m.litPixels, m.lostPixels);
}

// Projector pixel -> wall pixel (planarWallPixel) of every valid decoded camera pixel that sees
// the planar screen, weighted by the decoder's confidence.
std::vector<PlanarCorrespondence> planarCorrespondences(const WallConfig& wall,
                                                        const CorrespondenceMap& decoded,
                                                        const std::vector<glm::dvec3>& points) {
    std::vector<PlanarCorrespondence> corrs;
    for (size_t c = 0; c < decoded.pixels.size(); ++c) {
        const Correspondence& d = decoded.pixels[c];
        const glm::dvec3& p = points[c];
        if (d.flag != CorrespondenceFlag::Valid || !std::isfinite(p.x)) {
            continue;
        }
        // As domeCorrespondences: decoder pixel i spans [i, i + 1), model centres at integers.
        corrs.push_back({d.projector - glm::dvec2(0.5), planarWallPixel(wall, p),
                         static_cast<double>(d.confidence)});
    }
    return corrs;
}

// What both screens' fits say while fitting and when a step fails, in the same words.
void sayFitting(const MeasureOptions& options, const std::string& who, size_t correspondences) {
    if (options.progress) {
        options.progress(who + ": " + std::to_string(correspondences) +
                         " correspondences, fitting");
    }
}
Error projectorFailure(int id, const Error& e) {
    return makeError("measureProjectors: projector " + std::to_string(id) + ": " + e.message);
}

// A dome projector's fit: its model from `initialGuess` plus the per-pixel residual; the
// table in the nominal dome frustum's frame re-fitted.
Expected<ProjectorMeasurement> fitDomeProjector(const WallConfig& wall, int id,
                                                const CorrespondenceMap& decoded,
                                                const std::vector<glm::dvec3>& cameraDomePoints,
                                                const ProjectorModel& initialGuess,
                                                const MeasureOptions& options,
                                                const std::string& who) {
    const std::vector<DomeCorrespondence> corrs = domeCorrespondences(decoded, cameraDomePoints);
    sayFitting(options, who, corrs.size());
    auto fit = fitDomeWarp(wall, id, corrs, initialGuess);
    if (!fit) {
        return projectorFailure(id, fit.error());
    }
    auto nominal = display::nominalDomeProjection(wall, id);
    if (!nominal) {
        return projectorFailure(id, nominal.error());
    }
    ProjectorMeasurement m;
    m.id = id;
    m.correspondences = static_cast<long>(corrs.size());
    m.fitRmsPx = fit->rmsPx;
    m.model = fit->model;
    m.screenImage = std::make_shared<DomeScreenImage>(fit->model, makeDomeModel(wall));
    m.extrapolatedPixels = fit->extrapolatedPixels;
    m.nominalFrustum = nominal->rigFrustum;
    refitRenderFrustum(fit->warp, fit->rigFrustum, m);
    return m;
}

// A planar projector's fit: homography plus residual from the wall pixels the camera pixels
// see; the fitted table is in the tile's own frustum with the light beyond the tile kept, so
// the same re-fit as a dome's gives the frustum that holds it all.
Expected<ProjectorMeasurement> fitPlanarProjector(const WallConfig& wall, int id,
                                                  const CorrespondenceMap& decoded,
                                                  const std::vector<glm::dvec3>& cameraWallPoints,
                                                  const MeasureOptions& options,
                                                  const std::string& who) {
    const std::vector<PlanarCorrespondence> corrs =
        planarCorrespondences(wall, decoded, cameraWallPoints);
    sayFitting(options, who, corrs.size());
    auto fit = fitPlanarWarp(wall, id, corrs);
    if (!fit) {
        return projectorFailure(id, fit.error());
    }
    // The node's own frame for the tile (eye where the wall puts it), so the table, its
    // render_frustum and the node agree; the fitted uv are the tile rectangle's, whatever eye.
    auto nominal = display::nominalTileRigFrustum(wall, id);
    if (!nominal) {
        return projectorFailure(id, nominal.error());
    }
    ProjectorMeasurement m;
    m.id = id;
    m.correspondences = static_cast<long>(corrs.size());
    m.fitRmsPx = fit->rmsPx;
    m.screenImage = std::make_shared<PlanarScreenImage>(wall, fit->model);
    m.nominalFrustum = *nominal;
    refitRenderFrustum(fit->warp, m.nominalFrustum, m);
    if (options.progress) {
        options.progress(who + ": homography RMS " + std::to_string(fit->homographyRmsPx) +
                         " wall px, with residual " + std::to_string(fit->rmsPx));
    }
    return m;
}

// Projector `id`'s decoded map fitted (dome or planar); its table in the render frustum
// re-fitted to its light.
Expected<ProjectorMeasurement> fitProjector(const WallConfig& wall, int id,
                                            const CorrespondenceMap& decoded,
                                            const std::vector<glm::dvec3>& cameraDomePoints,
                                            const ProjectorModel& initialGuess,
                                            const MeasureOptions& options) {
    const std::string who =
        "projector " + std::to_string(id + 1) + "/" + std::to_string(wall.nodeCount());
    auto fitted =
        wall.screenType == ScreenType::Planar
            ? fitPlanarProjector(wall, id, decoded, cameraDomePoints, options, who)
            : fitDomeProjector(wall, id, decoded, cameraDomePoints, initialGuess, options, who);
    if (!fitted) {
        return fitted.error();
    }
    ProjectorMeasurement& m = fitted.value();
    if (options.progress) {
        std::ostringstream w;
        w << std::fixed << std::setprecision(2) << who << ": render frustum re-fitted ("
          << m.nominalLostPixels << " of " << m.litPixels << " lit pixels, "
          << 100.0 * m.nominalLostFraction() << " %, outside the nominal one)";
        options.progress(w.str());
    }
    if (m.lostFraction() > kLostFractionWarning && options.progress) {
        std::ostringstream w;
        w << std::fixed << std::setprecision(2) << "warning: " << who << ": " << m.lostPixels
          << " of its " << m.litPixels << " lit pixels (" << 100.0 * m.lostFraction()
          << " %) fall outside the node's render frustum and stay black";
        options.progress(w.str());
    }
    return fitted;
}

// What measureProjectors checks before it shows anything.
Status checkMeasureInputs(const WallConfig& wall, size_t guesses, size_t domePoints,
                          int cameraWidth, int cameraHeight) {
    const int n = wall.nodeCount();
    if (static_cast<int>(guesses) != n) {
        return makeError("measureProjectors: " + std::to_string(guesses) +
                         " initial projector models for " + std::to_string(n) + " projectors");
    }
    if (cameraWidth < 1 || cameraHeight < 1 ||
        domePoints != static_cast<size_t>(cameraWidth) * static_cast<size_t>(cameraHeight)) {
        return makeError("measureProjectors: " + std::to_string(domePoints) +
                         " camera dome points for a " + std::to_string(cameraWidth) + "x" +
                         std::to_string(cameraHeight) + " camera");
    }
    return {};
}

// The structured light's decoding settings of a calibration run.
MeasureOptions measureOptionsOf(const CalibrateOptions& options) {
    MeasureOptions measure;
    measure.phasePeriod = options.phasePeriod;
    measure.phaseSteps = options.phaseSteps;
    measure.progress = options.progress;
    return measure;
}

// The simulated camera's response, which the structured light's decoder needs first (it assumes
// a linear camera: every capture is linearised); 1 where measuresCameraResponse says no.
Expected<double> simulatedCameraGamma(const CalibrateOptions& options, const SimRig& rig,
                                      const SimMapping& mapping, int nodes) {
    if (!measuresCameraResponse(options, rig)) {
        return 1.0;
    }
    if (options.progress) {
        options.progress(std::string(options.photometric ? "photometry: " : "") +
                         "camera response (two exposures), before the structured light");
    }
    SimulatedPhotometricRig photometricRig(rig, mapping);
    auto g = measureCameraResponse(photometricRig, nodes);
    if (!g) {
        return makeError("calibrateSimulatedRig: " + g.error().message);
    }
    return *g;
}

} // namespace

bool measuresCameraResponse(const CalibrateOptions& options, const SimRig& rig) {
    return options.photometric || rig.effects.cameraResponse.has_value();
}

Expected<std::vector<ProjectorMeasurement>> measureProjectors(
    const WallConfig& wall, const std::vector<glm::dvec3>& cameraDomePoints, int cameraWidth,
    int cameraHeight, const std::vector<ProjectorModel>& initialGuesses,
    display::PatternDisplay& display, CameraSource& camera, const MeasureOptions& options) {
    SPECULUM_TRY(checkMeasureInputs(wall, initialGuesses.size(), cameraDomePoints.size(),
                                    cameraWidth, cameraHeight));
    const display::PatternConfig patterns{wall.tileWidth, wall.tileHeight, options.phasePeriod,
                                          options.phaseSteps};
    auto layout = display::patternLayout(patterns);
    if (!layout) {
        return makeError("measureProjectors: " + layout.error().message);
    }
    const MeasureContext ctx{wall,    cameraDomePoints, cameraWidth, cameraHeight, patterns,
                             *layout, display,          camera,      options};
    std::vector<ProjectorMeasurement> out;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        // One projector's captures and decode at a time: the next one's replace them.
        auto decoded = decodeProjector(ctx, id);
        if (!decoded) {
            return decoded.error();
        }
        auto m = fitProjector(wall, id, decoded.value(), cameraDomePoints,
                              initialGuesses[static_cast<size_t>(id)], options);
        if (!m) {
            return m.error();
        }
        out.push_back(std::move(m).value());
    }
    return out;
}

Expected<std::vector<CorrespondenceMap>> decodeProjectors(const WallConfig& wall, int cameraWidth,
                                                          int cameraHeight,
                                                          display::PatternDisplay& display,
                                                          CameraSource& camera,
                                                          const MeasureOptions& options) {
    const std::vector<glm::dvec3> noPoints;
    const display::PatternConfig patterns{wall.tileWidth, wall.tileHeight, options.phasePeriod,
                                          options.phaseSteps};
    auto layout = display::patternLayout(patterns);
    if (!layout) {
        return makeError("decodeProjectors: " + layout.error().message);
    }
    const MeasureContext ctx{wall,    noPoints, cameraWidth, cameraHeight, patterns,
                             *layout, display,  camera,      options};
    std::vector<CorrespondenceMap> out;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        auto decoded = decodeProjector(ctx, id);
        if (!decoded) {
            return decoded.error();
        }
        out.push_back(std::move(decoded).value());
    }
    return out;
}

Expected<std::vector<ProjectorMeasurement>>
fitProjectors(const WallConfig& wall, const std::vector<glm::dvec3>& cameraDomePoints,
              const std::vector<CorrespondenceMap>& decoded,
              const std::vector<ProjectorModel>& initialGuesses, const MeasureOptions& options) {
    if (decoded.size() != static_cast<size_t>(wall.nodeCount())) {
        return makeError("fitProjectors: " + std::to_string(decoded.size()) + " decoded maps for " +
                         std::to_string(wall.nodeCount()) + " projectors");
    }
    std::vector<ProjectorMeasurement> out;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        const CorrespondenceMap& map = decoded[static_cast<size_t>(id)];
        SPECULUM_TRY(checkMeasureInputs(wall, initialGuesses.size(), cameraDomePoints.size(),
                                        map.width, map.height));
        auto m = fitProjector(wall, id, map, cameraDomePoints,
                              initialGuesses[static_cast<size_t>(id)], options);
        if (!m) {
            return m.error();
        }
        out.push_back(std::move(m).value());
    }
    return out;
}

std::vector<CameraObservation> cameraObservations(const std::vector<CorrespondenceMap>& decoded) {
    std::vector<CameraObservation> out;
    for (size_t j = 0; j < decoded.size(); ++j) {
        const CorrespondenceMap& map = decoded[j];
        const auto w = static_cast<size_t>(std::max(1, map.width));
        for (size_t c = 0; c < map.pixels.size(); ++c) {
            const Correspondence& d = map.pixels[c];
            if (d.flag != CorrespondenceFlag::Valid || !(d.confidence > 0.0f)) {
                continue;
            }
            // The decoder's pixel i spans [i, i + 1); the models put pixel centres at integers.
            out.push_back({static_cast<int>(j),
                           glm::dvec2(static_cast<double>(c % w), static_cast<double>(c / w)),
                           d.projector - glm::dvec2(0.5), static_cast<double>(d.confidence)});
        }
    }
    return out;
}

ScreenImages fittedScreenImages(const std::vector<ProjectorMeasurement>& measured) {
    ScreenImages out;
    for (const ProjectorMeasurement& m : measured) {
        SPECULUM_CHECK(m.screenImage != nullptr)
            << "fittedScreenImages: projector " << m.id << " has no fitted screen image";
        out.push_back(m.screenImage);
    }
    return out;
}

ProjectorModel nominalProjector(const WallConfig& wall, int id) {
    return wall.screenType == ScreenType::Planar
               ? nominalPlanarProjector(wall, id)
               : nominalDomeProjector(wall, makeDomeModel(wall), id);
}

// Fiducial `k` (0..3) at `point` as `camera` finds it: its projection moved by errorPx times
// the k-th of a fixed pattern; nullopt where the camera does not see it.
static std::optional<DomeFiducial> seenFiducial(const ProjectorModel& camera,
                                                const glm::dvec3& point, int k, double errorPx) {
    // About unit length each, in different directions: a finder's errors, not a shift.
    const glm::dvec2 error[] = {{0.8, -0.5}, {-0.6, 0.9}, {0.4, 0.7}, {-0.9, -0.3}};
    auto px = camera.project(point);
    if (!px || !camera.contains(*px)) {
        return std::nullopt;
    }
    return DomeFiducial{point, *px + errorPx * error[static_cast<size_t>(k) % 4]};
}

std::vector<DomeFiducial> simulatedFiducials(const DomeModel& dome, const ProjectorModel& camera,
                                             int count, double errorPx) {
    constexpr double kDeg = M_PI / 180.0;
    const DomeCoord where[] = {{0.0, 90.0 * kDeg},
                               {0.0, 10.0 * kDeg},
                               {-60.0 * kDeg, 15.0 * kDeg},
                               {60.0 * kDeg, 15.0 * kDeg}};
    std::vector<DomeFiducial> out;
    for (int k = 0; k < std::clamp(count, 0, 4); ++k) {
        if (auto f = seenFiducial(camera, dome.pointAt(where[k]), k, errorPx)) {
            out.push_back(*f);
        }
    }
    return out;
}

std::vector<DomeFiducial> simulatedPlanarFiducials(const WallConfig& wall,
                                                   const ProjectorModel& camera, int count,
                                                   double errorPx) {
    SPECULUM_CHECK(wall.screenType == ScreenType::Planar)
        << "simulatedPlanarFiducials: a planar wall's fiducials";
    // 5 %: marks a user can stick on the screen inside its frame, and spread as far as that.
    constexpr double kInset = 0.05;
    const double w = wall.totalWidth(), h = wall.totalHeight();
    const glm::dvec2 where[] = {{kInset * w, kInset * h},
                                {(1.0 - kInset) * w, kInset * h},
                                {(1.0 - kInset) * w, (1.0 - kInset) * h},
                                {kInset * w, (1.0 - kInset) * h}};
    std::vector<DomeFiducial> out;
    for (int k = 0; k < std::clamp(count, 0, 4); ++k) {
        if (auto f = seenFiducial(camera, planarWallPoint(wall, where[k]), k, errorPx)) {
            out.push_back(*f);
        }
    }
    return out;
}

ProjectorModel perturbedCameraGuess(const ProjectorModel& camera, double offsetM,
                                    double rotationDeg) {
    // Oblique, so the guess is off along and about every axis at once.
    const glm::dvec3 offsetDir = glm::normalize(glm::dvec3(1.0, -0.6, 0.8));
    const glm::dvec3 axis = glm::normalize(glm::dvec3(0.4, 1.0, -0.7));
    const double a = rotationDeg * M_PI / 180.0;
    const glm::dmat3 k(0.0, axis.z, -axis.y, -axis.z, 0.0, axis.x, axis.y, -axis.x, 0.0);
    const glm::dmat3 turn = glm::dmat3(1.0) + std::sin(a) * k + (1.0 - std::cos(a)) * (k * k);
    return ProjectorModel(
        camera.intrinsics(), camera.distortion(),
        Pose{turn * camera.pose().rotation, camera.pose().position + offsetM * offsetDir});
}

ProjectorModel simulatedCameraGuess(const ProjectorModel& camera, const CalibrateOptions& options) {
    const ProjectorModel posed =
        perturbedCameraGuess(camera, options.cameraGuessOffsetM, options.cameraGuessRotationDeg);
    if (!options.estimateCameraIntrinsics) {
        return posed;
    }
    Intrinsics in = camera.intrinsics();
    in.fx *= 1.0 + options.cameraIntrinsicsGuessError;
    in.fy *= 1.0 + options.cameraIntrinsicsGuessError;
    return ProjectorModel(in, Distortion{}, posed.pose());
}

namespace {

// compareWithTruth on a planar wall: the true projector's pixel through its lens onto the
// screen, in the tile's pixels (beyond its edge included, as on the dome: the errors keep their
// units); the uncalibrated node's identity table only within the tile.
Status comparePlanarWithTruth(const WallConfig& wall, const SimRig& rig, int id,
                              const display::WarpLut& table, const Frustum& tableFrustum,
                              ProjectorReport& report) {
    if (!rig.planar) {
        return makeError("compareWithTruth: projector " + std::to_string(id) +
                         ": a planar wall's rig without a planar screen");
    }
    const ProjectorModel& truth = rig.trueProjectors.at(static_cast<size_t>(id));
    auto nominal = display::nominalTileRigFrustum(wall, id);
    if (!nominal) {
        return makeError("compareWithTruth: projector " + std::to_string(id) + ": " +
                         nominal.error().message);
    }
    const Frustum& nominalFrustum = *nominal;
    const display::WarpLut trueOnScreen = planarWarpFrom(
        wall, id,
        [&](const glm::dvec2& px) -> std::optional<glm::dvec2> {
            Expected<Ray> ray = truth.pixelRay(px);
            if (!ray) {
                return std::nullopt;
            }
            auto p = planarScreenPoint(*rig.planar, *ray);
            return p ? std::optional<glm::dvec2>(planarWallPixel(wall, *p)) : std::nullopt;
        },
        display::FrustumEdge::Keep);
    const display::WarpLut trueNominal =
        display::warpInFrustum(trueOnScreen, nominalFrustum, nominalFrustum);
    compare(display::warpInFrustum(table, tableFrustum, nominalFrustum, display::FrustumEdge::Keep),
            trueOnScreen, report.comparedPixels, report.warpRmsPx, report.warpMaxPx,
            &report.warpP99Px);
    long nominalCompared = 0;
    compare(display::WarpLut::identity(wall.tileWidth, wall.tileHeight), trueNominal,
            nominalCompared, report.nominalRmsPx, report.nominalMaxPx);
    return {};
}

} // namespace

Status compareWithTruth(const WallConfig& wall, const SimRig& rig, int id,
                        const display::WarpLut& table, const Frustum& tableFrustum,
                        ProjectorReport& report) {
    if (wall.screenType == ScreenType::Planar) {
        return comparePlanarWithTruth(wall, rig, id, table, tableFrustum, report);
    }
    auto nominal = display::nominalDomeProjection(wall, id);
    auto truth = display::domeProjection(wall, id, rig.trueProjectors.at(static_cast<size_t>(id)));
    if (!nominal || !truth) {
        return makeError("compareWithTruth: projector " + std::to_string(id) + " misses the dome");
    }
    const Frustum& f = nominal->rigFrustum;
    const display::WarpLut trueTable =
        display::warpInFrustum(truth->warp, truth->rigFrustum, f, display::FrustumEdge::Keep);
    compare(display::warpInFrustum(table, tableFrustum, f, display::FrustumEdge::Keep), trueTable,
            report.comparedPixels, report.warpRmsPx, report.warpMaxPx, &report.warpP99Px);
    long nominalCompared = 0;
    compare(nominal->warp, trueTable, nominalCompared, report.nominalRmsPx, report.nominalMaxPx);
    return {};
}

Expected<std::unique_ptr<SimulatedPatternDisplay>>
SimulatedPatternDisplay::create(const WallConfig& wall, const display::PatternConfig& patterns,
                                SimulatedCameraSource& camera) {
    auto layout = display::patternLayout(patterns);
    if (!layout) {
        return layout.error();
    }
    std::unique_ptr<SimulatedPatternDisplay> d(new SimulatedPatternDisplay(camera));
    d->mConfig = patterns;
    d->mLayout = layout.value();
    d->mBlack = GreyImage{wall.tileWidth, wall.tileHeight,
                          std::vector<float>(static_cast<size_t>(wall.tileWidth) *
                                             static_cast<size_t>(wall.tileHeight))};
    d->mCount = wall.nodeCount();
    return d;
}

Status SimulatedPatternDisplay::show(int projector, const display::PatternSpec& spec) {
    if (projector < 0 || projector >= mCount) {
        return makeError("SimulatedPatternDisplay::show: projector " + std::to_string(projector) +
                         " outside 0.." + std::to_string(mCount - 1));
    }
    auto shown = display::patternFrame(mConfig, mLayout, spec, "SimulatedPatternDisplay::show");
    if (!shown) {
        return shown.error();
    }
    for (float& v : shown->frame.pixels) {
        v *= static_cast<float>(kSimulatedPatternLevel);
    }
    if (mLit >= 0 && mLit != projector) {
        mCamera.setProjectorImage(mLit, mBlack);
    }
    mCamera.setProjectorImage(projector, std::move(shown->frame));
    mLit = projector;
    mCamera.setNoiseFrame(projector * 1000 + shown->index);
    return {};
}

std::string CalibrationReport::table() const {
    std::ostringstream out;
    out << "simulated effects: ";
    for (size_t i = 0; i < effects.size(); ++i) {
        out << (i ? ", " : "") << effects[i];
    }
    out << (effects.empty() ? "none" : "") << "\n";
    out << "projector | correspondences | fit RMS px | calibrated warp RMS / max px | "
           "nominal warp RMS / max px | compared px | extrapolated px\n";
    out << std::fixed;
    for (const ProjectorReport& p : projectors) {
        out << std::setw(9) << p.id << " | " << std::setw(15) << p.correspondences << " | "
            << std::setprecision(3) << std::setw(10) << p.fitRmsPx << " | " << std::setw(10)
            << p.warpRmsPx << " / " << std::setw(8) << p.warpMaxPx << "       | " << std::setw(9)
            << p.nominalRmsPx << " / " << std::setw(8) << p.nominalMaxPx << "     | "
            << std::setw(11) << p.comparedPixels << " | " << p.extrapolatedPixels << "\n";
    }
    if (overlapSamples > 0) {
        out << std::setprecision(3) << "misregistration where projectors overlap ("
            << overlapSamples << " camera pixels): calibrated RMS " << misregistrationRmsPx
            << " / max " << misregistrationMaxPx << " px, nominal RMS "
            << nominalMisregistrationRmsPx << " / max " << nominalMisregistrationMaxPx << " px\n";
    }
    bool anyLost = false;
    double worst = 0.0, worstNominal = 0.0;
    for (const ProjectorReport& p : projectors) {
        const double f = p.litPixels > 0 ? double(p.lostPixels) / double(p.litPixels) : 0.0;
        worst = std::max(worst, f);
        if (p.litPixels > 0) {
            worstNominal = std::max(worstNominal, double(p.nominalLostPixels) / p.litPixels);
        }
        if (f > kLostFractionWarning) {
            anyLost = true;
            out << std::setprecision(2) << "warning: projector " << p.id << ": " << p.lostPixels
                << " of " << p.litPixels << " lit pixels (" << 100.0 * f
                << " %) outside the node's render frustum, black\n";
        }
    }
    if (!anyLost) {
        out << "lit pixels outside the nodes' render frusta: none above " << std::setprecision(1)
            << 100.0 * kLostFractionWarning << " %\n";
    }
    out << "lit pixels outside the render frustum per projector (nominal frustum -> re-fitted):";
    for (const ProjectorReport& p : projectors) {
        const double lit = p.litPixels > 0 ? double(p.litPixels) : 1.0;
        out << std::setprecision(3) << " " << p.id << ": " << 100.0 * p.nominalLostPixels / lit
            << " -> " << 100.0 * p.lostPixels / lit << " %";
    }
    out << std::setprecision(3) << " (worst " << 100.0 * worstNominal << " -> " << 100.0 * worst
        << " %)\n";
    if (cameraPoseEstimated) {
        out << std::setprecision(3) << "camera pose estimated (" << cameraPoseObservations
            << (cameraPoseFromFiducials ? " fiducials, " : " observations, ")
            << cameraPoseIterations
            << (cameraPoseFromFiducials ? " iterations, fiducial RMS " : " iterations, RMS ")
            << cameraPoseInitialRmsPx << " -> " << cameraPoseRmsPx << " px): vs the rig's camera "
            << std::setprecision(2) << cameraPositionErrorMm << " mm, " << std::setprecision(3)
            << cameraRotationErrorDeg << " deg (guess " << std::setprecision(1)
            << guessPositionErrorMm << " mm, " << guessRotationErrorDeg << " deg)\n";
    }
    if (cameraIntrinsicsEstimated) {
        out << std::setprecision(6) << "camera intrinsics estimated: f " << cameraEstimatedF
            << " px vs the rig's " << cameraTrueF << " (" << std::setprecision(3)
            << 100.0 * (cameraEstimatedF / cameraTrueF - 1.0) << " %; guess "
            << std::setprecision(6) << cameraGuessF << "), k1 " << std::setprecision(5)
            << cameraEstimatedK1 << " vs " << cameraTrueK1 << ", k2 " << cameraEstimatedK2 << " vs "
            << cameraTrueK2 << std::setprecision(4) << ", principal point ("
            << cameraEstimatedPrincipalPoint.x << ", " << cameraEstimatedPrincipalPoint.y
            << ") vs (" << cameraTruePrincipalPoint.x << ", " << cameraTruePrincipalPoint.y
            << ") px\n";
    }
    if (viewPixels > 0) {
        out << "eye view of a 5-degree grid vs reference (" << viewPixels
            << " camera pixels lit by one projector): mean |error| nominal " << viewErrorNominalDn
            << " DN, calibrated " << viewErrorCalibratedDn << " DN\n";
    }
    if (!photometry.empty()) {
        out << "photometry (colour correction beside each table, node<i>-colour.toml):\n"
            << photometry << std::setprecision(4) << "against the rig's truth: gamma max |error| "
            << gammaErrorMax << ", primaries max |error| " << matrixErrorMax
            << ", camera response gamma |error| " << cameraGammaError << "\n"
            << "light on the screen at mid grey (no camera effects), uncorrected: " << seamsBefore
            << "\ncorrected: " << seamsAfter << "\n";
    }
    return out.str();
}

// `camera` is the camera as calibrated (the rig's, or the estimated one with its dome points
// `cameraDomePoints`): the photometry sees the dome through the same camera model as the
// geometry.
Status writeColourCorrections(const std::vector<display::ColourCorrection>& corrections,
                              const std::vector<ProjectorMeasurement>& measured,
                              const std::filesystem::path& wallFile,
                              const std::filesystem::path& outDir) {
    SPECULUM_CHECK(corrections.size() == measured.size())
        << "writeColourCorrections: " << corrections.size() << " corrections for "
        << measured.size() << " projectors";
    // Beside the tables, at the calibrated wall's (native) projector size.
    auto calibrated = loadWallConfig(wallFile);
    if (!calibrated) {
        return makeError("writeColourCorrections: " + calibrated.error().message);
    }
    for (size_t k = 0; k < measured.size(); ++k) {
        const auto file =
            display::colourFileFor(outDir / ("node" + std::to_string(measured[k].id) + ".pfm"));
        if (auto st = display::writeColourCorrection(
                display::resampleColourCorrection(corrections[k], calibrated->tileWidth,
                                                  calibrated->tileHeight),
                file);
            !st) {
            return makeError("writeColourCorrections: " + st.error().message);
        }
    }
    return {};
}

Expected<PhotometricResult>
measureRigPhotometry(const SimMapping& mapping, const ProjectorModel& camera,
                     const std::vector<glm::dvec3>& cameraDomePoints, const ScreenImages& fitted,
                     const CalibrateOptions& options, double cameraGamma,
                     PhotometricRig& photometricRig) {
    PhotometricOptions po;
    po.progress = options.progress;
    po.cameraGamma = cameraGamma;
    po.gradientPerM = options.luminanceGradientPerM;
    // The simulated camera's known fall-off, as a real camera's flat-field calibration gives.
    po.cameraFlatField = mapping.vignetting;
    return calibratePhotometry(fitted, camera, cameraDomePoints, photometricRig, po);
}

Expected<PhotometricResult> measureRigPhotometry(const SimRig& rig, const SimMapping& mapping,
                                                 const ProjectorModel& camera,
                                                 const std::vector<glm::dvec3>& cameraDomePoints,
                                                 const std::vector<ProjectorMeasurement>& measured,
                                                 const CalibrateOptions& options,
                                                 double cameraGamma,
                                                 PhotometricRig& photometricRig) {
    (void)rig; // the fitted images carry their screen (the rig's dome or plane)
    return measureRigPhotometry(mapping, camera, cameraDomePoints, fittedScreenImages(measured),
                                options, cameraGamma, photometricRig);
}

Status reportRigPhotometry(const SimRig& rig, const SimMapping& mapping,
                           const std::vector<ProjectorMeasurement>& measured,
                           const CalibrateOptions& options, const PhotometricResult& result,
                           const std::string& who, CalibrationReport& report) {
    if (auto st =
            writeColourCorrections(result.corrections, measured, report.wallFile, options.outDir);
        !st) {
        return makeError(who + ": " + st.error().message);
    }
    for (size_t k = 0; k < measured.size(); ++k) {
        // Ground truth: the rig's primaries (white and crosstalk), normalised as measured.
        const ProjectorPhotometry truth =
            rig.photometry.empty() ? ProjectorPhotometry{} : rig.photometry[k];
        glm::dmat3 p = truth.primaries;
        p /= (p[0][1] + p[1][1] + p[2][1]);
        const ProjectorPhotometryMeasured& got = result.projectors[k];
        for (int c = 0; c < 3; ++c) {
            const double trueGamma = truth.srgbResponse ? 2.2 : truth.gamma[c];
            if (!truth.srgbResponse) {
                report.gammaErrorMax =
                    std::max(report.gammaErrorMax, std::abs(got.gamma[c] - trueGamma));
            }
            for (int r = 0; r < 3; ++r) {
                report.matrixErrorMax =
                    std::max(report.matrixErrorMax, std::abs(got.primaries[c][r] - p[c][r]));
            }
        }
    }
    const double trueCameraGamma =
        rig.effects.cameraResponse ? rig.effects.cameraResponse->gamma : 1.0;
    report.cameraGammaError = std::abs(result.cameraGamma - trueCameraGamma);
    // The light on the dome at mid grey, without and with the corrections: seams and blacks.
    const SeamStats before = measureSeams(rig, mapping, {}, 0.5);
    const SeamStats after = measureSeams(rig, mapping, result.corrections, 0.5);
    report.seamsBefore = before.describe();
    report.seamsAfter = after.describe();
    report.seamStepP99 = after.p99Step;
    report.seamStepMax = after.maxStep;
    report.blackDifference = after.blackDifference;
    SPECULUM_TRY(writeSeamProfile(before, after, options.outDir / "seam-profile.csv"));
    report.photometry = result.summary();
    std::ofstream(options.outDir / "photometry.txt")
        << report.photometry << "uncorrected: " << report.seamsBefore
        << "\ncorrected:   " << report.seamsAfter << "\n";
    // report.txt again, with the photometry.
    std::ofstream(options.outDir / "report.txt") << report.table();
    return {};
}

CameraPoseOptions simulatedCameraPoseOptions(const SimRig& rig, const CalibrateOptions& options) {
    CameraPoseOptions poseOptions = options.cameraPose;
    poseOptions.fiducials =
        simulatedFiducials(rig.dome, rig.camera, options.fiducials, options.fiducialErrorPx);
    poseOptions.fiducialSigmaPx = options.fiducialErrorPx;
    poseOptions.estimateIntrinsics = options.estimateCameraIntrinsics;
    return poseOptions;
}

// Pose-unknown measurement: every projector decoded, the camera's pose adjusted from the
// perturbed guess together with the projectors (estimateCameraPose), then every projector
// fitted against the dome points of the estimated camera, from its adjusted model.
static Expected<std::vector<ProjectorMeasurement>>
measureWithEstimatedPose(const WallConfig& wall, const SimRig& rig, const SimMapping& mapping,
                         display::PatternDisplay& display, CameraSource& camera,
                         const MeasureOptions& measure, const CalibrateOptions& options,
                         std::optional<CameraPoseEstimate>& pose) {
    auto decoded =
        decodeProjectors(wall, mapping.cameraWidth, mapping.cameraHeight, display, camera, measure);
    if (!decoded) {
        return decoded.error();
    }
    const ProjectorModel guess = simulatedCameraGuess(rig.camera, options);
    if (options.progress) {
        options.progress("estimating the camera pose (bundle adjustment over camera and "
                         "projectors)");
    }
    const CameraPoseOptions poseOptions = simulatedCameraPoseOptions(rig, options);
    auto estimate = estimateCameraPose(rig.dome, guess, rig.nominalProjectors,
                                       cameraObservations(decoded.value()), poseOptions);
    if (!estimate) {
        return estimate.error();
    }
    pose = estimate.value();
    if (options.progress) {
        std::ostringstream s;
        s << std::fixed << std::setprecision(3) << "camera pose: RMS " << pose->initialRmsPx
          << " px at the guess, " << pose->rmsPx << " px after " << pose->iterations
          << " iterations (" << pose->observations << " observations)";
        if (options.estimateCameraIntrinsics) {
            s << std::setprecision(6) << "; camera f " << pose->camera.intrinsics().fx
              << " px (guess " << guess.intrinsics().fx << ", rig " << rig.camera.intrinsics().fx
              << "), k1 " << pose->camera.distortion().k1 << " (rig " << rig.camera.distortion().k1
              << "), k2 " << pose->camera.distortion().k2 << " (rig " << rig.camera.distortion().k2
              << ")";
        }
        options.progress(s.str());
    }
    return fitProjectors(wall, cameraDomePoints(pose->camera, rig.dome), decoded.value(),
                         pose->projectors, measure);
}

Expected<CameraPoseEstimate> estimateSimulatedPlanarPose(const WallConfig& wall, const SimRig& rig,
                                                         const CalibrateOptions& options) {
    const ProjectorModel guess = simulatedCameraGuess(rig.camera, options);
    CameraPoseOptions poseOptions = options.cameraPose;
    poseOptions.fiducialSigmaPx = options.fiducialErrorPx;
    const std::vector<DomeFiducial> fiducials =
        simulatedPlanarFiducials(wall, rig.camera, options.fiducials, options.fiducialErrorPx);
    if (options.progress) {
        options.progress("estimating the camera pose from " + std::to_string(fiducials.size()) +
                         " fiducials (the wall's corners inset by 5 %)");
    }
    auto pose = estimatePlanarCameraPose(guess, fiducials, poseOptions);
    if (pose && options.progress) {
        std::ostringstream s;
        s << std::fixed << std::setprecision(3) << "camera pose: fiducial RMS "
          << pose->initialRmsPx << " px at the guess, " << pose->rmsPx << " px after "
          << pose->iterations << " iterations";
        options.progress(s.str());
    }
    return pose;
}

void reportCameraPose(const SimRig& rig, const CalibrateOptions& options,
                      const CameraPoseEstimate& pose, CalibrationReport& r) {
    const ProjectorModel guess = simulatedCameraGuess(rig.camera, options);
    r.cameraPoseEstimated = true;
    r.guessPositionErrorMm = 1e3 * glm::length(guess.pose().position - rig.camera.pose().position);
    r.guessRotationErrorDeg = rotationAngleDeg(guess.pose().rotation, rig.camera.pose().rotation);
    r.cameraPositionErrorMm =
        1e3 * glm::length(pose.camera.pose().position - rig.camera.pose().position);
    r.cameraRotationErrorDeg =
        rotationAngleDeg(pose.camera.pose().rotation, rig.camera.pose().rotation);
    r.cameraPoseInitialRmsPx = pose.initialRmsPx;
    r.cameraPoseRmsPx = pose.rmsPx;
    r.cameraPoseIterations = pose.iterations;
    r.cameraPoseObservations = pose.observations;
    r.cameraPoseFromFiducials = pose.projectors.empty();
    r.cameraIntrinsicsEstimated = options.estimateCameraIntrinsics;
    r.cameraTrueF = rig.camera.intrinsics().fx;
    r.cameraGuessF = guess.intrinsics().fx;
    r.cameraEstimatedF = pose.camera.intrinsics().fx;
    r.cameraTrueK1 = rig.camera.distortion().k1;
    r.cameraEstimatedK1 = pose.camera.distortion().k1;
    r.cameraTrueK2 = rig.camera.distortion().k2;
    r.cameraEstimatedK2 = pose.camera.distortion().k2;
    r.cameraTruePrincipalPoint = {rig.camera.intrinsics().cx, rig.camera.intrinsics().cy};
    r.cameraEstimatedPrincipalPoint = {pose.camera.intrinsics().cx, pose.camera.intrinsics().cy};
    std::ofstream(options.outDir / "report.txt") << r.table();
}

Expected<CalibrationReport> calibrateSimulatedRig(const CalibrateOptions& options) {
    auto say = [&](const std::string& s) {
        if (options.progress) {
            options.progress(s);
        }
    };
    auto loaded = loadWallConfig(options.wallFile);
    if (!loaded) {
        return loaded.error();
    }
    WallConfig wall =
        options.scaleDivisor > 1 ? loaded->scaledDown(options.scaleDivisor) : loaded.value();
    const bool planar = wall.screenType == ScreenType::Planar;
    if (planar && options.estimateCameraIntrinsics) {
        return makeError(
            "calibrateSimulatedRig: --camera-intrinsics estimate needs a dome wall; '" +
            options.wallFile.string() +
            "' is planar (screen.type), whose few fiducials fix the camera's pose, "
            "not its lens (calibrate the lens on a checkerboard)");
    }
    auto rig = loadRig(options.rigFile, wall);
    if (!rig) {
        return rig.error();
    }
    std::error_code ec;
    std::filesystem::create_directories(options.outDir, ec);
    if (ec) {
        return makeError("calibrateSimulatedRig: cannot create '" + options.outDir.string() +
                         "': " + ec.message());
    }
    say("building the simulated rig's camera mapping");
    const SimMapping mapping = buildSimMapping(rig.value());
    display::PatternConfig patterns{wall.tileWidth, wall.tileHeight, options.phasePeriod,
                                    options.phaseSteps};
    SimulatedCameraSource camera(rig.value(), mapping);
    auto display = SimulatedPatternDisplay::create(wall, patterns, camera);
    if (!display) {
        return display.error();
    }
    const MeasureOptions measure = measureOptionsOf(options);
    auto cameraGamma = simulatedCameraGamma(options, rig.value(), mapping, wall.nodeCount());
    if (!cameraGamma) {
        return cameraGamma.error();
    }
    LinearisedCameraSource linearCamera(camera, *cameraGamma);
    CameraSource& source = measuresCameraResponse(options, rig.value())
                               ? static_cast<CameraSource&>(linearCamera)
                               : static_cast<CameraSource&>(camera);
    std::optional<CameraPoseEstimate> pose;
    if (planar && options.estimateCameraPose) {
        auto estimate = estimateSimulatedPlanarPose(wall, rig.value(), options);
        if (!estimate) {
            return makeError("calibrateSimulatedRig: " + estimate.error().message);
        }
        pose = estimate.value();
    }
    auto measured =
        planar && pose
            ? measureProjectors(wall, cameraScreenPoints(pose->camera, wall), mapping.cameraWidth,
                                mapping.cameraHeight, rig->nominalProjectors, *display.value(),
                                source, measure)
        : options.estimateCameraPose
            ? measureWithEstimatedPose(wall, rig.value(), mapping, *display.value(), source,
                                       measure, options, pose)
            : measureProjectors(wall, mapping.domePoints, mapping.cameraWidth, mapping.cameraHeight,
                                rig->nominalProjectors, *display.value(), source, measure);
    if (!measured) {
        return makeError("calibrateSimulatedRig: " + measured.error().message);
    }
    auto report = reportSimulatedCalibration(wall, loaded.value(), rig.value(), mapping,
                                             measured.value(), options);
    if (!report) {
        return makeError("calibrateSimulatedRig: " + report.error().message);
    }
    if (pose) {
        reportCameraPose(rig.value(), options, *pose, report.value());
    }
    if (options.photometric) {
        const ProjectorModel& cam = pose ? pose->camera : rig->camera;
        SimulatedPhotometricRig photometricRig(rig.value(), mapping);
        auto photometry = measureRigPhotometry(
            rig.value(), mapping, cam, pose ? cameraScreenPoints(cam, wall) : mapping.domePoints,
            measured.value(), options, *cameraGamma, photometricRig);
        if (!photometry) {
            return makeError("calibrateSimulatedRig: " + photometry.error().message);
        }
        SPECULUM_TRY(reportRigPhotometry(rig.value(), mapping, measured.value(), options,
                                         *photometry, "calibrateSimulatedRig", report.value()));
    }
    return report;
}

namespace {

void sayProgress(const CalibrateOptions& options, const std::string& s) {
    if (options.progress) {
        options.progress(s);
    }
}

// Per projector, what the report compares: the measured table in the frustum the calibrated
// node renders with, and the nominal table in the nominal frustum.
struct ReportTables {
    std::vector<display::WarpLut> calibrated;
    std::vector<display::WarpLut> nominal;
    std::vector<Frustum> nominalFrusta;
    std::vector<Frustum> calibratedFrusta;
};

// One ProjectorReport per measurement, against the rig's truth; fills `tables`.
Status reportProjectors(const WallConfig& wall, const SimRig& rig,
                        const std::vector<ProjectorMeasurement>& measured,
                        const CalibrateOptions& options, CalibrationReport& report,
                        ReportTables& tables) {
    const int n = wall.nodeCount();
    for (const ProjectorMeasurement& m : measured) {
        if (m.id < 0 || m.id >= n) {
            return makeError("reportSimulatedCalibration: measurement of projector " +
                             std::to_string(m.id) + " outside 0.." + std::to_string(n - 1));
        }
        const auto id = static_cast<size_t>(m.id);
        ProjectorReport r;
        r.id = m.id;
        r.correspondences = m.correspondences;
        r.fitRmsPx = m.fitRmsPx;
        r.extrapolatedPixels = m.extrapolatedPixels;
        r.litPixels = m.litPixels;
        r.lostPixels = m.lostPixels;
        r.nominalLostPixels = m.nominalLostPixels;
        if (auto st = compareWithTruth(wall, rig, m.id, m.table, m.renderFrustum, r); !st) {
            return makeError("reportSimulatedCalibration: " + st.error().message);
        }
        if (wall.screenType == ScreenType::Dome) {
            auto nominal = display::nominalDomeProjection(wall, m.id);
            if (!nominal) {
                return makeError("reportSimulatedCalibration: " + nominal.error().message);
            }
            tables.calibrated[id] = m.table;
            tables.nominal[id] = nominal->warp;
            tables.nominalFrusta[id] = m.nominalFrustum;
            tables.calibratedFrusta[id] = m.renderFrustum;
        }
        r.table = options.outDir / ("node" + std::to_string(m.id) + ".pfm");
        sayProgress(options, "projector " + std::to_string(m.id) + ": warp error " +
                                 std::to_string(r.warpRmsPx) + " px RMS (nominal " +
                                 std::to_string(r.nominalRmsPx) + ")");
        report.projectors.push_back(r);
    }
    return {};
}

// Misregistration: at a dome point lit by projectors a and b, each shows the image content its
// table fetches for the pixel that truly lights the point; the angle between those two lines of
// sight, in units of a projector pixel's angle, is how far apart the two images are there.
void measureMisregistration(const SimRig& rig, const SimMapping& mapping,
                            const ReportTables& tables, CalibrationReport& report) {
    const double pixelAngle =
        1.0 / rig.nominalProjectors.front().intrinsics().fx; // radians per px at the centre
    auto angle = [](const glm::dvec3& u, const glm::dvec3& v) {
        return std::atan2(glm::length(glm::cross(u, v)), glm::dot(u, v));
    };
    double sum = 0.0, sumNominal = 0.0;
    for (size_t c = 0; c + 1 < mapping.tapStart.size(); ++c) {
        const std::uint32_t begin = mapping.tapStart[c], end = mapping.tapStart[c + 1];
        for (std::uint32_t a = begin; a < end; ++a) {
            for (std::uint32_t b = a + 1; b < end; ++b) {
                const auto& ta = mapping.taps[a];
                const auto& tb = mapping.taps[b];
                const auto ia = static_cast<size_t>(ta.projector);
                const auto ib = static_cast<size_t>(tb.projector);
                glm::dvec2 uva, uvb, nua, nub;
                if (!sampleTable(tables.calibrated[ia], ta.pixel, uva) ||
                    !sampleTable(tables.calibrated[ib], tb.pixel, uvb) ||
                    !sampleTable(tables.nominal[ia], ta.pixel, nua) ||
                    !sampleTable(tables.nominal[ib], tb.pixel, nub)) {
                    continue;
                }
                const Frustum& ca = tables.calibratedFrusta[ia];
                const Frustum& cb = tables.calibratedFrusta[ib];
                const Frustum& fa = tables.nominalFrusta[ia];
                const Frustum& fb = tables.nominalFrusta[ib];
                double e = angle(sightOf(ca, uva), sightOf(cb, uvb)) / pixelAngle;
                double en = angle(sightOf(fa, nua), sightOf(fb, nub)) / pixelAngle;
                sum += e * e;
                sumNominal += en * en;
                report.misregistrationMaxPx = std::max(report.misregistrationMaxPx, e);
                report.nominalMisregistrationMaxPx =
                    std::max(report.nominalMisregistrationMaxPx, en);
                ++report.overlapSamples;
            }
        }
    }
    if (report.overlapSamples > 0) {
        report.misregistrationRmsPx = std::sqrt(sum / static_cast<double>(report.overlapSamples));
        report.nominalMisregistrationRmsPx =
            std::sqrt(sumNominal / static_cast<double>(report.overlapSamples));
    }
}

// What each projector shows of the test grid through `tables` (black where a table has no
// confident entry).
std::vector<GreyImage> gridProjectorImages(const WallConfig& wall,
                                           const std::vector<display::WarpLut>& tables,
                                           const std::vector<Frustum>& frusta) {
    const GreyImage black{
        wall.tileWidth, wall.tileHeight,
        std::vector<float>(static_cast<size_t>(wall.tileWidth) * wall.tileHeight)};
    std::vector<GreyImage> images(tables.size(), black);
    for (size_t id = 0; id < tables.size(); ++id) {
        const display::WarpLut& t = tables[id];
        GreyImage& img = images[id];
        for (int y = 0; y < t.height; ++y) {
            for (int x = 0; x < t.width; ++x) {
                const float* e = t.at(x, y);
                if (e[2] > 0.0f) {
                    img.pixels[static_cast<size_t>(y) * t.width + x] =
                        e[2] * gridContent(sightOf(frusta[id], glm::dvec2(e[0], e[1])));
                }
            }
        }
    }
    return images;
}

// The eye's view of the test grid through the nominal and the calibrated tables against the
// grid seen straight from the eye: mean errors into `report`, images into options.outDir.
Status writeEyeViews(const WallConfig& wall, const SimRig& rig, const SimMapping& mapping,
                     const ReportTables& tables, const CalibrateOptions& options,
                     CalibrationReport& report) {
    sayProgress(options,
                "rendering the eye's view of a test grid through nominal and calibrated warps");
    const glm::dvec3 eye = wall.eye;
    GreyImage nominalView = renderCameraView(
        rig, mapping, gridProjectorImages(wall, tables.nominal, tables.nominalFrusta));
    GreyImage calibratedView = renderCameraView(
        rig, mapping, gridProjectorImages(wall, tables.calibrated, tables.calibratedFrusta));
    GreyImage reference = nominalView, errNominal = nominalView, errCalibrated = nominalView;
    double sumN = 0.0, sumC = 0.0;
    for (size_t c = 0; c < reference.pixels.size(); ++c) {
        const glm::dvec3& p = mapping.domePoints[c];
        const bool single =
            c + 1 < mapping.tapStart.size() && mapping.tapStart[c + 1] - mapping.tapStart[c] == 1;
        reference.pixels[c] = std::isfinite(p.x) ? gridContent(glm::normalize(p - eye)) : 0.0f;
        errNominal.pixels[c] = errCalibrated.pixels[c] = 0.0f;
        if (!single) {
            continue; // overlaps add up until blend maps exist: compared where one lights
        }
        float en = std::abs(nominalView.pixels[c] - reference.pixels[c]);
        float ecal = std::abs(calibratedView.pixels[c] - reference.pixels[c]);
        errNominal.pixels[c] = en;
        errCalibrated.pixels[c] = ecal;
        sumN += en;
        sumC += ecal;
        ++report.viewPixels;
    }
    if (report.viewPixels > 0) {
        report.viewErrorNominalDn = sumN / static_cast<double>(report.viewPixels);
        report.viewErrorCalibratedDn = sumC / static_cast<double>(report.viewPixels);
    }
    const std::pair<const char*, const GreyImage*> images[] = {
        {"view-reference.png", &reference},
        {"view-nominal.png", &nominalView},
        {"view-calibrated.png", &calibratedView}};
    for (const auto& [name, img] : images) {
        if (auto st = writeImage(toImage(*img, 1.0), options.outDir / name); !st) {
            return st.error();
        }
    }
    // Errors amplified x4 so a one-pixel misalignment of a grid line is visible.
    for (const auto& [name, img] : {std::pair{"error-nominal.png", &errNominal},
                                    std::pair{"error-calibrated.png", &errCalibrated}}) {
        if (auto st = writeImage(toImage(*img, 4.0), options.outDir / name); !st) {
            return st.error();
        }
    }
    return {};
}

} // namespace

Expected<CalibrationReport>
reportSimulatedCalibration(const WallConfig& wall, const WallConfig& sourceWall, const SimRig& rig,
                           const SimMapping& mapping,
                           const std::vector<ProjectorMeasurement>& measured,
                           const CalibrateOptions& options) {
    const int n = wall.nodeCount();
    if (static_cast<int>(rig.trueProjectors.size()) != n || mapping.projectorCount != n) {
        return makeError("reportSimulatedCalibration: a rig of " +
                         std::to_string(rig.trueProjectors.size()) + " projectors for a wall of " +
                         std::to_string(n));
    }
    CalibrationReport report;
    report.effects = rig.effects.enabled();
    ReportTables tables{std::vector<display::WarpLut>(static_cast<size_t>(n)),
                        std::vector<display::WarpLut>(static_cast<size_t>(n)),
                        std::vector<Frustum>(static_cast<size_t>(n)),
                        std::vector<Frustum>(static_cast<size_t>(n))};
    auto wallFile = writeCalibratedWall(wall, sourceWall, measured, options.outDir);
    if (!wallFile) {
        return makeError("reportSimulatedCalibration: " + wallFile.error().message);
    }
    if (Status st = reportProjectors(wall, rig, measured, options, report, tables); !st) {
        return st.error();
    }
    // Sight lines on a dome: a planar wall's tables are compared with the truth only.
    const bool dome = wall.screenType == ScreenType::Dome;
    if (dome) {
        measureMisregistration(rig, mapping, tables, report);
    }
    if (dome && options.writeViews) {
        if (Status st = writeEyeViews(wall, rig, mapping, tables, options, report); !st) {
            return st.error();
        }
    }
    // The wall config naming the tables (next to them), ready for speculum-master / -node.
    report.wallFile = wallFile.value();
    std::ofstream(options.outDir / "report.txt") << report.table();
    return report;
}

} // namespace speculum::calibration

// The real-wall calibration glue: patterns through the nodes (CalibrationSession), captures
// from a real camera (calibration::VideoCaptureSource), the device-independent
// calibration::measureProjectors in between.
#include "speculum/master/calibration_session.h"

#include "speculum/calibration/camera_source.h"
#include "speculum/common/dome.h"
#include "speculum/common/projector.h"

#include <cmath>

namespace speculum::master {

protocol::PatternMsg toPatternMsg(const calibration::PatternSpec& spec, int phasePeriod,
                                  int phaseSteps, double level) {
    protocol::PatternMsg m;
    switch (spec.kind) {
    case calibration::PatternKind::Black:
        m.kind = protocol::PatternKind::Black;
        break;
    case calibration::PatternKind::White:
        m.kind = protocol::PatternKind::White;
        break;
    case calibration::PatternKind::GrayCode:
        m.kind = protocol::PatternKind::GrayCode;
        break;
    case calibration::PatternKind::PhaseShift:
        m.kind = protocol::PatternKind::PhaseShift;
        break;
    }
    // Out-of-range values are passed through unchanged in width so the wire check names them.
    m.axis = static_cast<protocol::PatternAxis>(static_cast<std::uint8_t>(spec.axis));
    m.plane = static_cast<std::uint32_t>(spec.plane);
    m.inverse = spec.inverse;
    m.step = static_cast<std::uint32_t>(spec.step);
    m.period = static_cast<std::uint32_t>(phasePeriod);
    m.steps = static_cast<std::uint32_t>(phaseSteps);
    m.level = level;
    return m;
}

NodePatternDisplay::NodePatternDisplay(CalibrationSession& session, int phasePeriod, int phaseSteps,
                                       double level)
    : mSession(session), mPeriod(phasePeriod), mSteps(phaseSteps), mLevel(level) {}

Status NodePatternDisplay::show(int projector, const calibration::PatternSpec& spec) {
    auto shown = mSession.showPattern(projector, toPatternMsg(spec, mPeriod, mSteps, mLevel));
    if (!shown) {
        return shown.error();
    }
    if (onReadback) {
        for (size_t id = 0; id < shown->readbacks.size(); ++id) {
            if (shown->readbacks[id]) {
                onReadback(static_cast<int>(id), *shown->readbacks[id]);
            }
        }
    }
    return {};
}

Expected<RealWallCalibration> calibrateRealWall(const RealWallCalibrationOptions& options) {
    auto say = [&](const std::string& s) {
        if (options.progress) {
            options.progress(s);
        }
    };
    auto fail = [](const std::string& why) { return makeError("calibrateRealWall: " + why); };
    auto loaded = loadWallConfig(options.wallFile);
    if (!loaded) {
        return fail(loaded.error().message);
    }
    const WallConfig wall =
        options.scaleDivisor > 1 ? loaded->scaledDown(options.scaleDivisor) : loaded.value();
    if (wall.screenType != ScreenType::Dome) {
        return fail("wall '" + options.wallFile.string() + "' is not a dome (screen.type)");
    }
    if (!(options.level > 0.0 && options.level <= 1.0)) {
        return fail("pattern level " + std::to_string(options.level) + " outside (0, 1]");
    }
    const DomeModel dome = makeDomeModel(wall);
    auto camera = calibration::loadCameraModel(options.cameraModelFile, dome);
    if (!camera) {
        return fail(camera.error().message);
    }
    // The camera first: a missing camera must not wait out the nodes' join first.
    calibration::VideoCaptureOptions vc;
    vc.device = options.camera;
    vc.dropFrames = options.dropFrames;
    auto source = calibration::VideoCaptureSource::open(vc);
    if (!source) {
        return fail(source.error().message);
    }
    say("camera: " + source.value()->describe() + ", model " +
        std::to_string(camera->intrinsics().width) + "x" +
        std::to_string(camera->intrinsics().height));
    const std::vector<glm::dvec3> points = calibration::cameraDomePoints(camera.value(), dome);
    long seeing = 0;
    for (const glm::dvec3& p : points) {
        seeing += std::isfinite(p.x);
    }
    if (seeing == 0) {
        return fail("camera model '" + options.cameraModelFile.string() +
                    "' sees no point of the dome (check position and rotation)");
    }
    CalibrationSessionOptions so;
    so.wallFile = options.wallFile;
    so.scaleDivisor = options.scaleDivisor;
    so.portOverride = options.portOverride;
    so.portFile = options.portFile;
    so.settle = options.settle;
    say("waiting for " + std::to_string(wall.nodeCount()) + " nodes on " +
        wall.cluster.listenAddress + ":" +
        std::to_string(options.portOverride >= 0 ? options.portOverride : wall.cluster.port) +
        " (start speculum-node --id I --wall <the same wall> on each projector PC)");
    auto session = CalibrationSession::open(so);
    if (!session) {
        return fail(session.error().message);
    }
    say("all nodes joined");
    NodePatternDisplay display(*session.value(), options.phasePeriod, options.phaseSteps,
                               options.level);
    std::vector<ProjectorModel> guesses;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        guesses.push_back(nominalDomeProjector(wall, dome, id));
    }
    calibration::MeasureOptions mo;
    mo.phasePeriod = options.phasePeriod;
    mo.phaseSteps = options.phaseSteps;
    mo.progress = options.progress;
    mo.progressEvery = 1;
    auto measured = calibration::measureProjectors(wall, points, camera->intrinsics().width,
                                                   camera->intrinsics().height, guesses, display,
                                                   *source.value(), mo);
    session.value()->close(measured ? "calibration complete" : "calibration failed");
    if (!measured) {
        return fail(measured.error().message);
    }
    auto file =
        calibration::writeCalibratedWall(wall, loaded.value(), measured.value(), options.outDir);
    if (!file) {
        return fail(file.error().message);
    }
    for (const auto& m : measured.value()) {
        say("projector " + std::to_string(m.id) + ": " + std::to_string(m.correspondences) +
            " correspondences, fit RMS " + std::to_string(m.fitRmsPx) + " px");
    }
    return RealWallCalibration{std::move(measured.value()), file.value()};
}

} // namespace speculum::master

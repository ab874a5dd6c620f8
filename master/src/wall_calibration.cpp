// The real-wall calibration glue: patterns through the nodes (CalibrationSession), captures
// from a real camera (calibration::VideoCaptureSource) or from the wall simulator fed with what
// the nodes showed (--through-nodes), the device-independent calibration::measureProjectors in
// between.
#include "speculum/master/calibration_session.h"

#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/dome.h"
#include "speculum/common/projector.h"

#include <cmath>
#include <optional>

namespace speculum::master {

namespace {

void setFailure(CalibrationExit* failure, CalibrationExit kind) {
    if (failure) {
        *failure = kind;
    }
}

// After measureProjectors failed: a failed show is the nodes' (or a stop), anything else the
// camera's, the decoder's or the fit's.
CalibrationExit measureFailure(bool displayFailed) {
    if (!displayFailed) {
        return CalibrationExit::BadInput;
    }
    return stopRequested() ? CalibrationExit::Stopped : CalibrationExit::NodeLost;
}

// The nodes as the display and the simulated camera as the camera: every pixel image a node
// reports with its PATTERN_DONE becomes that projector's image in the simulator, so each capture
// shows exactly what the nodes put up. The noise stream of frame k of projector id is
// id * 1000 + k, as SimulatedPatternDisplay sets it.
class ReadbackCameraDisplay : public calibration::PatternDisplay {
public:
    ReadbackCameraDisplay(NodePatternDisplay& nodes, calibration::SimulatedCameraSource& camera,
                          const calibration::SimRig& rig, const calibration::PatternLayout& layout)
        : mNodes(nodes), mCamera(camera), mRig(rig), mLayout(layout) {
        mNodes.onReadback = [this](int node, const ImageRGBA8& shown) { feed(node, shown); };
    }
    ~ReadbackCameraDisplay() override { mNodes.onReadback = nullptr; }
    ReadbackCameraDisplay(const ReadbackCameraDisplay&) = delete;
    ReadbackCameraDisplay& operator=(const ReadbackCameraDisplay&) = delete;

    Status show(int projector, const calibration::PatternSpec& spec) override {
        mFeedError.reset();
        mLitFed = false;
        mLit = projector;
        if (auto st = mNodes.show(projector, spec); !st) {
            mFailed = true;
            return st;
        }
        if (!mFeedError && !mLitFed) {
            mFeedError = "node " + std::to_string(projector) + " sent no readback of its pattern";
        }
        if (mFeedError) {
            mFailed = true;
            return makeError("ReadbackCameraDisplay::show: " + *mFeedError);
        }
        auto index = calibration::patternIndexOf(mLayout, spec);
        if (!index) {
            return makeError("ReadbackCameraDisplay::show: " + index.error().message);
        }
        mCamera.setNoiseFrame(projector * 1000 + index.value());
        return {};
    }

    bool failed() const { return mFailed; }

private:
    void feed(int node, const ImageRGBA8& shown) {
        if (mFeedError) {
            return;
        }
        const Intrinsics& in = mRig.trueProjectors.at(static_cast<size_t>(node)).intrinsics();
        const size_t n = static_cast<size_t>(shown.width) * static_cast<size_t>(shown.height);
        if (shown.width != in.width || shown.height != in.height || shown.pixels.size() != 4 * n) {
            mFeedError = "node " + std::to_string(node) + " reported " +
                         std::to_string(shown.width) + "x" + std::to_string(shown.height) +
                         " pixels for a " + std::to_string(in.width) + "x" +
                         std::to_string(in.height) + " projector";
            return;
        }
        calibration::GreyImage grey{shown.width, shown.height, std::vector<float>(n)};
        for (size_t i = 0; i < n; ++i) {
            grey.pixels[i] = shown.pixels[4 * i]; // the nodes show grey: R = G = B
        }
        mCamera.setProjectorImage(node, std::move(grey));
        mLitFed = mLitFed || node == mLit;
    }

    NodePatternDisplay& mNodes;
    calibration::SimulatedCameraSource& mCamera;
    const calibration::SimRig& mRig;
    calibration::PatternLayout mLayout;
    std::optional<std::string> mFeedError;
    int mLit = -1;
    bool mLitFed = false;
    bool mFailed = false;
};

} // namespace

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
        mFailed = true;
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

Expected<RealWallCalibration> calibrateRealWall(const RealWallCalibrationOptions& options,
                                                CalibrationExit* failure) {
    setFailure(failure, CalibrationExit::BadInput);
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
    CalibrationExit openFailure = CalibrationExit::BadInput;
    auto session = CalibrationSession::open(so, &openFailure);
    if (!session) {
        setFailure(failure, openFailure);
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
        setFailure(failure, measureFailure(display.failed()));
        return fail(measured.error().message);
    }
    auto file =
        calibration::writeCalibratedWall(wall, loaded.value(), measured.value(), options.outDir);
    if (!file) {
        setFailure(failure, CalibrationExit::OutputFailed);
        return fail(file.error().message);
    }
    setFailure(failure, CalibrationExit::Done);
    for (const auto& m : measured.value()) {
        say("projector " + std::to_string(m.id) + ": " + std::to_string(m.correspondences) +
            " correspondences, fit RMS " + std::to_string(m.fitRmsPx) + " px");
    }
    return RealWallCalibration{std::move(measured.value()), file.value()};
}

Expected<calibration::CalibrationReport>
calibrateThroughNodes(const ThroughNodesCalibrationOptions& options, CalibrationExit* failure) {
    setFailure(failure, CalibrationExit::BadInput);
    auto say = [&](const std::string& s) {
        if (options.progress) {
            options.progress(s);
        }
    };
    auto fail = [](const std::string& why) { return makeError("calibrateThroughNodes: " + why); };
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
    auto layout = calibration::patternLayout(
        {wall.tileWidth, wall.tileHeight, options.phasePeriod, options.phaseSteps});
    if (!layout) {
        return fail(layout.error().message);
    }
    // The rig and its camera first: a bad rig must not wait out the nodes' join first.
    auto rig = calibration::loadRig(options.rigFile, wall);
    if (!rig) {
        return fail(rig.error().message);
    }
    say("building the simulated rig's camera mapping (" +
        std::to_string(rig->camera.intrinsics().width) + "x" +
        std::to_string(rig->camera.intrinsics().height) + " camera)");
    const calibration::SimMapping mapping = calibration::buildSimMapping(rig.value());
    calibration::SimulatedCameraSource camera(rig.value(), mapping);
    CalibrationSessionOptions so;
    so.wallFile = options.wallFile;
    so.scaleDivisor = options.scaleDivisor;
    so.portOverride = options.portOverride;
    so.portFile = options.portFile;
    so.readback = true; // the simulated camera sees what the nodes report they show
    say("waiting for " + std::to_string(wall.nodeCount()) + " nodes on " +
        wall.cluster.listenAddress + ":" +
        std::to_string(options.portOverride >= 0 ? options.portOverride : wall.cluster.port) +
        " (start speculum-node --id I --wall <the same wall> for each projector)");
    CalibrationExit openFailure = CalibrationExit::BadInput;
    auto session = CalibrationSession::open(so, &openFailure);
    if (!session) {
        setFailure(failure, openFailure);
        return fail(session.error().message);
    }
    say("all nodes joined; patterns through the nodes, captures by the simulated camera");
    NodePatternDisplay nodes(*session.value(), options.phasePeriod, options.phaseSteps,
                             options.level);
    ReadbackCameraDisplay display(nodes, camera, rig.value(), layout.value());
    calibration::MeasureOptions mo;
    mo.phasePeriod = options.phasePeriod;
    mo.phaseSteps = options.phaseSteps;
    mo.progress = options.progress;
    // The same starting models as the simulator path, so the two paths are comparable.
    auto measured = calibration::measureProjectors(wall, mapping.domePoints, mapping.cameraWidth,
                                                   mapping.cameraHeight, rig->nominalProjectors,
                                                   display, camera, mo);
    session.value()->close(measured ? "calibration complete" : "calibration failed");
    if (!measured) {
        setFailure(failure, measureFailure(display.failed()));
        return fail(measured.error().message);
    }
    calibration::CalibrateOptions co;
    co.wallFile = options.wallFile;
    co.rigFile = options.rigFile;
    co.outDir = options.outDir;
    co.scaleDivisor = options.scaleDivisor;
    co.phasePeriod = options.phasePeriod;
    co.phaseSteps = options.phaseSteps;
    co.progress = options.progress;
    co.writeViews = options.writeViews;
    auto report = calibration::reportSimulatedCalibration(wall, loaded.value(), rig.value(),
                                                          mapping, measured.value(), co);
    if (!report) {
        setFailure(failure, CalibrationExit::OutputFailed);
        return fail(report.error().message);
    }
    setFailure(failure, CalibrationExit::Done);
    return report;
}

} // namespace speculum::master

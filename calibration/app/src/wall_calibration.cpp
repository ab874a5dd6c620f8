// The real-wall calibration glue: patterns through the nodes (CalibrationSession), captures
// from a real camera (calibration::VideoCaptureSource) or from the wall simulator fed with what
// the nodes showed (--through-nodes), the device-independent calibration::measureProjectors in
// between.
#include "speculum/calibrate/wall_calibration.h"

#include "speculum/calibrate/node_photometric_rig.h"

#include "speculum/master/calibration_session.h"

#include "speculum/calibration/camera_pose.h"
#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/flat_field.h"
#include "speculum/calibration/photometric.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/color.h"
#include "speculum/common/dome.h"
#include "speculum/common/projector.h"

#include <cmath>
#include <fstream>
#include <optional>

namespace speculum::calibrate {

using master::CalibrationSession;
using master::CalibrationSessionOptions;
using master::NodePatternDisplay;
using master::stopRequested;

namespace {

void setFailure(ExitCode* failure, ExitCode kind) {
    if (failure) {
        *failure = kind;
    }
}

// After measureProjectors failed: a failed show is the nodes' (or a stop), anything else the
// camera's, the decoder's or the fit's.
ExitCode measureFailure(bool displayFailed) {
    if (!displayFailed) {
        return ExitCode::BadInput;
    }
    return stopRequested() ? ExitCode::Stopped : ExitCode::NodeLost;
}

// What both node paths share, in the same words: the wall checks, the nodes' join and the
// measurement through them. Errors start with `who` (the path's function); `failure`, if given,
// gets the kind of the failure (BadInput until a step says otherwise).
class NodePath {
public:
    NodePath(std::string who, const calibration::CalibrationRunOptions& run, ExitCode* failure)
        : mWho(std::move(who)), mRun(run), mFailure(failure) {
        setFailure(mFailure, ExitCode::BadInput);
    }

    void say(const std::string& s) const {
        if (mRun.progress) {
            mRun.progress(s);
        }
    }
    Error fail(const std::string& why) const { return makeError(mWho + ": " + why); }
    Error fail(ExitCode kind, const std::string& why) const {
        setFailure(mFailure, kind);
        return fail(why);
    }
    void done() const { setFailure(mFailure, ExitCode::Done); }

    // The run's wall, as loaded (sourceWall) and as calibrated (wall: scaled), a dome or a
    // planar wall (whose few fiducials fix the camera's pose, not its lens:
    // `estimateCameraIntrinsics` needs a dome), and the nodes' pattern level in (0, 1].
    Status loadWall(double level, bool estimateCameraIntrinsics) {
        auto loaded = loadWallConfig(mRun.wallFile);
        if (!loaded) {
            return fail(loaded.error().message);
        }
        mSourceWall = loaded.value();
        mWall = mRun.scaleDivisor > 1 ? loaded->scaledDown(mRun.scaleDivisor) : loaded.value();
        if (mWall.screenType == ScreenType::Planar && estimateCameraIntrinsics) {
            return fail("--camera-intrinsics estimate needs a dome wall; '" +
                        mRun.wallFile.string() +
                        "' is planar (screen.type), whose few fiducials fix the camera's pose, "
                        "not its lens (calibrate the lens on a checkerboard)");
        }
        if (!(level > 0.0 && level <= 1.0)) {
            return fail("pattern level " + std::to_string(level) + " outside (0, 1]");
        }
        return {};
    }
    const WallConfig& wall() const { return mWall; }
    const WallConfig& sourceWall() const { return mSourceWall; }

    // Listens (the run's wall and scale, `portOverride`, `portFile`; the rest of `so` as given)
    // and waits for every node; `where` tells the user where the nodes run.
    Expected<std::unique_ptr<CalibrationSession>> join(CalibrationSessionOptions so,
                                                       int portOverride,
                                                       const std::filesystem::path& portFile,
                                                       const std::string& where) const {
        so.wallFile = mRun.wallFile;
        so.scaleDivisor = mRun.scaleDivisor;
        so.portOverride = portOverride;
        so.portFile = portFile;
        say("waiting for " + std::to_string(mWall.nodeCount()) + " nodes on " +
            mWall.cluster.listenAddress + ":" +
            std::to_string(portOverride >= 0 ? portOverride : mWall.cluster.port) +
            " (start speculum-node --id I --wall <the same wall> " + where + ")");
        ExitCode openFailure = ExitCode::BadInput;
        auto session = CalibrationSession::open(so, &openFailure);
        if (!session) {
            return fail(openFailure, session.error().message);
        }
        return session;
    }

    // measureProjectors on the wall through `display` (the session's nodes), then the session
    // closed either way; a failure is the nodes' when a show failed (Display::failed()).
    template <class Display>
    Expected<std::vector<calibration::ProjectorMeasurement>>
    measure(CalibrationSession& session, const std::vector<glm::dvec3>& cameraDomePoints,
            int cameraWidth, int cameraHeight, const std::vector<ProjectorModel>& initialGuesses,
            Display& display, calibration::CameraSource& camera, int progressEvery,
            bool closeAfter = true) const {
        calibration::MeasureOptions mo;
        mo.phasePeriod = mRun.phasePeriod;
        mo.phaseSteps = mRun.phaseSteps;
        mo.progress = mRun.progress;
        mo.progressEvery = progressEvery;
        auto measured =
            calibration::measureProjectors(mWall, cameraDomePoints, cameraWidth, cameraHeight,
                                           initialGuesses, display, camera, mo);
        if (closeAfter || !measured) {
            session.close(measured ? "calibration complete" : "calibration failed");
        }
        if (!measured) {
            return fail(measureFailure(display.failed()), measured.error().message);
        }
        return measured;
    }

    // Pose-unknown: every projector decoded through `display`, the session closed, the camera
    // pose adjusted from `cameraGuess` with the projectors, every projector fitted against the
    // estimated camera's dome points.
    template <class Display>
    Expected<std::vector<calibration::ProjectorMeasurement>>
    measureEstimatingPose(CalibrationSession& session, const ProjectorModel& cameraGuess,
                          const calibration::CameraPoseOptions& poseOptions,
                          const std::vector<ProjectorModel>& initialGuesses, Display& display,
                          calibration::CameraSource& camera, int progressEvery,
                          std::optional<calibration::CameraPoseEstimate>& pose,
                          bool closeAfter = true) const {
        calibration::MeasureOptions mo;
        mo.phasePeriod = mRun.phasePeriod;
        mo.phaseSteps = mRun.phaseSteps;
        mo.progress = mRun.progress;
        mo.progressEvery = progressEvery;
        const Intrinsics& ci = cameraGuess.intrinsics();
        auto decoded =
            calibration::decodeProjectors(mWall, ci.width, ci.height, display, camera, mo);
        if (closeAfter || !decoded) {
            session.close(decoded ? "patterns captured" : "calibration failed");
        }
        if (!decoded) {
            return fail(measureFailure(display.failed()), decoded.error().message);
        }
        say("estimating the camera pose (bundle adjustment over camera and projectors)");
        const DomeModel dome = makeDomeModel(mWall);
        auto estimate =
            calibration::estimateCameraPose(dome, cameraGuess, initialGuesses,
                                            calibration::cameraObservations(*decoded), poseOptions);
        if (!estimate) {
            return fail(estimate.error().message);
        }
        pose = estimate.value();
        say("camera pose: RMS " + std::to_string(pose->initialRmsPx) + " px at the guess, " +
            std::to_string(pose->rmsPx) + " px after " + std::to_string(pose->iterations) +
            " iterations; moved " +
            std::to_string(
                1e3 * glm::length(pose->camera.pose().position - cameraGuess.pose().position)) +
            " mm and " +
            std::to_string(calibration::rotationAngleDeg(cameraGuess.pose().rotation,
                                                         pose->camera.pose().rotation)) +
            " deg from the guess");
        auto measured =
            calibration::fitProjectors(mWall, calibration::cameraDomePoints(pose->camera, dome),
                                       *decoded, pose->projectors, mo);
        if (!measured) {
            return fail(measured.error().message);
        }
        return measured;
    }

private:
    std::string mWho;
    const calibration::CalibrationRunOptions& mRun;
    ExitCode* mFailure;
    WallConfig mWall;
    WallConfig mSourceWall;
};

// The nodes as the display and the simulated camera as the camera: every pixel image a node
// reports with its PATTERN_DONE becomes that projector's image in the simulator, so each capture
// shows exactly what the nodes put up. The noise stream of frame k of projector id is
// id * 1000 + k, as SimulatedPatternDisplay sets it.
class ReadbackCameraDisplay : public display::PatternDisplay {
public:
    ReadbackCameraDisplay(NodePatternDisplay& nodes, calibration::SimulatedCameraSource& camera,
                          const calibration::SimRig& rig, const display::PatternLayout& layout)
        : mNodes(nodes), mCamera(camera), mRig(rig), mLayout(layout) {
        mNodes.onReadback = [this](int node, const ImageRGBA8& shown) { feed(node, shown); };
    }
    ~ReadbackCameraDisplay() override { mNodes.onReadback = nullptr; }
    ReadbackCameraDisplay(const ReadbackCameraDisplay&) = delete;
    ReadbackCameraDisplay& operator=(const ReadbackCameraDisplay&) = delete;

    Status show(int projector, const display::PatternSpec& spec) override {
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
        auto index = display::patternIndexOf(mLayout, spec);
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
        GreyImage grey{shown.width, shown.height, std::vector<float>(n)};
        for (size_t i = 0; i < n; ++i) {
            grey.pixels[i] = shown.pixels[4 * i]; // the nodes show grey: R = G = B
        }
        mCamera.setProjectorImage(node, std::move(grey));
        mLitFed = mLitFed || node == mLit;
    }

    NodePatternDisplay& mNodes;
    calibration::SimulatedCameraSource& mCamera;
    const calibration::SimRig& mRig;
    display::PatternLayout mLayout;
    std::optional<std::string> mFeedError;
    int mLit = -1;
    bool mLitFed = false;
    bool mFailed = false;
};

} // namespace

Expected<RealWallCalibration> calibrateRealWall(const RealWallCalibrationOptions& options,
                                                ExitCode* failure) {
    NodePath path("calibrateRealWall", options, failure);
    if (auto st = path.loadWall(options.level, options.estimateCameraIntrinsics); !st) {
        return st.error();
    }
    const WallConfig& wall = path.wall();
    const bool planar = wall.screenType == ScreenType::Planar;
    if (planar && !options.fiducials.empty() && !options.estimateCameraPose) {
        return path.fail("--fiducial on the planar wall '" + options.wallFile.string() +
                         "' fixes the camera's pose: it needs --camera-pose estimate");
    }
    const DomeModel dome = makeDomeModel(wall); // a dome's; the pose estimate's screen
    auto camera = calibration::loadCameraModel(options.cameraModelFile, wall);
    if (!camera) {
        return path.fail(camera.error().message);
    }
    // A planar wall's pose from its fiducials alone, before the nodes are waited for (the
    // structured light cannot tell it: estimatePlanarCameraPose); from here on the camera is
    // the estimated one.
    std::optional<calibration::CameraPoseEstimate> pose;
    if (planar && options.estimateCameraPose) {
        std::vector<calibration::DomeFiducial> marks;
        for (const auto& f : options.fiducials) {
            marks.push_back(
                {calibration::planarWallPoint(path.sourceWall(), f.where), f.cameraPixel});
        }
        calibration::CameraPoseOptions po;
        po.fiducialSigmaPx = options.fiducialSigmaPx;
        auto estimate = calibration::estimatePlanarCameraPose(camera.value(), marks, po);
        if (!estimate) {
            return path.fail(estimate.error().message);
        }
        pose = estimate.value();
        path.say("camera pose from " + std::to_string(marks.size()) + " fiducials: RMS " +
                 std::to_string(pose->initialRmsPx) + " px at camera.toml's pose, " +
                 std::to_string(pose->rmsPx) + " px after; moved " +
                 std::to_string(
                     1e3 * glm::length(pose->camera.pose().position - camera->pose().position)) +
                 " mm and " +
                 std::to_string(calibration::rotationAngleDeg(camera->pose().rotation,
                                                              pose->camera.pose().rotation)) +
                 " deg from it");
        camera = pose->camera;
    }
    // The camera first: a missing camera must not wait out the nodes' join first.
    calibration::VideoCaptureOptions vc;
    vc.device = options.camera;
    vc.dropFrames = options.dropFrames;
    vc.exposure = options.cameraExposure;
    auto source = calibration::VideoCaptureSource::open(vc);
    if (!source) {
        return path.fail(source.error().message);
    }
    path.say("camera: " + source.value()->describe() + ", model " +
             std::to_string(camera->intrinsics().width) + "x" +
             std::to_string(camera->intrinsics().height));
    // A bad flat-field file fails here, not after the structured light; it is fitted again
    // once the camera's response is known.
    const int camW = camera->intrinsics().width, camH = camera->intrinsics().height;
    if (!options.cameraFlatFieldFile.empty()) {
        auto flat = calibration::loadCameraFlatField(options.cameraFlatFieldFile, camW, camH, 1.0);
        if (!flat) {
            return path.fail(flat.error().message);
        }
    }
    const std::vector<glm::dvec3> points = calibration::cameraScreenPoints(camera.value(), wall);
    long seeing = 0;
    for (const glm::dvec3& p : points) {
        seeing += std::isfinite(p.x);
    }
    if (seeing == 0) {
        return path.fail("camera model '" + options.cameraModelFile.string() +
                         "' sees no point of the screen (check position and rotation)");
    }
    CalibrationSessionOptions so;
    so.settle = options.settle;
    auto session = path.join(so, options.portOverride, options.portFile, "on each projector PC");
    if (!session) {
        return session.error();
    }
    path.say("all nodes joined");
    // Photometry where the camera allows it: its response first (every capture after it, the
    // structured light's included, is linearised), the flats after the geometry.
    const bool photometric = options.photometric && source.value()->hasExposureControl();
    if (options.photometric && !photometric) {
        path.say("photometry skipped: " + source.value()->describe() +
                 " has no exposure control (--camera-exposure E for a live camera, " +
                 calibration::kCaptureManifestName + " beside an image sequence)");
    }
    std::optional<NodePhotometricRig> flats;
    double cameraGamma = 1.0;
    if (photometric) {
        flats.emplace(*session.value(), *source.value());
        path.say("photometry: camera response (two exposures of flats on the nodes)");
        auto g = calibration::measureCameraResponse(*flats, wall.nodeCount());
        if (!g) {
            return path.fail(measureFailure(flats->failed()), g.error().message);
        }
        cameraGamma = *g;
        path.say("camera response gamma " + std::to_string(cameraGamma));
    }
    calibration::LinearisedCameraSource linearCamera(*source.value(), cameraGamma);
    calibration::CameraSource& captures =
        photometric ? static_cast<calibration::CameraSource&>(linearCamera)
                    : static_cast<calibration::CameraSource&>(*source.value());
    NodePatternDisplay display(*session.value(), options.phasePeriod, options.phaseSteps,
                               options.level);
    std::vector<ProjectorModel> guesses;
    guesses.reserve(static_cast<size_t>(wall.nodeCount()));
    for (int id = 0; id < wall.nodeCount(); ++id) {
        guesses.push_back(calibration::nominalProjector(wall, id));
    }
    calibration::CameraPoseOptions poseOptions;
    // A dome's fiducials (a planar wall's fixed the pose above).
    if (!planar) {
        for (const auto& f : options.fiducials) {
            constexpr double kDeg = 3.14159265358979323846 / 180.0;
            poseOptions.fiducials.push_back(
                {dome.pointAt({f.where.x * kDeg, f.where.y * kDeg}), f.cameraPixel});
        }
    }
    poseOptions.fiducialSigmaPx = options.fiducialSigmaPx;
    poseOptions.estimateIntrinsics = options.estimateCameraIntrinsics;
    auto measured =
        options.estimateCameraPose && !planar
            ? path.measureEstimatingPose(*session.value(), camera.value(), poseOptions, guesses,
                                         display, captures, 1, pose, !photometric)
            : path.measure(*session.value(), points, camera->intrinsics().width,
                           camera->intrinsics().height, guesses, display, captures, 1,
                           !photometric);
    if (!measured) {
        return measured.error();
    }
    auto file =
        calibration::writeCalibratedWall(wall, path.sourceWall(), measured.value(), options.outDir);
    if (!file) {
        return path.fail(ExitCode::OutputFailed, file.error().message);
    }
    std::string photometry;
    if (flats) {
        path.say("photometry: flats through the nodes, all projectors at once");
        const ProjectorModel& cam = pose ? pose->camera : camera.value();
        calibration::PhotometricOptions po;
        po.progress = options.progress;
        po.cameraGamma = cameraGamma;
        po.gradientPerM = options.luminanceGradientPerM;
        if (!options.cameraFlatFieldFile.empty()) {
            auto flat = calibration::loadCameraFlatField(options.cameraFlatFieldFile, camW, camH,
                                                         cameraGamma);
            if (!flat) {
                return path.fail(flat.error().message);
            }
            path.say("camera flat field '" + options.cameraFlatFieldFile.string() +
                     "': darkest gain " + std::to_string(flat->minGain) + ", rms residual " +
                     std::to_string(flat->rmsResidual));
            po.cameraFlatField = std::move(flat->gain);
        } else {
            // The camera's fall-off is then taken for the screen's.
            path.say("no camera flat field (--camera-flat-field): the camera's own fall-off is "
                     "taken for the wall's");
        }
        auto result = calibration::calibratePhotometry(
            calibration::fittedScreenImages(measured.value()), cam,
            pose && !planar ? calibration::cameraDomePoints(cam, dome) : points, *flats, po);
        session.value()->close(result ? "calibration complete" : "calibration failed");
        if (!result) {
            return path.fail(measureFailure(flats->failed()), result.error().message);
        }
        if (auto st = calibration::writeColourCorrections(result->corrections, measured.value(),
                                                          file.value(), options.outDir);
            !st) {
            return path.fail(ExitCode::OutputFailed, st.error().message);
        }
        photometry = result->summary();
        std::ofstream(options.outDir / "photometry.txt") << photometry;
    }
    path.done();
    for (const auto& m : measured.value()) {
        path.say("projector " + std::to_string(m.id) + ": " + std::to_string(m.correspondences) +
                 " correspondences, fit RMS " + std::to_string(m.fitRmsPx) + " px");
    }
    return RealWallCalibration{std::move(measured.value()), std::move(photometry), file.value(),
                               pose};
}

Expected<calibration::CalibrationReport>
calibrateThroughNodes(const ThroughNodesCalibrationOptions& options, ExitCode* failure) {
    NodePath path("calibrateThroughNodes", options, failure);
    if (auto st = path.loadWall(options.level, options.estimateCameraIntrinsics); !st) {
        return st.error();
    }
    const WallConfig& wall = path.wall();
    auto layout = display::patternLayout(
        {wall.tileWidth, wall.tileHeight, options.phasePeriod, options.phaseSteps});
    if (!layout) {
        return path.fail(layout.error().message);
    }
    // The rig and its camera first: a bad rig must not wait out the nodes' join first.
    auto rig = calibration::loadRig(options.rigFile, wall);
    if (!rig) {
        return path.fail(rig.error().message);
    }
    path.say("building the simulated rig's camera mapping (" +
             std::to_string(rig->camera.intrinsics().width) + "x" +
             std::to_string(rig->camera.intrinsics().height) + " camera)");
    // A planar wall's pose from the fiducials alone, before the nodes are waited for.
    std::optional<calibration::CameraPoseEstimate> planarPose;
    if (wall.screenType == ScreenType::Planar && options.estimateCameraPose) {
        auto estimate = calibration::estimateSimulatedPlanarPose(wall, rig.value(), options);
        if (!estimate) {
            return path.fail(estimate.error().message);
        }
        planarPose = estimate.value();
    }
    const calibration::SimMapping mapping = calibration::buildSimMapping(rig.value());
    calibration::SimulatedCameraSource camera(rig.value(), mapping);
    calibration::SimulatedColourCameraSource colourCamera(rig.value(), mapping);
    CalibrationSessionOptions so;
    so.readback = true; // the simulated camera sees what the nodes report they show
    auto session = path.join(so, options.portOverride, options.portFile, "for each projector");
    if (!session) {
        return session.error();
    }
    path.say("all nodes joined; patterns through the nodes, captures by the simulated camera");
    // Photometry as the simulator path runs it: the camera's response first (every capture after
    // it, the structured light's included, is linearised), the flats after the geometry. The
    // nodes show each flat as raw 8-bit drive; the camera sees the light an ideal sRGB projector
    // emits for the bytes each node reports, the rig's projector photometry applied on capture.
    std::optional<NodePhotometricRig> photometric;
    double cameraGamma = 1.0;
    const bool linearise = calibration::measuresCameraResponse(options, rig.value());
    if (linearise) {
        photometric.emplace(*session.value(), colourCamera);
        photometric->onReadback = [&](int node, const ImageRGBA8& shown) -> Status {
            const Intrinsics& in = rig->trueProjectors.at(static_cast<size_t>(node)).intrinsics();
            if (shown.width != in.width || shown.height != in.height ||
                shown.pixels.size() != 4 * static_cast<size_t>(in.width) * in.height) {
                return makeError("node " + std::to_string(node) + " reported " +
                                 std::to_string(shown.width) + "x" + std::to_string(shown.height) +
                                 " pixels for a " + std::to_string(in.width) + "x" +
                                 std::to_string(in.height) + " projector");
            }
            colourCamera.setProjectorImage(node, linearImageFromSrgb8(shown, 255.0f));
            return {};
        };
        path.say(std::string(options.photometric ? "photometry: " : "") +
                 "camera response (two exposures of flats on the nodes), before the structured "
                 "light");
        auto g = calibration::measureCameraResponse(*photometric, wall.nodeCount());
        if (!g) {
            return path.fail(measureFailure(photometric->failed()), g.error().message);
        }
        cameraGamma = *g;
    }
    calibration::LinearisedCameraSource linearCamera(camera, cameraGamma);
    calibration::CameraSource& source = linearise
                                            ? static_cast<calibration::CameraSource&>(linearCamera)
                                            : static_cast<calibration::CameraSource&>(camera);
    NodePatternDisplay nodes(*session.value(), options.phasePeriod, options.phaseSteps,
                             options.level);
    ReadbackCameraDisplay display(nodes, camera, rig.value(), layout.value());
    // The same starting models and camera guess as the simulator path, so the two paths are
    // comparable.
    std::optional<calibration::CameraPoseEstimate> pose;
    const int every = calibration::MeasureOptions{}.progressEvery;
    const bool closeAfter = !options.photometric;
    auto measured =
        planarPose ? path.measure(*session.value(),
                                  calibration::cameraScreenPoints(planarPose->camera, wall),
                                  mapping.cameraWidth, mapping.cameraHeight, rig->nominalProjectors,
                                  display, source, every, closeAfter)
        : options.estimateCameraPose
            ? path.measureEstimatingPose(
                  *session.value(), calibration::simulatedCameraGuess(rig->camera, options),
                  calibration::simulatedCameraPoseOptions(rig.value(), options),
                  rig->nominalProjectors, display, source, every, pose, closeAfter)
            : path.measure(*session.value(), mapping.domePoints, mapping.cameraWidth,
                           mapping.cameraHeight, rig->nominalProjectors, display, source, every,
                           closeAfter);
    if (!measured) {
        return measured.error();
    }
    if (planarPose) {
        pose = planarPose;
    }
    // The flats while the nodes are still joined, the session closed as soon as they are taken
    // (the report below renders views for a while and needs no node).
    std::optional<calibration::PhotometricResult> photometry;
    if (options.photometric) {
        path.say("photometry: flats through the nodes, all projectors at once");
        const ProjectorModel& cam = pose ? pose->camera : rig->camera;
        // The simulator path's photometry starts a fresh rig, its noise frames from the first.
        colourCamera.setNoiseFrame(calibration::SimulatedColourCameraSource::kFirstNoiseFrame);
        auto result = calibration::measureRigPhotometry(
            rig.value(), mapping, cam,
            pose ? calibration::cameraScreenPoints(cam, wall) : mapping.domePoints,
            measured.value(), options, cameraGamma, *photometric);
        session.value()->close(result ? "calibration complete" : "calibration failed");
        if (!result) {
            return path.fail(measureFailure(photometric->failed()),
                             "photometry: " + result.error().message);
        }
        photometry = std::move(result.value());
    }
    auto report = calibration::reportSimulatedCalibration(wall, path.sourceWall(), rig.value(),
                                                          mapping, measured.value(), options);
    if (!report) {
        return path.fail(ExitCode::OutputFailed, report.error().message);
    }
    if (pose) {
        calibration::reportCameraPose(rig.value(), options, *pose, report.value());
    }
    if (photometry) {
        if (auto st =
                calibration::reportRigPhotometry(rig.value(), mapping, measured.value(), options,
                                                 *photometry, "photometry", report.value());
            !st) {
            return path.fail(ExitCode::OutputFailed, st.error().message);
        }
    }
    path.done();
    return report;
}

} // namespace speculum::calibrate

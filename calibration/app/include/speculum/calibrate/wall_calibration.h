#pragma once
// speculum-calibrate's two paths through a real cluster: the master's pattern session
// (speculum/master/calibration_session.h) shows the patterns on the nodes, a real camera
// (--camera) or the wall simulator fed with what the nodes report they show (--through-nodes)
// captures them, and the device-independent calibration::measureProjectors decodes and fits.
// The calibration library itself knows nothing of the cluster; this layer joins the two.

#include "speculum/calibration/calibrate.h"
#include "speculum/common/exit_code.h"
#include "speculum/common/expected.h"

#include <chrono>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace speculum::calibrate {

// speculum-calibrate --camera: the whole real-wall path (the nodes run with the same wallFile).
struct RealWallCalibrationOptions : calibration::CalibrationRunOptions {
    std::string camera;                    // VideoCaptureSource device / URL / sequence
    std::filesystem::path cameraModelFile; // deploy/config/camera.toml
    double level = 0.8; // white at 80 %: headroom against saturation where projectors overlap
    std::chrono::milliseconds settle{200};
    int dropFrames = 3;
    // Photometry after the geometry (the flats on the nodes, colour frames from the camera):
    // runs where the camera can take colour frames at an exposure, i.e. a live camera with
    // `cameraExposure` (its base exposure in the driver's CAP_PROP_EXPOSURE units) or an image
    // sequence with its exposures.txt; skipped (and said) otherwise.
    bool photometric = true;
    double cameraExposure = 0.0;
    // The camera's flat field (calibration/flat_field.h): an image of a uniformly lit target
    // taken with this camera and lens; empty: none, the camera's fall-off taken for the wall's.
    std::filesystem::path cameraFlatFieldFile;
    int portOverride = -1;
    std::filesystem::path portFile;
    // --camera-pose estimate: the camera model's pose is only a rough guess; on a dome the pose
    // is estimated from the correspondences (calibration::estimateCameraPose), its gauge fixed
    // by these marked dome points where the camera sees them (none: the mounting prior alone);
    // on a planar wall from these marked wall points alone (estimatePlanarCameraPose, at least
    // calibration::kMinPlanarFiducials of them), before any node is waited for.
    bool estimateCameraPose = false;
    // --camera-intrinsics estimate: camera.toml's focal length and k1, k2 are only a guess too,
    // adjusted with the pose (calibration::CameraPoseOptions::estimateIntrinsics).
    bool estimateCameraIntrinsics = false;
    struct Fiducial {
        // A dome's: azimuth (dome frame, as camera.toml's yaw) and elevation above the rim
        // plane, degrees. A planar wall's: the wall pixel x, y (planarWallPixel: x right, y
        // down from the wall's top-left corner, in the wall file's tileRect units at its native
        // size, whatever --scale).
        glm::dvec2 where{0.0};
        glm::dvec2 cameraPixel{0.0};
    };
    std::vector<Fiducial> fiducials;
    double fiducialSigmaPx = 0.5; // how well they were found in the image
};

struct RealWallCalibration {
    std::vector<calibration::ProjectorMeasurement> projectors;
    std::string photometry;         // calibratePhotometry's summary; empty where it did not run
    std::filesystem::path wallFile; // calibrated-wall.toml
    std::optional<calibration::CameraPoseEstimate> cameraPose; // --camera-pose estimate
};

// Loads wall and camera model, opens the camera (before waiting for any node, so a missing
// camera fails at once), admits the nodes, shows and captures every pattern of every projector,
// decodes, fits, and writes node<i>.pfm + calibrated-wall.toml into outDir. Errors name
// calibrateRealWall and the step (the camera's VideoCaptureSource::open/capture, the nodes'
// Cluster::join, ...); `failure`, if given, gets the kind of failure (the exit code).
Expected<RealWallCalibration> calibrateRealWall(const RealWallCalibrationOptions& options,
                                                ExitCode* failure = nullptr);

// speculum-calibrate --through-nodes: the real-wall flow exactly (this process is the master
// side, the user or a script starts the nodes, PATTERN / PATTERN_DONE as raw projector pixels),
// but the camera is the wall simulator of `rigFile`, fed with the pixels each node reports it
// shows (readback). The rig is known, so the report is calibrateSimulatedRig's: accuracy
// against its true projectors, misregistration, eye views.
// The calibration options are calibrateSimulatedRig's: wallFile, rigFile, outDir, ...
struct ThroughNodesCalibrationOptions : calibration::CalibrateOptions {
    // The nodes round level * pattern to 8 bits; the simulator path shows the same level
    // unrounded.
    double level = calibration::kSimulatedPatternLevel;
    int portOverride = -1;
    std::filesystem::path portFile;
};

// Loads wall and rig and builds the simulated camera (before waiting for any node, so a bad rig
// fails at once), admits the nodes, measures every projector, writes what
// reportSimulatedCalibration writes. Errors name calibrateThroughNodes and the step;
// `failure` as for calibrateRealWall (a node reporting pixels of the wrong size is NodeLost).
Expected<calibration::CalibrationReport>
calibrateThroughNodes(const ThroughNodesCalibrationOptions& options, ExitCode* failure = nullptr);

} // namespace speculum::calibrate

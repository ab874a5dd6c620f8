#pragma once
// The master side of a real-wall calibration: the nodes join exactly as for a run (the same
// admission, handshake, CONFIG and scene upload as runMaster), then instead of frames they get
// PATTERNs: one node shows a structured-light frame full-screen as raw projector pixels, every
// other node shows black, and the camera may capture once every node has acknowledged and the
// settle delay (the camera's latency) is over.
//
// Threads: a session belongs to the thread that opened it (it does every send and waits on the
// same event queue as the master's run); one reader thread per node connection, as in
// runMaster.

#include "speculum/calibration/calibrate.h"
#include "speculum/common/expected.h"
#include "speculum/common/image.h"
#include "speculum/common/wall.h"
#include "speculum/protocol/messages.h"

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace speculum::master {

// What made a calibration fail, as speculum-calibrate's exit code (the same codes as
// speculum-master's).
enum class CalibrationExit : int {
    Done = 0,
    BadInput = 1,        // wall, rig, camera model, camera, secret; decode or fit failed
    NodesDidNotJoin = 2, // join timeout (the message names the nodes) or the port was taken
    NodeLost = 3,        // a node lost, refused a pattern or timed out during calibration
    OutputFailed = 4,    // tables, wall config or report could not be written
    Stopped = 130,       // SIGINT / SIGTERM (requestStop)
};

// requestStop() was called since the last session or run started.
bool stopRequested();

struct CalibrationSessionOptions {
    std::filesystem::path wallFile; // required: the wall the nodes were started with
    int scaleDivisor = 1;           // divide every pixel size (tests, quick runs)
    int portOverride = -1;          // -1: the wall config's port; 0: ephemeral
    std::filesystem::path portFile; // write the listening port here (tests, scripts)
    // Wait after every node acknowledged a pattern and before the camera may capture: the
    // projector's and camera's latency (a frame or two of each) plus exposure.
    std::chrono::milliseconds settle{0};
    bool readback = false; // nodes send back the pixels they show (tests)
};

class CalibrationSession {
public:
    ~CalibrationSession(); // says BYE to every node
    CalibrationSession(const CalibrationSession&) = delete;
    CalibrationSession& operator=(const CalibrationSession&) = delete;

    // Loads the wall (and the built-in scene every node needs to join), listens on the wall's
    // cluster port and waits for all nodes (join timeout from the wall). Errors name
    // CalibrationSession::open or the master's step that failed (Cluster::join names the nodes
    // that never came); `failure`, if given, says which kind (BadInput, NodesDidNotJoin,
    // Stopped).
    static Expected<std::unique_ptr<CalibrationSession>>
    open(const CalibrationSessionOptions& options, CalibrationExit* failure = nullptr);

    const WallConfig& wall() const; // as the nodes got it (scaled)
    int port() const;

    struct Shown {
        // Per node, the pixels it reported with this call's acknowledgement (readback on and
        // a message sent to that node this time), else empty.
        std::vector<std::optional<ImageRGBA8>> readbacks;
        std::vector<std::string> notes; // each node's PATTERN_DONE note (empty if not sent)
    };
    // `pattern` on `node`; every other node shows black (sent only to nodes that show anything
    // else). Waits for each node's PATTERN_DONE (frame timeout of the wall), then the settle
    // delay. The sequence number is the session's own. Errors name
    // CalibrationSession::showPattern and the node: out of range, lost, refused the pattern
    // (its reason, naming the field), or timed out.
    Expected<Shown> showPattern(int node, protocol::PatternMsg pattern);

    // BYE to every node (idempotent).
    void close(const std::string& reason);

private:
    CalibrationSession();
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

// calibration::PatternDisplay through the nodes of a session.
class NodePatternDisplay : public calibration::PatternDisplay {
public:
    // `level` in (0, 1]: the nodes show round(level * pattern); period/steps as the pattern set.
    NodePatternDisplay(CalibrationSession& session, int phasePeriod, int phaseSteps, double level);
    Status show(int projector, const calibration::PatternSpec& spec) override;

    // With the session's readback on: called for every node that reported its pixels during a
    // show (tests feed them to a simulated camera).
    std::function<void(int node, const ImageRGBA8& shown)> onReadback;

    // A show failed (a node lost, refused the pattern, timed out, or a stop was requested):
    // tells a node failure from a camera / decode / fit failure after measureProjectors.
    bool failed() const { return mFailed; }

private:
    CalibrationSession& mSession;
    bool mFailed = false;
    int mPeriod;
    int mSteps;
    double mLevel;
};

// protocol <-> calibration description of one frame.
protocol::PatternMsg toPatternMsg(const calibration::PatternSpec& spec, int phasePeriod,
                                  int phaseSteps, double level);

// speculum-calibrate --camera: the whole real-wall path (the nodes run with the same wallFile).
struct RealWallCalibrationOptions : calibration::CalibrationRunOptions {
    std::string camera;                    // VideoCaptureSource device / URL / sequence
    std::filesystem::path cameraModelFile; // deploy/config/camera.toml
    double level = 0.8; // white at 80 %: headroom against saturation where projectors overlap
    std::chrono::milliseconds settle{200};
    int dropFrames = 3;
    int portOverride = -1;
    std::filesystem::path portFile;
};

struct RealWallCalibration {
    std::vector<calibration::ProjectorMeasurement> projectors;
    std::filesystem::path wallFile; // calibrated-wall.toml
};

// Loads wall and camera model, opens the camera (before waiting for any node, so a missing
// camera fails at once), admits the nodes, shows and captures every pattern of every projector,
// decodes, fits, and writes node<i>.pfm + calibrated-wall.toml into outDir. Errors name
// calibrateRealWall and the step (the camera's VideoCaptureSource::open/capture, the nodes'
// Cluster::join, ...); `failure`, if given, gets the kind of failure (the exit code).
Expected<RealWallCalibration> calibrateRealWall(const RealWallCalibrationOptions& options,
                                                CalibrationExit* failure = nullptr);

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
calibrateThroughNodes(const ThroughNodesCalibrationOptions& options,
                      CalibrationExit* failure = nullptr);

} // namespace speculum::master

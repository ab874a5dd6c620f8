#pragma once
// Process exit codes shared by speculum-master and speculum-calibrate (scripts and tests read
// them): what made a run end.

namespace speculum {

enum class ExitCode : int {
    Done = 0,
    BadInput = 1,        // wall, scene, rig, camera model, camera, secret; decode or fit failed
    NodesDidNotJoin = 2, // join timeout (the message names the nodes) or the port was taken
    NodeLost = 3,        // a node lost, refused a message or timed out during the run
    OutputFailed = 4,    // images, stats, tables, wall config or report could not be written
    Stopped = 130,       // SIGINT / SIGTERM
};

constexpr int exitStatus(ExitCode code) {
    return static_cast<int>(code);
}

} // namespace speculum

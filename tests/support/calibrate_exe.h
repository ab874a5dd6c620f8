#pragma once
// speculum-calibrate's node paths as the tests run them (ClusterCalibrate*ExeGLTest): the
// executable as the master side on an ephemeral port, the real speculum-node processes joining
// it, and the captures a real camera would take of the nodes' structured light, pre-rendered by
// the simulator for the --camera image-sequence path.

#include "speculum/calibration/wall_sim.h"
#include "speculum/display/colour_correction.h"
#include "speculum/common/image.h"
#include "speculum/common/projector.h"
#include "speculum/common/wall.h"

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace speculum::test {

struct CalibrateRun {
    int rc = -1;
    std::string log;
    double seconds = 0.0;
};

// SPECULUM_CALIBRATE_EXE with `args` (listening on an ephemeral port, its log dir/calibrate.log),
// then `nodes` node processes of `wallFile` joining it; waits for all of them (180 s for the
// executable). Every node must exit 0 (the executable says BYE).
CalibrateRun runCalibrateWithNodes(const std::filesystem::path& dir,
                                   const std::filesystem::path& wallFile,
                                   std::vector<std::string> args, int nodes);

// A camera.toml (calibration::loadCameraModel) describing `camera`, its pose as a rotation.
std::string cameraToml(const ProjectorModel& camera);

// speculum-calibrate's arguments for a real-camera run from the image sequence
// caps/cap_%04d.png taken by `camera`, whose camera.toml this writes into `dir`; the tables go
// to dir/out, at pixel sizes divided by `scale`; no settle delay and no dropped frames.
std::vector<std::string> sequenceCameraArgs(const std::filesystem::path& dir,
                                            const std::filesystem::path& wallFile,
                                            const ProjectorModel& camera,
                                            const std::filesystem::path& caps, int scale);

// Every projector of `wall` (as calibrated: the run's scale) in turn showing every
// structured-light frame exactly as a node shows it at the executable's default level
// (round(0.8 * value), 8 bits), every other projector black, in the order measureProjectors
// asks for them: `sink` gets each capture of `rig`'s camera. With `noisePerFrame` each capture's
// noise stream is fixed by projector and frame, else it counts on from the last. Failures are
// gtest failures (check HasFatalFailure).
void captureStructuredLight(const WallConfig& wall, const calibration::SimRig& rig,
                            const calibration::SimMapping& mapping, bool noisePerFrame,
                            const std::function<void(const GreyImage&)>& sink);

// captureStructuredLight written as dir/cap_%04d.png one file at a time (the whole sequence
// never sits in memory); returns the number of frames.
int writeStructuredLightSequence(const WallConfig& wall, const calibration::SimRig& rig,
                                 const calibration::SimMapping& mapping,
                                 const std::filesystem::path& dir);

// The colour files dir/node<i>-colour.toml of a calibrated wall at `native` size, read back at
// the `scaled` wall's size as a node of a --scale run does; empty (and a gtest failure) when one
// cannot be read.
std::vector<display::ColourCorrection> readColourCorrections(const std::filesystem::path& dir,
                                                             const WallConfig& native,
                                                             const WallConfig& scaled);

// "gamma max |error| 0.0094" in an executable's report: the number after `key` (a gtest failure
// and -1 when `key` is missing).
double figureAfter(const std::string& log, const std::string& key);

} // namespace speculum::test

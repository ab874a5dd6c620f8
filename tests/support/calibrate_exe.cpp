#include "calibrate_exe.h"

#include "test_support.h"

#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/calibrate.h"
#include "speculum/display/pattern.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace speculum::test {

using namespace std::chrono_literals;

CalibrateRun runCalibrateWithNodes(const std::filesystem::path& dir,
                                   const std::filesystem::path& wallFile,
                                   std::vector<std::string> args, int nodes) {
    args.insert(args.begin(), SPECULUM_CALIBRATE_EXE);
    const auto t0 = std::chrono::steady_clock::now();
    const pid_t exe = spawnListening(args, dir, dir / "calibrate.log");
    EXPECT_GT(exe, 0);
    std::vector<pid_t> pids;
    if (nodes > 0) {
        const int port = waitForPortFile(portFile(dir), 60s);
        EXPECT_GT(port, 0) << "the executable wrote no port";
        if (port > 0) {
            pids = startNodes(wallFile, port, dir, nodes);
        }
    }
    CalibrateRun r;
    r.rc = waitFor(exe, 180s);
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    r.log = slurp(dir / "calibrate.log");
    expectNodesExitZero(pids, dir, 30s);
    return r;
}

std::string cameraToml(const ProjectorModel& c) {
    std::ostringstream s;
    s.precision(17);
    const Intrinsics& in = c.intrinsics();
    const Distortion& d = c.distortion();
    const glm::dmat3& r = c.pose().rotation;
    s << "[camera]\nwidth = " << in.width << "\nheight = " << in.height << "\nfx = " << in.fx
      << "\nfy = " << in.fy << "\ncx = " << in.cx << "\ncy = " << in.cy << "\nk1 = " << d.k1
      << "\nk2 = " << d.k2 << "\np1 = " << d.p1 << "\np2 = " << d.p2 << "\nposition = ["
      << c.pose().position.x << ", " << c.pose().position.y << ", " << c.pose().position.z
      << "]\nrotation = [";
    // Rows of the world -> camera rotation: the camera's x, y, z in rig space.
    for (int i = 0; i < 3; ++i) {
        s << (i ? ", " : "") << "[" << r[0][i] << ", " << r[1][i] << ", " << r[2][i] << "]";
    }
    s << "]\n";
    return s.str();
}

std::vector<std::string> sequenceCameraArgs(const std::filesystem::path& dir,
                                            const std::filesystem::path& wallFile,
                                            const ProjectorModel& camera,
                                            const std::filesystem::path& caps, int scale) {
    std::ofstream(dir / "camera.toml") << cameraToml(camera);
    return {"--wall",         wallFile.string(),
            "--camera",       (caps / "cap_%04d.png").string(),
            "--camera-model", (dir / "camera.toml").string(),
            "--out",          (dir / "out").string(),
            "--scale",        std::to_string(scale),
            "--settle-ms",    "0",
            "--drop-frames",  "0"};
}

void captureStructuredLight(const WallConfig& wall, const calibration::SimRig& rig,
                            const calibration::SimMapping& mapping, bool noisePerFrame,
                            const std::function<void(const GreyImage&)>& sink) {
    const display::PatternConfig config{wall.tileWidth, wall.tileHeight, 16, 4};
    auto layout = display::patternLayout(config);
    ASSERT_TRUE(layout);
    calibration::SimulatedCameraSource camera(rig, mapping);
    const GreyImage black{
        config.projectorWidth, config.projectorHeight,
        std::vector<float>(static_cast<size_t>(config.projectorWidth * config.projectorHeight))};
    for (int id = 0; id < wall.nodeCount(); ++id) {
        if (id > 0) {
            camera.setProjectorImage(id - 1, black);
        }
        for (int k = 0; k < layout->count(); ++k) {
            auto pattern = display::generatePattern(config, k);
            ASSERT_TRUE(pattern) << pattern.error().message;
            for (float& v : pattern->pixels) {
                v = static_cast<float>(std::lround(calibration::kSimulatedPatternLevel * v));
            }
            camera.setProjectorImage(id, std::move(pattern.value()));
            if (noisePerFrame) {
                camera.setNoiseFrame(id * 1000 + k);
            }
            auto capture = camera.capture();
            ASSERT_TRUE(capture) << capture.error().message;
            sink(capture.value());
        }
    }
}

int writeStructuredLightSequence(const WallConfig& wall, const calibration::SimRig& rig,
                                 const calibration::SimMapping& mapping,
                                 const std::filesystem::path& dir) {
    int frame = 0;
    captureStructuredLight(wall, rig, mapping, false, [&](const GreyImage& capture) {
        // writeCaptureSequence numbers from 0: one file at a time, renamed into place.
        ASSERT_TRUE(calibration::writeCaptureSequence({capture}, dir / "one_%04d.png"));
        char name[32];
        std::snprintf(name, sizeof name, "cap_%04d.png", frame++);
        std::filesystem::rename(dir / "one_0000.png", dir / name);
    });
    return frame;
}

std::vector<display::ColourCorrection> readColourCorrections(const std::filesystem::path& dir,
                                                             const WallConfig& native,
                                                             const WallConfig& scaled) {
    std::vector<display::ColourCorrection> out;
    for (int id = 0; id < scaled.nodeCount(); ++id) {
        const auto file = display::colourFileFor(dir / ("node" + std::to_string(id) + ".pfm"));
        auto cc = display::readColourCorrection(file, native.tileWidth, native.tileHeight);
        EXPECT_TRUE(cc.ok()) << cc.error().message;
        if (!cc) {
            return {};
        }
        out.push_back(
            display::resampleColourCorrection(cc.value(), scaled.tileWidth, scaled.tileHeight));
    }
    return out;
}

double figureAfter(const std::string& log, const std::string& key) {
    const size_t at = log.find(key);
    if (at == std::string::npos) {
        ADD_FAILURE() << "no '" << key << "' in\n" << log;
        return -1.0;
    }
    return std::stod(log.substr(at + key.size()));
}

} // namespace speculum::test

#pragma once
// Photometric captures as a user with a real camera records them: a PhotometricRig that passes
// every capture of an inner rig (the simulator) to `onCapture` with its exposure (tests write
// them as a camera's image sequence with its exposures.txt), the photometric rig file with a
// smaller camera (as text and parsed), and the camera's flat-field shot as a file.

#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/photometric.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/check.h"
#include "speculum/common/wall.h"

#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <utility>

namespace speculum::test {

class RecordingPhotometricRig : public calibration::PhotometricRig {
public:
    using OnCapture = std::function<Status(const ImageRGBF& frame, double exposure)>;
    RecordingPhotometricRig(calibration::PhotometricRig& inner, OnCapture onCapture)
        : mInner(inner), mOnCapture(std::move(onCapture)) {}
    Status showFlat(const std::vector<glm::dvec3>& drives) override {
        return mInner.showFlat(drives);
    }
    Expected<ImageRGBF> capture(double exposure) override {
        auto frame = mInner.capture(exposure);
        SPECULUM_TRY(frame);
        SPECULUM_TRY(mOnCapture(*frame, exposure));
        return frame;
    }

private:
    calibration::PhotometricRig& mInner;
    OnCapture mOnCapture;
};

// deploy/config/sim-rig-photometric.toml (or another rig file of deploy/config, `rigFile`, with
// its camera's width and height 1024) with a cameraSize^2 camera (the tests' time), and
// without the camera's own vignetting when `cameraVignetting` is false (a real camera's path
// measures no flat field).
inline std::string photometricRigToml(int cameraSize, bool cameraVignetting = true,
                                      const std::string& rigFile = "sim-rig-photometric.toml") {
    std::ifstream in(std::filesystem::path(SPECULUM_SOURCE_DIR) / "deploy/config" / rigFile);
    std::stringstream text;
    text << in.rdbuf();
    std::string s = text.str();
    const auto replace = [&s](const std::string& a, const std::string& b) {
        const auto at = s.find(a);
        SPECULUM_CHECK(at != std::string::npos) << a;
        s.replace(at, a.size(), b);
    };
    replace("width = 1024", "width = " + std::to_string(cameraSize));
    replace("height = 1024", "height = " + std::to_string(cameraSize));
    if (!cameraVignetting) {
        replace("[effects.vignetting]\nstrength = 0.3", "");
    }
    return s;
}

// photometricRigToml(cameraSize) parsed against `wall`: the shipped photometric rig as the tests
// simulate it.
inline calibration::SimRig photometricSimRig(int cameraSize, const WallConfig& wall) {
    auto rig = calibration::parseRig(
        photometricRigToml(cameraSize),
        "sim-rig-photometric.toml (" + std::to_string(cameraSize) + "^2 camera)", wall);
    SPECULUM_CHECK(rig.ok()) << rig.error().message;
    return std::move(rig.value());
}

// The same rig with its camera's mapping (what the simulated captures and measureSeams take).
struct PhotometricSim {
    calibration::SimRig rig;
    calibration::SimMapping mapping;
};
inline PhotometricSim photometricSim(int cameraSize, const WallConfig& wall) {
    calibration::SimRig rig = photometricSimRig(cameraSize, wall);
    calibration::SimMapping mapping = calibration::buildSimMapping(rig);
    return PhotometricSim{std::move(rig), std::move(mapping)};
}

// `frames` shots of a uniformly lit target by the rig's camera (renderFlatFieldCapture at
// `level` of one projector's white, noise frames of their own), averaged, written as a 16-bit
// PNG the way a user would hand speculum-calibrate --camera-flat-field their diffuser shot.
inline Status writeFlatFieldShot(const calibration::SimRig& rig,
                                 const calibration::SimMapping& mapping, double level, int frames,
                                 const std::filesystem::path& file) {
    const size_t n = static_cast<size_t>(mapping.cameraWidth) * mapping.cameraHeight;
    ImageRGBF mean{mapping.cameraWidth, mapping.cameraHeight, std::vector<float>(n * 3, 0.0f)};
    for (int f = 0; f < frames; ++f) {
        const GreyImage shot = calibration::renderFlatFieldCapture(rig, mapping, level, 700000 + f);
        for (size_t i = 0; i < n; ++i) {
            for (int c = 0; c < 3; ++c) {
                mean.pixels[i * 3 + c] += shot.pixels[i] / static_cast<float>(frames);
            }
        }
    }
    return calibration::writeColourCapture(mean, file);
}

} // namespace speculum::test

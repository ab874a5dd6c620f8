// Photometric calibration offline from captured files: every colour frame the simulated rig's
// camera takes during calibratePhotometry is written as a 16-bit PNG of an image sequence with
// its capture manifest (exposures.txt), then the same calibration is run again with the frames
// read back through VideoCaptureSource (OpenCV's image-sequence reader, a real camera's path):
// the corrections must be the in-process ones. And a sequence whose order or manifest does not
// fit the run is refused by name.
#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/photometric.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/wall.h"
#include "photometry_capture.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

using namespace speculum;
using namespace speculum::calibration;

namespace {

constexpr int kScale = 8;

std::string captureName(const std::filesystem::path& dir, size_t i) {
    char name[32];
    std::snprintf(name, sizeof name, "cap_%04zu.png", i);
    return (dir / name).string();
}

// Flats already captured: nothing to show, every frame from the sequence.
class SequenceRig : public PhotometricRig {
public:
    explicit SequenceRig(ColourCameraSource& camera) : mCamera(camera) {}
    Status showFlat(const std::vector<glm::dvec3>&) override { return {}; }
    Expected<ImageRGBF> capture(double exposure) override {
        return mCamera.captureColour(exposure);
    }

private:
    ColourCameraSource& mCamera;
};

} // namespace

TEST(PhotometrySequenceTest, CapturedFilesGiveTheInProcessCorrection) {
    const WallConfig wall = test::domeWall({kScale});
    const auto [rig, mapping] = test::photometricSim(160, wall);
    const std::filesystem::path dir = test::outputDir("PhotometrySequenceTest") / "caps";
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    PhotometricOptions po;
    po.cameraFlatField = mapping.vignetting;

    // In process (the simulated rig itself), recording what its camera took.
    SimulatedPhotometricRig simulated(rig, mapping);
    std::vector<CaptureRecord> records;
    test::RecordingPhotometricRig recording(
        simulated, [&](const ImageRGBF& frame, double exposure) -> Status {
            SPECULUM_TRY(writeColourCapture(frame, captureName(dir, records.size())));
            records.push_back({exposure, true});
            return Status{};
        });
    auto direct = calibratePhotometry(rig.trueProjectors, rig.dome, rig.camera, mapping.domePoints,
                                      recording, po);
    ASSERT_TRUE(direct) << direct.error().message;
    ASSERT_TRUE(writeCaptureManifest(records, dir / kCaptureManifestName));
    std::cout << records.size() << " colour captures\n";

    // Offline, from the files.
    VideoCaptureOptions vc;
    vc.device = (dir / "cap_%04d.png").string();
    auto source = VideoCaptureSource::open(vc);
    ASSERT_TRUE(source) << source.error().message;
    EXPECT_TRUE(source.value()->hasExposureControl());
    SequenceRig sequence(*source.value());
    auto offline = calibratePhotometry(rig.trueProjectors, rig.dome, rig.camera, mapping.domePoints,
                                       sequence, po);
    ASSERT_TRUE(offline) << offline.error().message;

    // The files hold each DN to 1/514 (16 bits on the 0..255 scale). The simulated camera
    // delivers whole DN (an 8-bit sensor), which 16 bits hold exactly: measured, the offline
    // corrections equal the in-process ones (map difference 0). Asserted at 1e-3 (gammas,
    // primaries, response, maps), room for a camera with fractional DN (averaged frames).
    EXPECT_NEAR(offline->cameraGamma, direct->cameraGamma, 1e-3);
    ASSERT_EQ(offline->projectors.size(), direct->projectors.size());
    double mapDiff = 0.0;
    for (size_t k = 0; k < direct->projectors.size(); ++k) {
        for (int c = 0; c < 3; ++c) {
            EXPECT_NEAR(offline->projectors[k].gamma[c], direct->projectors[k].gamma[c], 1e-3);
            for (int r = 0; r < 3; ++r) {
                EXPECT_NEAR(offline->projectors[k].primaries[c][r],
                            direct->projectors[k].primaries[c][r], 1e-3);
            }
        }
        const auto& a = direct->corrections[k];
        const auto& b = offline->corrections[k];
        ASSERT_EQ(a.alpha.size(), b.alpha.size());
        ASSERT_EQ(a.beta.size(), b.beta.size());
        for (size_t i = 0; i < a.alpha.size(); ++i) {
            mapDiff = std::max(mapDiff, double(std::abs(a.alpha[i] - b.alpha[i])));
        }
        for (size_t i = 0; i < a.beta.size(); ++i) {
            mapDiff = std::max(mapDiff, double(std::abs(a.beta[i] - b.beta[i])));
        }
    }
    std::cout << "camera gamma " << direct->cameraGamma << " vs " << offline->cameraGamma
              << ", max alpha/beta difference " << mapDiff << "\n";
    EXPECT_LT(mapDiff, 1e-3);
}

TEST(PhotometrySequenceTest, ManifestsThatDoNotFitTheRunAreRefusedByName) {
    const std::filesystem::path dir = test::outputDir("PhotometrySequenceTest") / "bad";
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    ImageRGBF frame{4, 3, std::vector<float>(36, 100.0f)};
    frame.pixels[0] = 255.0f;
    frame.pixels[4] = 0.5f;
    for (size_t i = 0; i < 2; ++i) {
        ASSERT_TRUE(writeColourCapture(frame, captureName(dir, i)));
    }
    VideoCaptureOptions vc;
    vc.device = (dir / "cap_%04d.png").string();
    // No manifest: grey captures still work, colour ones say what is missing.
    {
        auto source = VideoCaptureSource::open(vc);
        ASSERT_TRUE(source) << source.error().message;
        EXPECT_FALSE(source.value()->hasExposureControl());
        auto colour = source.value()->captureColour(1.0);
        ASSERT_FALSE(colour);
        EXPECT_ERROR_HAS(colour.error().message, "VideoCaptureSource::captureColour");
        EXPECT_ERROR_HAS(colour.error().message, "exposures.txt");
    }
    // A 16-bit BGR file comes back as RGB on the 0..255 scale.
    ASSERT_TRUE(writeCaptureManifest({{1.0, true}, {0.5, true}}, dir / kCaptureManifestName));
    {
        auto source = VideoCaptureSource::open(vc);
        ASSERT_TRUE(source) << source.error().message;
        auto first = source.value()->captureColour(1.0);
        ASSERT_TRUE(first) << first.error().message;
        ASSERT_EQ(first->width, 4);
        EXPECT_FLOAT_EQ(first->pixels[0], 255.0f);
        EXPECT_NEAR(first->pixels[4], 0.5f, 1.0 / 514.0);
        EXPECT_NEAR(first->pixels[5], 100.0f, 1.0 / 514.0);
        // The run asks for exposure 4 where the file was taken at 0.5.
        auto second = source.value()->captureColour(4.0);
        ASSERT_FALSE(second);
        EXPECT_ERROR_HAS(
            second.error().message,
            "capture 1 (colour at exposure 4): " + (dir / kCaptureManifestName).string() +
                " says it was taken colour at exposure 0.5: the sequence was "
                "captured in another order than this run's");
    }
    // A grey capture where the manifest lists a colour one; bad manifests by line.
    {
        auto source = VideoCaptureSource::open(vc);
        ASSERT_TRUE(source);
        auto grey = source.value()->capture();
        ASSERT_FALSE(grey);
        EXPECT_ERROR_HAS(grey.error().message, "says it was taken colour at exposure 1");
    }
    const auto manifest = dir / kCaptureManifestName;
    std::ofstream(manifest) << "# comment\n0 1 colour\n2 1 grey\n";
    EXPECT_ERROR_HAS(readCaptureManifest(manifest).error().message,
                     "exposures.txt:3: index 2, expected 1");
    std::ofstream(manifest) << "0 0 colour\n";
    EXPECT_ERROR_HAS(readCaptureManifest(manifest).error().message,
                     "exposure '0' is not a number > 0");
    std::ofstream(manifest) << "0 1 rgb\n";
    EXPECT_ERROR_HAS(readCaptureManifest(manifest).error().message,
                     "kind 'rgb' is neither grey nor colour");
    auto open = VideoCaptureSource::open(vc);
    ASSERT_FALSE(open);
    EXPECT_ERROR_HAS(open.error().message, "VideoCaptureSource::open: readCaptureManifest");
}

TEST(PhotometrySequenceTest, ANegativeBaseExposureIsRefusedAtOpen) {
    VideoCaptureOptions vc;
    vc.device = "0";
    vc.exposure = -1.0;
    auto bad = VideoCaptureSource::open(vc);
    ASSERT_FALSE(bad);
    EXPECT_ERROR_HAS(bad.error().message, "VideoCaptureSource::open: '0': exposure -1");
}

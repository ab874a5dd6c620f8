// The calibration camera's flat field measured from images of a uniformly lit target (the
// simulated rig's camera taking a diffuser shot: its vignetting, noise, response and 8 bits),
// written and read back as a real camera's file would be: the fitted gain against the rig's
// true fall-off, the photometric calibration with the fitted flat field against the one with
// the true flat field and the one with none, and every bad file refused by name.
#include "speculum/calibration/flat_field.h"

#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/photometric.h"
#include "speculum/calibration/wall_sim.h"
#include "photometry_capture.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iostream>

using namespace speculum;
using namespace speculum::calibration;

namespace {

constexpr int kScale = 8;
constexpr int kCamera = 160;

struct Rig {
    WallConfig wall;
    SimRig rig;
    SimMapping mapping;
    double gamma = 1.0;
};

Rig makeRig() {
    WallConfig wall = test::domeWall({kScale});
    auto [rig, mapping] = test::photometricSim(kCamera, wall);
    SPECULUM_CHECK(rig.effects.vignetting && rig.effects.cameraResponse)
        << "the photometric rig lists camera vignetting and response";
    const double gamma = rig.effects.cameraResponse->gamma;
    return Rig{wall, std::move(rig), std::move(mapping), gamma};
}

std::filesystem::path writeDiffuserShot(const Rig& r, double level, int frames,
                                        const std::string& name) {
    const auto file = test::outputDir("CameraFlatFieldTest") / name;
    SPECULUM_CHECK(test::writeFlatFieldShot(r.rig, r.mapping, level, frames, file).ok()) << file;
    return file;
}

// The rig's true fall-off, normalised as the fit is (1 at the brightest).
std::vector<double> trueFlat(const Rig& r) {
    std::vector<double> t = r.mapping.vignetting;
    const double top = *std::max_element(t.begin(), t.end());
    for (double& v : t) {
        v /= top;
    }
    return t;
}

} // namespace

// Four averaged 8-bit diffuser shots at ~80 % of full scale: the fitted gain follows the rig's
// cos^4 fall-off (strength 0.3: 0.70 at the corners), up to the scale a flat field leaves open,
// within 1 % everywhere and 0.2 % rms (noise 1 DN and 8-bit steps averaged over 2x2 blocks and
// four frames, then smoothed; measured max 0.37 %, rms 0.09 %, the max where the rig's
// fall-off has a kink that the camera's defocus and the smoothing round off).
TEST(CameraFlatFieldTest, TheFittedGainIsTheCamerasFallOff) {
    const Rig r = makeRig();
    const auto file = writeDiffuserShot(r, 0.6, 4, "flat.png");
    auto fit = loadCameraFlatField(file, r.mapping.cameraWidth, r.mapping.cameraHeight, r.gamma);
    ASSERT_TRUE(fit) << fit.error().message;
    const std::vector<double> truth = trueFlat(r);
    // A flat field's scale is arbitrary (the exposure takes it): compared up to the mean ratio.
    double scale = 0.0;
    for (size_t i = 0; i < truth.size(); ++i) {
        scale += fit->gain[i] / truth[i] / static_cast<double>(truth.size());
    }
    double maxErr = 0.0, sq = 0.0;
    for (size_t i = 0; i < truth.size(); ++i) {
        const double e = fit->gain[i] / (scale * truth[i]) - 1.0;
        maxErr = std::max(maxErr, std::abs(e));
        sq += e * e;
    }
    const double rms = std::sqrt(sq / static_cast<double>(truth.size()));
    std::cout << "flat field: |fit / (s truth) - 1| max " << maxErr << ", rms " << rms
              << " (s = " << scale << ")"
              << "; fit rms residual " << fit->rmsResidual << ", min gain " << fit->minGain
              << " (truth " << *std::min_element(truth.begin(), truth.end()) << ")\n";
    EXPECT_LT(maxErr, 0.01);
    EXPECT_LT(rms, 0.002);
    EXPECT_LT(fit->rmsResidual, 0.01);
    EXPECT_NEAR(fit->minGain, *std::min_element(truth.begin(), truth.end()), 0.01);
}

// The colour correction from the fitted flat field is the one from the true flat field (alpha
// and beta maps within 1 %), while with no flat field the camera's fall-off is taken for the
// wall's and the maps move several times as far.
TEST(CameraFlatFieldTest, CalibratingWithTheFittedFlatFieldGivesTheTrueFlatFieldsCorrection) {
    const Rig r = makeRig();
    auto fit = loadCameraFlatField(writeDiffuserShot(r, 0.6, 4, "flat-cal.png"),
                                   r.mapping.cameraWidth, r.mapping.cameraHeight, r.gamma);
    ASSERT_TRUE(fit) << fit.error().message;
    auto calibrate = [&](const std::vector<double>& flat) {
        PhotometricOptions po;
        po.cameraFlatField = flat;
        SimulatedPhotometricRig sim(r.rig, r.mapping);
        auto result = calibratePhotometry(r.rig.trueProjectors, r.rig.dome, r.rig.camera,
                                          r.mapping.domePoints, sim, po);
        SPECULUM_CHECK(result.ok()) << result.error().message;
        return result.value();
    };
    const auto withTrue = calibrate(r.mapping.vignetting);
    const auto withFit = calibrate(fit->gain);
    const auto withNone = calibrate({});
    auto mapDiff = [&](const PhotometricResult& a, const PhotometricResult& b) {
        double d = 0.0;
        for (size_t k = 0; k < a.corrections.size(); ++k) {
            for (size_t i = 0; i < a.corrections[k].alpha.size(); ++i) {
                d = std::max(
                    d, double(std::abs(a.corrections[k].alpha[i] - b.corrections[k].alpha[i])));
            }
        }
        return d;
    };
    const double fitted = mapDiff(withTrue, withFit), none = mapDiff(withTrue, withNone);
    std::cout << "alpha max difference from the true flat field's: fitted " << fitted << ", none "
              << none << "\n"
              << "true flat field:\n"
              << withTrue.summary() << "fitted:\n"
              << withFit.summary() << "none:\n"
              << withNone.summary();
    EXPECT_LT(fitted, 0.01);
    EXPECT_GT(none, 3.0 * fitted);
}

TEST(CameraFlatFieldTest, BadFilesAreRefusedByName) {
    const Rig r = makeRig();
    const int w = r.mapping.cameraWidth, h = r.mapping.cameraHeight;
    const auto dir = test::outputDir("CameraFlatFieldTest");
    auto missing = loadCameraFlatField(dir / "no-such.png", w, h, r.gamma);
    ASSERT_FALSE(missing);
    EXPECT_ERROR_HAS(missing.error().message, "no-such.png': no such file");

    const auto garbage = dir / "garbage.png";
    std::ofstream(garbage) << "not a png";
    auto bad = loadCameraFlatField(garbage, w, h, r.gamma);
    ASSERT_FALSE(bad);
    EXPECT_ERROR_HAS(bad.error().message, "not an image OpenCV can read");

    const auto shot = writeDiffuserShot(r, 0.6, 1, "flat-size.png");
    auto size = loadCameraFlatField(shot, w + 1, h, r.gamma);
    ASSERT_FALSE(size);
    EXPECT_ERROR_HAS(size.error().message, "the camera is 161x160");

    auto saturated =
        loadCameraFlatField(writeDiffuserShot(r, 3.0, 1, "flat-bright.png"), w, h, r.gamma);
    ASSERT_FALSE(saturated);
    EXPECT_ERROR_HAS(saturated.error().message, "saturated: take the target at a shorter exposure");

    auto dark = loadCameraFlatField(writeDiffuserShot(r, 0.0, 1, "flat-dark.png"), w, h, r.gamma);
    ASSERT_FALSE(dark);
    EXPECT_ERROR_HAS(dark.error().message, "too dark");

    GreyImage half{w, h, std::vector<float>(static_cast<size_t>(w) * h, 128.0f)};
    for (int y = 0; y < h; ++y) {
        for (int x = w / 8; x < w; ++x) {
            half.pixels[static_cast<size_t>(y) * w + x] = 0.0f; // the target covers 1/8 of it
        }
    }
    auto partial = fitCameraFlatField({half}, r.gamma);
    ASSERT_FALSE(partial);
    EXPECT_ERROR_HAS(partial.error().message, "the target must fill the view");
}

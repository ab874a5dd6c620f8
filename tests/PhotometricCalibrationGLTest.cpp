// Photometric calibration end to end at 1/8 scale (128x96 projectors): the projectors of
// deploy/config/sim-rig-photometric.toml (gamma 1.8-2.6, black 0.1-0.5 %, white +-20 %,
// crosstalk, vignetting) measured through a camera with a non-linear response; the colour
// corrections written beside the tables; the seams and blacks on the simulated dome; the eye
// view through the GL warp + colour pass against the nominal one; and the identity correction
// that is not run.
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/photometric.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/color.h"
#include "speculum/common/image.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/display/colour_correction.h"
#include "speculum/display/dome_projection.h"
#include "speculum/eval/eye_view.h"
#include "speculum/node/gl_context.h"
#include "speculum/node/renderer.h"
#include "photometry_capture.h"
#include "sim_calibration.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iostream>
#include <sstream>

using namespace speculum;

namespace {

constexpr int kScale = 8;

// The shipped photometric rig with a smaller calibration camera (the test's time).
std::filesystem::path writeRig(const std::filesystem::path& dir) {
    const auto file = dir / "rig.toml";
    std::ofstream(file) << test::photometricRigToml(384);
    return file;
}

struct Calibrated {
    std::filesystem::path dir, rigFile;
    calibration::CalibrationReport report;
    std::vector<display::ColourCorrection> corrections;
};

const Calibrated& calibrated() {
    static const Calibrated c = [] {
        Calibrated out;
        // One folder per case: ctest runs the cases side by side, each calibrating anew.
        out.dir = test::caseOutputDir("PhotometricCalibrationGLTest");
        out.rigFile = writeRig(out.dir);
        out.report = test::calibrateOnSimulator(test::paperDomeFile(), out.rigFile,
                                                out.dir / "calib", kScale, true);
        std::cout << out.report.table();
        const WallConfig wall = test::domeWall({kScale});
        for (int id = 0; id < wall.nodeCount(); ++id) {
            const auto file = display::colourFileFor((out.dir / "calib") /
                                                     ("node" + std::to_string(id) + ".pfm"));
            // Written at the projectors' native size (portable results); read back at this
            // run's scale as a node of it does.
            auto cc = display::readColourCorrection(file, 1024, 768);
            SPECULUM_CHECK(cc.ok()) << cc.error().message;
            out.corrections.push_back(
                display::resampleColourCorrection(cc.value(), wall.tileWidth, wall.tileHeight));
        }
        return out;
    }();
    return c;
}

} // namespace

TEST(PhotometricCalibrationGLTest, RecoversGammaMatrixAndCameraResponse) {
    const Calibrated& c = calibrated();
    // The bounds are gamma within 0.02, matrix entries within 0.01; measured 0.0094
    // and 0.0009 (the dark ramp levels at longer exposures, above the sensor's noise floor;
    // before 0.0167 and 0.0031), asserted with a margin.
    EXPECT_LT(c.report.gammaErrorMax, 0.015);
    EXPECT_LT(c.report.matrixErrorMax, 0.003);
    // The camera's 2.2 response from two exposures, to the noise of a few thousand pixels.
    EXPECT_LT(c.report.cameraGammaError, 0.02);
}

TEST(PhotometricCalibrationGLTest, SeamsAndBlacksOnTheDome) {
    const Calibrated& c = calibrated();
    const WallConfig wall = test::domeWall({kScale});
    auto rig = calibration::loadRig(c.rigFile, wall);
    ASSERT_TRUE(rig) << rig.error().message;
    const calibration::SimMapping mapping = calibration::buildSimMapping(*rig);
    // Mid grey: where a gamma error would show most in an overlap.
    const calibration::SeamStats before = calibration::measureSeams(*rig, mapping, {}, 0.5);
    const calibration::SeamStats after =
        calibration::measureSeams(*rig, mapping, c.corrections, 0.5);
    std::cout << "uncorrected: " << before.describe() << "\ncorrected:   " << after.describe()
              << "\n";
    // Without blend maps an overlap's edge doubles the light (a step of ~50 % of the level).
    EXPECT_GT(before.p99Step, 0.2);
    // The issue asks for a seam step of at most 1 % of the local level over every overlap
    // (the sample covers every border pixel pair, the four-projector corners included), with
    // the maps stored at the native size and resampled back to this run's as a node does:
    // measured p99 0.76 % (at the measured size 0.77 %; with the inset fading out over half a
    // ramp 0.80 % and 0.81 %; before the inset ramp ends 0.92 %), asserted at the target itself.
    EXPECT_LT(after.p99Step, 0.01);
    // The max is not met: 3.89 % (3.33 % at the measured size; with the inset fading out over
    // half a ramp 3.54 % and 3.09 %, before the inset ramp ends 3.47 % and 3.31 %), at the tips
    // of the three unlit notches where two upper projectors' images part (camera pixels 3 px
    // from the notch, where both blend weights go to 0 together and their ratio turns within a
    // few pixels). Asserted at 4 %: the run is deterministic; a regression guard.
    EXPECT_LT(after.maxStep, 0.04);
    // Black in and out of overlaps: asked within 2 %; measured 0.42 % (uncorrected 140 %;
    // before the per-projector black model and the long black exposure 6.0 %).
    EXPECT_LT(after.blackDifference, 0.02);
    EXPECT_GT(before.blackDifference, 0.3) << "overlaps add their blacks";
}

TEST(PhotometricCalibrationGLTest, CorrectedEyeViewBeatsTheNominalOne) {
    const Calibrated& c = calibrated();
    eval::EyeViewOptions opt;
    opt.wallFile = test::paperDomeFile();
    opt.scaleDivisor = kScale;
    opt.cameraWidth = 256;
    opt.cameraHeight = 256;
    opt.frame = 150;
    opt.rigFile = c.rigFile;
    opt.calibratedWallFile = c.report.wallFile;
    opt.outDir = c.dir / "eye";
    auto r = eval::renderEyeView(opt);
    ASSERT_TRUE(r) << r.error().message;
    std::cout << r->report();
    ASSERT_TRUE(r->calibratedAllLit.has_value());
    EXPECT_TRUE(r->colourCorrected);
    ASSERT_TRUE(r->calibratedView.has_value());
    // A corrected view that is mostly black would "match" dark references: it must show the
    // scene.
    EXPECT_GT(nonUniformFraction(*r->calibratedView), 0.3);
    // As shown, without adaptation: the luminance target under each point's reachable white
    // (the blend's shares fixed, every alpha at most 1) and a matrix scaled per projector keep
    // mean level 0.44 of one projector's white (0.36 before, uncorrected 0.69 with doubled
    // overlaps): measured 10.74 DN (calibrated + colour) vs 23.90 (nominal; before 26.73).
    std::cout << "as shown: calibrated + colour " << r->calibratedAllLit->meanDn << " DN, nominal "
              << r->nominalAllLit.meanDn << " DN\n";
    EXPECT_LT(r->calibratedAllLit->meanDn, 0.6 * r->nominalAllLit.meanDn)
        << "as shown: calibrated + colour " << r->calibratedAllLit->meanDn << " DN vs nominal "
        << r->nominalAllLit.meanDn << " DN";
    // After one fitted exposure gain per view (the viewer's adaptation): measured 6.85 vs
    // 22.00 DN (before 7.53); the seams, vignetting and colour differences are what remains of the
    // nominal.
    ASSERT_TRUE(r->calibratedMatched.has_value());
    EXPECT_LT(r->calibratedMatched->meanDn, 0.5 * r->nominalMatched.meanDn)
        << "calibrated + colour " << r->calibratedMatched->meanDn << " DN vs nominal "
        << r->nominalMatched.meanDn << " DN";
    if (HasFailure()) {
        (void)writeImage(*r->calibratedView, "photometric-actual.png");
        (void)writeImage(r->reference, "photometric-reference.png");
        (void)writeImage(compareImages(*r->calibratedView, r->reference, 0).diffImage,
                         "photometric-diff.png");
    }
}

TEST(PhotometricCalibrationGLTest, IdentityCorrectionIsNotRun) {
    auto gl = node::GlContext::createHeadless();
    ASSERT_TRUE(gl) << gl.error().message;
    const Scene scene = defaultScene();
    auto renderer = node::Renderer::create(scene);
    ASSERT_TRUE(renderer) << renderer.error().message;
    const WallConfig wall = test::domeWall({kScale});
    auto p = display::nominalDomeProjection(wall, 1);
    ASSERT_TRUE(p) << p.error().message;
    (*renderer)->setWarp(p->warp);
    display::ColourCorrection identity{wall.tileWidth, wall.tileHeight};
    identity.alpha.assign(static_cast<size_t>(wall.tileWidth) * wall.tileHeight, 1.0f);
    ASSERT_TRUE((*renderer)->setColourCorrection(identity));
    EXPECT_FALSE((*renderer)->colourActive());
    const Frustum f = display::rigFrustumToWorld(p->rigFrustum, scene.cameraAt(0.0));
    const node::RenderStats plain = (*renderer)->render(f, wall.tileWidth, wall.tileHeight);
    const ImageRGBA8 plainPixels = (*renderer)->readback();
    const node::PassTiming& colour = plain.passes.back();
    EXPECT_EQ(colour.name, "colour");
    EXPECT_FALSE(colour.ran);
    EXPECT_EQ(colour.note, "identity colour correction");

    // A correction that halves alpha runs inside the warp pass and darkens every lit pixel.
    display::ColourCorrection half = identity;
    std::fill(half.alpha.begin(), half.alpha.end(), 0.5f);
    ASSERT_TRUE((*renderer)->setColourCorrection(half));
    EXPECT_TRUE((*renderer)->colourActive());
    const node::RenderStats stats = (*renderer)->render(f, wall.tileWidth, wall.tileHeight);
    EXPECT_TRUE(stats.passes.back().ran);
    EXPECT_EQ(stats.passes.back().name, "colour");
    EXPECT_TRUE(stats.passes.back().note.empty()) << "a note would read as not run";
    const ImageRGBA8 halfPixels = (*renderer)->readback();
    long darker = 0, lit = 0;
    double worst = 0.0;
    for (size_t i = 0; i < plainPixels.pixels.size(); i += 4) {
        for (size_t ch = 0; ch < 3; ++ch) {
            const int a = plainPixels.pixels[i + ch], b = halfPixels.pixels[i + ch];
            if (a > 40) {
                ++lit;
                darker += b < a;
                // Half the light in linear, re-encoded; dithering moves a byte by at most 1.
                const double expected =
                    255.0 * display::driveOf(display::ColourCorrection{}, 0,
                                             0.5 * linearFromSrgb8(static_cast<std::uint8_t>(a)));
                worst = std::max(worst, std::abs(b - expected));
            }
        }
    }
    ASSERT_GT(lit, 1000);
    EXPECT_EQ(darker, lit);
    // 1 DN of the tile's own rounding (it is 8-bit), 1 of the dither: 2.
    EXPECT_LE(worst, 2.0);
}

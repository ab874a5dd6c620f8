// The eye's view of the rendered scene on the simulated dome (speculum-eye-view), at 1/8 scale
// (128x96 projectors) with a 256x256 eye camera: tiles rendered and warped by the GL renderer
// as a node does, composited through the simulated rig, against a cube-map reference render of
// the same view from the eye.
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/eye_view.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/color.h"
#include "speculum/common/image.h"
#include "speculum/common/wall.h"
#include "speculum/display/dome_projection.h"
#include "speculum/display/projector_calibration.h"
#include "speculum/display/tile_projection.h"
#include "speculum/eval/eye_view.h"
#include "sim_calibration.h"
#include "eye_view_run.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>

using namespace speculum;

namespace {

constexpr int kScale = 8;
constexpr int kCameraSize = 256;
// Half-way along the default scene's camera path: yaw, pitch and animated objects all differ
// from the rig frame, so the tiles and the reference must both follow the camera pose.
constexpr int kFrame = 150;

eval::EyeViewOptions baseOptions(const std::string& name) {
    eval::EyeViewOptions opt;
    opt.wallFile = test::paperDomeFile();
    opt.scaleDivisor = kScale;
    opt.cameraWidth = kCameraSize;
    opt.cameraHeight = kCameraSize;
    opt.frame = kFrame;
    // Written every run (cheap), so the images can be looked at after a pass too.
    opt.outDir = test::outputDir("EyeViewGLTest-" + name);
    return opt;
}

eval::EyeViewResult run(const eval::EyeViewOptions& opt) {
    return test::runEyeView(opt);
}
void writeFailureImages(const std::string& name, const ImageRGBA8& actual,
                        const eval::EyeViewResult& r) {
    test::writeEyeViewFailureImages(name, actual, r);
}

// The ideal rig's round trip, shared by both tests (it is the yardstick of the second).
const eval::EyeViewResult& idealRoundTrip() {
    static const eval::EyeViewResult result = run(baseOptions("ideal"));
    return result;
}

// The rig `toml` written as `dir`/rig.toml and calibrated on the simulator at kScale.
calibration::CalibrationReport calibrateRig(const std::filesystem::path& dir,
                                            const std::string& toml) {
    std::ofstream(dir / "rig.toml") << toml;
    return test::calibrateOnSimulator(test::paperDomeFile(), dir / "rig.toml", dir / "calib",
                                      kScale, false);
}

} // namespace

TEST(EyeViewGLTest, IdealRigRoundTripReproducesTheReferenceView) {
    const eval::EyeViewResult& r = idealRoundTrip();
    // The eye camera at the eye sees most of the lit front half: the projected front half is
    // a quarter of the sphere around the eye, and a 150-degree camera aimed into it sees
    // mostly dome. 0.3 leaves room for the layout being retuned.
    EXPECT_GT(r.litFraction, 0.3);
    EXPECT_GT(r.singlePixels, r.cameraPixels / 5);
    // Overlaps exist (the layout has ~10 % overlap) and are counted apart.
    EXPECT_GT(r.overlapPixels, 0);
    EXPECT_EQ(r.litPixels, r.singlePixels + r.overlapPixels);
    // Not blank: sky gradient, floor checker, objects (what "not uniform" means in image.h).
    EXPECT_GT(r.referenceNonUniform, 0.3);
    EXPECT_GT(nonUniformFraction(r.nominalView), 0.3);
    // Round trip: ideal projectors, nominal table, GL warp, simulated eye camera. What is left
    // is resampling: the tile render at the projectors' ~0.5-deg pixels (the reference faces
    // at about the same pitch), the warp's bilinear lookup into the tile (in linear light,
    // like the simulator and the reference), the simulator's
    // bilinear spread of each projector pixel over the camera's, and the black outside each
    // projector's image, which darkens its outermost pixel row (the thin rim lines in
    // error-nominal.png; with object silhouettes, where the max sits). Measured 1.21 DN mean, 5 DN
    // p95, frame 150; the bounds leave 2.5x and 2x for the layout being retuned and other Mesa
    // versions.
    constexpr double kRoundTripMeanDn = 3.0;
    constexpr double kRoundTripP95Dn = 10.0;
    EXPECT_LE(r.nominal.p95Dn, kRoundTripP95Dn);
    const bool ok = r.nominal.meanDn <= kRoundTripMeanDn;
    EXPECT_TRUE(ok) << "round trip mean |error| " << r.nominal.meanDn << " DN";
    // With overlaps averaged (the ideal blend) every lit pixel counts; the two projectors of
    // an overlap resample the same scene on different grids, so the average is no worse than
    // either (measured 0.9 DN at 1/4 scale).
    EXPECT_LE(r.nominalBlended.meanDn, kRoundTripMeanDn);
    if (!ok || r.nominalBlended.meanDn > kRoundTripMeanDn) {
        writeFailureImages("eyeview-ideal", r.nominalView, r);
        writeFailureImages("eyeview-ideal-blended", r.nominalBlendedView, r);
    }
}

TEST(EyeViewGLTest, CalibratedTablesUndoAMisalignedRig) {
    const eval::EyeViewResult& ideal = idealRoundTrip();
    auto dir = test::outputDir("EyeViewGLTest-misaligned");
    // Geometric errors only (pose 0.5 deg, 1 cm, lens), as CalibrateTest's noise-free rig.
    const auto calibrated =
        calibrateRig(dir, "[rig]\nseed = 7\n"
                          "[camera]\nwidth = 768\nheight = 768\nfov_deg = 150.0\n"
                          "[effects.pose_error]\nrotation_deg = 0.5\n"
                          "translation_m = 0.01\n"
                          "[effects.lens_distortion]\nk1 = -0.05\nk2 = 0.01\n");

    eval::EyeViewOptions opt = baseOptions("misaligned");
    opt.rigFile = dir / "rig.toml";
    opt.calibratedWallFile = calibrated.wallFile;
    const eval::EyeViewResult r = run(opt);
    ASSERT_TRUE(r.calibrated.has_value());
    ASSERT_TRUE(r.calibratedView.has_value());
    EXPECT_GT(nonUniformFraction(*r.calibratedView), 0.3);
    EXPECT_EQ(r.effects, (std::vector<std::string>{"pose_error", "lens_distortion"}));
    // The misalignment shows: the nominal warp is off by 1-6 projector px (CalibrateTest),
    // which on scene edges (objects, horizon, floor checker) costs several times the round
    // trip's resampling error; the smooth sky hides most of it. Measured 3.32 DN mean / 14 p95
    // against 1.21 / 5 (2.7x); asserted at 1.8x.
    EXPECT_GT(r.nominal.meanDn, 1.8 * ideal.nominal.meanDn)
        << "nominal " << r.nominal.meanDn << " DN vs ideal round trip " << ideal.nominal.meanDn;
    // Calibrated tables are good to ~0.01 px (CalibrateTest), so the view returns to the
    // round trip up to what the true projectors' different pixel grids change in the
    // resampling. Measured 1.26 DN against 1.21; asserted within 25 % + 0.5 DN.
    EXPECT_LT(r.calibrated->meanDn, 1.25 * ideal.nominal.meanDn + 0.5)
        << "calibrated " << r.calibrated->meanDn << " DN vs ideal round trip "
        << ideal.nominal.meanDn;
    EXPECT_LT(r.calibrated->meanDn, 0.6 * r.nominal.meanDn);
    // Blended, the overlaps count too: there the nominal warps of two projectors disagree by
    // up to ~5 px and the average ghosts (objects doubled); calibrated they agree to ~0.01 px.
    // At 1/4 scale (shared rig, seed 1) measured 2.04 -> 1.14 DN.
    ASSERT_TRUE(r.calibratedBlended.has_value());
    EXPECT_GT(r.nominalBlended.meanDn, 1.5 * ideal.nominalBlended.meanDn);
    EXPECT_LT(r.calibratedBlended->meanDn, 1.25 * ideal.nominalBlended.meanDn + 0.5);
    if (HasFailure()) {
        writeFailureImages("eyeview-nominal", r.nominalView, r);
        writeFailureImages("eyeview-calibrated", *r.calibratedView, r);
    }
}

// Eye-view pixels the nominal view lights (max channel above 8 DN: the scene has no content that
// dark) where `view` is black (max channel at most 1 DN): a projector pixel its table leaves
// without content.
long blackInsideLit(const ImageRGBA8& view, const ImageRGBA8& nominal, long& lit) {
    long black = 0;
    lit = 0;
    for (size_t i = 0; i < view.pixels.size(); i += 4) {
        auto peak = [&](const ImageRGBA8& im) {
            return std::max({im.pixels[i], im.pixels[i + 1], im.pixels[i + 2]});
        };
        if (peak(nominal) > 8) {
            ++lit;
            black += peak(view) <= 1;
        }
    }
    return black;
}

// Pose errors of 1 degree and 2 cm push the true projectors' light past the nominal render
// frustum. The node renders (GL, as speculum-node) with the frustum the calibration re-fitted
// and stored beside each table, so nothing the projectors light is black; the same tables
// squeezed into the nominal frusta (what the wall did before) leave black slivers at the rims.
TEST(EyeViewGLTest, RefittedFrustaLeaveNoBlackInsideTheLitDome) {
    auto dir = test::outputDir("EyeViewGLTest-strong");
    const auto calibrated =
        calibrateRig(dir, "[rig]\nseed = 7\n"
                          "[camera]\nwidth = 512\nheight = 512\nfov_deg = 150.0\n"
                          "[effects.pose_error]\nrotation_deg = 1.0\n"
                          "translation_m = 0.02\n");
    const std::filesystem::path calibDir = dir / "calib";

    // The old wall: the tables in the nominal frusta, no render_frustum.
    auto refitted = loadWallConfig(calibrated.wallFile);
    ASSERT_TRUE(refitted) << refitted.error().message;
    std::vector<std::pair<int, display::WarpLut>> squeezed;
    std::vector<std::pair<int, std::optional<RenderFrustum>>> none;
    for (int id = 0; id < refitted->nodeCount(); ++id) {
        auto projection = display::TileProjection::create(*refitted, id, calibDir);
        ASSERT_TRUE(projection) << projection.error().message;
        auto stored = display::tileRigFrustum(*refitted, id);
        auto nominal = display::nominalDomeProjection(*refitted, id);
        ASSERT_TRUE(stored && nominal);
        squeezed.emplace_back(
            id, display::warpInFrustum(*projection->warp(), *stored, nominal->rigFrustum));
        none.emplace_back(id, std::nullopt);
    }
    auto old = calibration::writeCalibratedTables(*refitted, squeezed, {}, dir / "nominal-frusta",
                                                  "", none);
    ASSERT_TRUE(old) << old.error().message;

    eval::EyeViewOptions opt = baseOptions("strong");
    opt.rigFile = dir / "rig.toml";
    opt.calibratedWallFile = calibrated.wallFile;
    const eval::EyeViewResult r = run(opt);
    opt.calibratedWallFile = *old;
    opt.outDir = test::outputDir("EyeViewGLTest-strong-nominal-frusta");
    const eval::EyeViewResult before = run(opt);
    ASSERT_TRUE(r.calibratedView && before.calibratedView);
    long lit = 0, litBefore = 0;
    const long black = blackInsideLit(*r.calibratedView, r.nominalView, lit);
    const long blackBefore = blackInsideLit(*before.calibratedView, before.nominalView, litBefore);
    std::cout << "black inside the lit dome: nominal frusta " << blackBefore << ", re-fitted "
              << black << " of " << lit << " eye pixels\n";
    // Measured 0 re-fitted; a few pixels allowed where a projector's rim meets the dome's.
    EXPECT_LE(black, lit / 1000);
    EXPECT_GT(blackBefore, lit / 1000);
    EXPECT_LE(r.calibrated->meanDn, before.calibrated->meanDn);
    if (HasFailure()) {
        writeFailureImages("eyeview-strong-calibrated", *r.calibratedView, r);
    }
}

TEST(EyeViewGLTest, ErrorsNameTheFunctionAndTheInput) {
    eval::EyeViewOptions opt = baseOptions("errors");
    opt.outDir.clear();
    opt.calibratedWallFile = "/nonexistent/calibrated-wall.toml";
    auto missing = eval::renderEyeView(opt);
    ASSERT_FALSE(missing.ok());
    EXPECT_NE(missing.error().message.find("renderEyeView: "), std::string::npos);
    EXPECT_NE(missing.error().message.find("calibrated-wall.toml"), std::string::npos);
}

TEST(EyeViewTest, ViewerCameraStandsAtTheEyeAndSeesTheFrontHalf) {
    auto wall = loadWallConfig(test::paperDomeFile());
    ASSERT_TRUE(wall.ok()) << wall.error().message;
    const WallConfig w = wall->scaledDown(kScale);
    const calibration::SimRig rig = calibration::idealRig(w, {65, 65, 150.0, 0.0, 40.0});
    EXPECT_EQ(rig.camera.pose().position, w.eye);
    EXPECT_FALSE(rig.effects.poseError.has_value());
    ASSERT_EQ(rig.trueProjectors.size(), rig.nominalProjectors.size());
    const calibration::SimMapping mapping = calibration::buildSimMapping(rig);
    const auto dirs = display::eyeDirections(mapping, w.eye);
    // The centre pixel (32, 32 of 65) is on the optical axis: it looks along the aim, 40 deg
    // above the rim, straight ahead (az 0); 1e-9 is rounding through ray and sphere.
    const glm::dvec3 aim = rig.dome.domeDirection(0.0, 40.0 * M_PI / 180.0);
    const glm::dvec3 centre = dirs[32 * 65 + 32];
    ASSERT_TRUE(std::isfinite(centre.x));
    EXPECT_LT(glm::length(centre - aim), 1e-9);
    // A colour composite of uniform white is the grey simulator's white in every channel.
    std::vector<ImageRGBF> white;
    std::vector<GreyImage> grey;
    for (const ProjectorModel& p : rig.trueProjectors) {
        const int pw = p.intrinsics().width, ph = p.intrinsics().height;
        white.push_back({pw, ph, std::vector<float>(static_cast<size_t>(pw) * ph * 3, 200.0f)});
        grey.push_back({pw, ph, std::vector<float>(static_cast<size_t>(pw) * ph, 200.0f)});
    }
    const ImageRGBF rgb = calibration::renderCameraViewRgb(rig, mapping, white);
    const GreyImage g = calibration::renderCameraView(rig, mapping, grey);
    ASSERT_EQ(rgb.pixels.size(), g.pixels.size() * 3);
    for (size_t i = 0; i < g.pixels.size(); ++i) {
        for (size_t c = 0; c < 3; ++c) {
            ASSERT_EQ(rgb.pixels[i * 3 + c], g.pixels[i]) << "pixel " << i;
        }
    }
    // sRGB round trip is exact for every 8-bit level.
    ImageRGBA8 levels{256, 1, std::vector<std::uint8_t>(256 * 4, 255)};
    for (int i = 0; i < 256; ++i) {
        levels.pixels[static_cast<size_t>(i) * 4] = static_cast<std::uint8_t>(i);
        levels.pixels[static_cast<size_t>(i) * 4 + 1] = static_cast<std::uint8_t>(255 - i);
        levels.pixels[static_cast<size_t>(i) * 4 + 2] = static_cast<std::uint8_t>(i / 2);
    }
    EXPECT_EQ(srgb8ImageFromLinear(linearImageFromSrgb8(levels)).pixels, levels.pixels);
}

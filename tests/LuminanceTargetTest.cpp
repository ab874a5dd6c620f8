// The photometric luminance target's gradient bound (PhotometricOptions::gradientPerM,
// speculum-calibrate --luminance-gradient): uniformity traded against brightness. On the shipped
// photometric dome rig at 1/8 scale (160² camera, the true projector models as the geometry):
// the light the target keeps rises with the bound, and so does the corrected wall's level against
// the simulator's truth, while a loose bound brings the projectors' own non-uniformity back as
// steps; a bound that is not a number in range is refused by name, by the library and by the
// command line.
#include "speculum/calibration/photometric.h"
#include "speculum/calibration/wall_sim.h"
#include "photometry_capture.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <iostream>
#include <limits>

using namespace speculum;
using namespace speculum::calibration;
using namespace std::chrono_literals;

namespace {

constexpr int kScale = 8;
constexpr int kCamera = 160;

const test::PhotometricSim& rig() {
    static const test::PhotometricSim r = test::photometricSim(kCamera, test::domeWall({kScale}));
    return r;
}

Expected<PhotometricResult> calibrateAt(double gradientPerM) {
    const test::PhotometricSim& r = rig();
    PhotometricOptions po;
    po.gradientPerM = gradientPerM;
    po.cameraFlatField = r.mapping.vignetting; // as a real camera's flat field gives
    SimulatedPhotometricRig sim(r.rig, r.mapping);
    return calibratePhotometry(r.rig.trueProjectors, r.rig.dome, r.rig.camera, r.mapping.domePoints,
                               sim, po);
}

} // namespace

TEST(LuminanceTargetTest, ALooserBoundKeepsMoreLightAndGivesUpUniformity) {
    const test::PhotometricSim& r = rig();
    struct Point {
        double bound, kept, level, interiorP99, seamP99;
    };
    std::vector<Point> points;
    for (double g : {0.0, kDefaultLuminanceGradientPerM, 2.0, kMaxLuminanceGradientPerM}) {
        auto result = calibrateAt(g);
        ASSERT_TRUE(result) << result.error().message;
        EXPECT_DOUBLE_EQ(result->gradientPerM, g);
        // The relaxation converges (a handful of sweeps), the flat bound included: there the
        // dimmest level must reach every cell, round the unlit notches.
        EXPECT_TRUE(result->targetConverged) << result->targetSweeps << " sweeps";
        const SeamStats seams = measureSeams(r.rig, r.mapping, result->corrections, 0.5);
        points.push_back(
            {g, result->targetOverReachable, seams.meanLevel, seams.interiorP99, seams.p99Step});
        std::cout << "bound " << g << " /m: kept " << 100.0 * result->targetOverReachable
                  << " % of the reachable white in " << result->targetSweeps
                  << " sweep(s); truth: " << seams.describe() << "\n";
    }
    for (size_t i = 1; i < points.size(); ++i) {
        // The target is the largest function under the reachable white with a relative fall of
        // at most the bound: a looser bound can only keep more.
        EXPECT_GE(points[i].kept, points[i - 1].kept - 1e-12) << "bound " << points[i].bound;
        // The corrected wall on the simulator follows (1e-3: the maps' float rounding).
        EXPECT_GE(points[i].level, points[i - 1].level - 1e-3) << "bound " << points[i].bound;
    }
    // Measured, bound 0 / 0.15 / 2 / 1000 per metre: kept 0.674 / 0.793 / 0.950 / 1.000, mean
    // level 0.379 / 0.445 / 0.531 / 0.558, steps away from borders p99 0.45 / 0.77 / 7.5 / 13.6 %,
    // at borders 0.80 / 1.04 / 8.5 / 14.0 %. The default gives up a fifth of the light; the
    // loosest bound none (1000x per metre constrains nothing on a 3 m dome).
    EXPECT_LT(points[1].kept, 0.85);
    EXPECT_GT(points[3].kept, 0.99);
    EXPECT_GT(points[3].level, 1.2 * points[1].level);
    // The bound is also what keeps the target smooth from one camera pixel to the next: the
    // reachable white itself carries the projectors' vignetting, white spread and the
    // overlaps' headroom (Σ w R / max w doubles mid-overlap), so a loose bound brings back steps
    // that read as seams. From the default on, every looser bound is less uniform. (Below it
    // the steps need not fall further: at the rigs' 1024² camera the flat bound's interior p99
    // is 0.37 % against the default's 0.28 %, its level a sixth lower so the 8-bit drive's
    // steps weigh more; deploy/bench-luminance.sh.)
    for (size_t i = 2; i < points.size(); ++i) {
        EXPECT_GE(points[i].interiorP99, points[i - 1].interiorP99 - 1e-4)
            << "bound " << points[i].bound;
        EXPECT_GE(points[i].seamP99, points[i - 1].seamP99 - 1e-4) << "bound " << points[i].bound;
    }
    EXPECT_LT(points[0].interiorP99, points[3].interiorP99);
    // The seam bound (1 %) at the flat bound; the default is at it with this 160²
    // camera (1.04 %; 0.72-0.76 % at the 384² and 1024² cameras of the other tests and runs);
    // the loose bounds far past it.
    EXPECT_LT(points[0].seamP99, 0.01);
    EXPECT_LT(points[1].seamP99, 0.012);
    EXPECT_GT(points[2].seamP99, 0.03);
}

TEST(LuminanceTargetTest, ABoundThatIsNotANumberInRangeIsRefusedByName) {
    for (double g :
         {-0.1, kMaxLuminanceGradientPerM * 1.01, std::numeric_limits<double>::quiet_NaN(),
          std::numeric_limits<double>::infinity()}) {
        auto result = calibrateAt(g);
        ASSERT_FALSE(result) << "bound " << g;
        EXPECT_ERROR_HAS(result.error().message, "calibratePhotometry: luminance gradient");
        EXPECT_ERROR_HAS(result.error().message, "is not a number in [0, 1000]");
    }
    // The command line refuses it before any work: exit 1 (bad flags), the option named.
    const auto dir = test::outputDir("LuminanceTargetTest");
    for (const char* bad : {"nan", "-1", "1e9", "inf", "bright"}) {
        const auto log = dir / "cli.log";
        const int rc = test::waitFor(
            test::spawn({SPECULUM_CALIBRATE_EXE, "--wall", test::paperDomeFile().string(), "--rig",
                         (test::sourceDir() / "deploy/config/sim-rig-photometric.toml").string(),
                         "--out", (dir / "out").string(), "--luminance-gradient", bad},
                        log),
            30s);
        EXPECT_EQ(rc, 1) << bad << ": " << test::slurp(log);
        EXPECT_ERROR_HAS(test::slurp(log), "--luminance-gradient: not a number");
    }
}

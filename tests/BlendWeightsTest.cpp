// Dome blend (alpha) weights from the projector models: a partition of unity over the lit dome,
// zero where nothing is lit, finite at coverage edges (the 0/0 there), C1 across seams.
#include "speculum/calibration/photometric.h"
#include "speculum/common/dome.h"
#include "speculum/common/projector.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <numbers>

using namespace speculum;

namespace {

struct Dome {
    WallConfig wall = test::domeWall({8});
    DomeModel dome = makeDomeModel(wall);
    std::vector<ProjectorModel> projectors = nominalDomeProjectors(wall, dome);

    glm::dvec3 point(double azDeg, double elDeg) const {
        const double az = azDeg * std::numbers::pi / 180.0, el = elDeg * std::numbers::pi / 180.0;
        const glm::dvec3 dir =
            std::cos(el) * (std::cos(az) * dome.forward + std::sin(az) * dome.right()) +
            std::sin(el) * dome.zenith;
        return dome.center + dome.radius * dir;
    }
};

} // namespace

TEST(BlendWeightsTest, SumToOneWhereLitZeroWhereNotNeverNaN) {
    Dome d;
    long lit = 0, dark = 0;
    for (double el = 0.25; el < 90.0; el += 1.0) {
        for (double az = -179.5; az < 180.0; az += 1.0) {
            const glm::dvec3 x = d.point(az, el);
            const auto w = calibration::blendWeights(d.projectors, d.dome, x);
            double sum = 0.0;
            bool covered = false;
            for (size_t k = 0; k < w.size(); ++k) {
                ASSERT_TRUE(std::isfinite(w[k])) << "az " << az << " el " << el;
                ASSERT_GE(w[k], 0.0);
                ASSERT_LE(w[k], 1.0);
                sum += w[k];
                const auto p = d.projectors[k].project(x);
                covered = covered || (p && d.projectors[k].contains(*p));
            }
            if (covered) {
                ++lit;
                ASSERT_NEAR(sum, 1.0, 1e-4) << "az " << az << " el " << el;
            } else {
                ++dark;
                ASSERT_EQ(sum, 0.0) << "az " << az << " el " << el;
            }
        }
    }
    // The projectors light the front half (and a little beyond); the back stays dark.
    EXPECT_GT(lit, 16000);
    EXPECT_GT(dark, 10000);
}

TEST(BlendWeightsTest, FiniteAndSummingToOneOnCoverageEdges) {
    Dome d;
    // Points on projector 0's and 4's image borders (a millionth of a pixel inside, so that
    // rounding cannot put them outside), where the weights are 0/0: a projector's weight is 0 at
    // its border, and on the wall's outer border no other projector has weight either.
    constexpr double kIn = 1e-6;
    long tried = 0;
    for (int j : {0, 4}) {
        const Intrinsics& in = d.projectors[static_cast<size_t>(j)].intrinsics();
        for (int i = 0; i <= 20; ++i) {
            const double t = i / 20.0;
            for (const glm::dvec2 px :
                 {glm::dvec2(-0.5 + kIn, -0.5 + kIn + t * (in.height - 2 * kIn)),
                  glm::dvec2(in.width - 0.5 - kIn, -0.5 + kIn + t * (in.height - 2 * kIn)),
                  glm::dvec2(-0.5 + kIn + t * (in.width - 2 * kIn), -0.5 + kIn),
                  glm::dvec2(-0.5 + kIn + t * (in.width - 2 * kIn), in.height - 0.5 - kIn)}) {
                const auto x = d.projectors[static_cast<size_t>(j)].screenPoint(d.dome, px);
                if (!x) {
                    continue; // below the rim
                }
                const auto w = calibration::blendWeights(d.projectors, d.dome, *x);
                ++tried;
                double sum = 0.0;
                for (double v : w) {
                    ASSERT_TRUE(std::isfinite(v));
                    sum += v;
                }
                EXPECT_NEAR(sum, 1.0, 1e-4)
                    << "projector " << j << " border pixel " << px.x << "," << px.y;
                // On its own border a projector's weight is 0 unless it is the only one there.
                EXPECT_LE(w[static_cast<size_t>(j)], 1.0);
            }
        }
    }
    EXPECT_GT(tried, 100);
}

TEST(BlendWeightsTest, RampsAreSmoothAcrossSeams) {
    Dome d;
    // Across the seam between projectors 0 and 1 (azimuth -30 deg at elevation 20 deg) and the
    // inner corner where four meet (azimuth -30, elevation 45), in 1 mm steps on the dome.
    for (const double el : {20.0, 45.0}) {
        const double step = 0.001 / d.dome.radius * 180.0 / std::numbers::pi; // degrees per mm
        std::vector<std::vector<double>> ws;
        for (double az = -45.0; az <= -15.0; az += step) {
            ws.push_back(calibration::blendWeights(d.projectors, d.dome, d.point(az, el)));
        }
        double maxSecond = 0.0, maxFirst = 0.0;
        for (size_t i = 2; i < ws.size(); ++i) {
            for (size_t k = 0; k < ws[i].size(); ++k) {
                maxFirst = std::max(maxFirst, std::abs(ws[i][k] - ws[i - 1][k]));
                maxSecond =
                    std::max(maxSecond, std::abs(ws[i][k] - 2.0 * ws[i - 1][k] + ws[i - 2][k]));
            }
        }
        // A C0 ramp (linear, kinked at its ends) over the 0.25 m ramp would jump its slope by
        // 1 mm / 0.25 m = 4e-3 per step; smoothstep's ratio stays orders below that.
        EXPECT_LT(maxSecond, 4e-4) << "elevation " << el;
        // No step: a mm moves a weight by at most ~1 % (a ramp over 0.25 m or more).
        EXPECT_LT(maxFirst, 1e-2) << "elevation " << el;
    }
}

TEST(BlendWeightsTest, AlphaMapIsTheWeightAtEachPixelsDomePoint) {
    Dome d;
    const int j = 1;
    const auto alpha = calibration::alphaMap(d.projectors, d.dome, j);
    const ProjectorModel& p = d.projectors[j];
    const Intrinsics& in = p.intrinsics();
    ASSERT_EQ(alpha.size(), static_cast<size_t>(in.width) * in.height);
    long partial = 0;
    for (int y = 0; y < in.height; y += 7) {
        for (int x = 0; x < in.width; x += 5) {
            const float a = alpha[static_cast<size_t>(y) * in.width + x];
            const auto pt = p.screenPoint(d.dome, glm::dvec2(x, y));
            ASSERT_TRUE(pt.has_value());
            EXPECT_FLOAT_EQ(
                a, static_cast<float>(calibration::blendWeights(d.projectors, d.dome, *pt)[j]));
            partial += a > 0.0f && a < 1.0f;
        }
    }
    // The top-centre projector shares most of its image (the zenith, both side seams).
    EXPECT_GT(partial, 50);
}

TEST(BlendWeightsTest, EdgePixelsLeakLittleLightWhereAnotherImageContinues) {
    Dome d;
    // A projector's image reconstructs bilinearly between its pixel centres and ends at its
    // edge, half a pixel beyond the outermost centres, at half the edge pixel's light: where
    // another image continues beyond that edge, the edge pixel's alpha is a step in the light.
    // The ramp ends at the outermost centres for that reason; near the tips of the unlit
    // notches (where two images part) that inset fades out so that both weights cannot vanish
    // together, and where it fades out over half a ramp (0.125 m) the edge pixels 2-4 px from a
    // tip kept up to 0.17 of their share: seam steps of 6 % with a camera fine enough to see
    // them (1024^2 at this scale), seam p99 1.12 %. Counted: edge pixels whose edge another
    // image continues past by at least one of its own pixels (not the tip itself, where
    // neither can take the light alone), and those whose alpha is above kLeak (a step of 1 %).
    constexpr double kLeak = 0.02;
    double worst = 0.0;
    long edges = 0, leaking = 0;
    for (size_t k = 0; k < d.projectors.size(); ++k) {
        const auto alpha = calibration::alphaMap(d.projectors, d.dome, static_cast<int>(k));
        const Intrinsics& in = d.projectors[k].intrinsics();
        for (int y = 0; y < in.height; ++y) {
            for (int x = 0; x < in.width; ++x) {
                glm::dvec2 out(0.0);
                if (x == 0 || x == in.width - 1) {
                    out.x = x == 0 ? -1.0 : 1.0;
                } else if (y == 0 || y == in.height - 1) {
                    out.y = y == 0 ? -1.0 : 1.0;
                } else {
                    continue;
                }
                // Half a pixel beyond the edge: whoever lights the screen there.
                const auto beyond =
                    d.projectors[k].screenPoint(d.dome, glm::dvec2(x, y) + out * 1.0);
                if (!beyond) {
                    continue;
                }
                bool continued = false;
                for (size_t j = 0; j < d.projectors.size() && !continued; ++j) {
                    if (j == k) {
                        continue;
                    }
                    const auto pj = d.projectors[j].project(*beyond);
                    if (!pj) {
                        continue;
                    }
                    const Intrinsics& ij = d.projectors[j].intrinsics();
                    const double inside = std::min({pj->x + 0.5, ij.width - 0.5 - pj->x,
                                                    pj->y + 0.5, ij.height - 0.5 - pj->y});
                    continued = inside >= 1.0;
                }
                if (continued) {
                    ++edges;
                    leaking += alpha[static_cast<size_t>(y) * in.width + x] > kLeak;
                    worst = std::max(
                        worst, static_cast<double>(alpha[static_cast<size_t>(y) * in.width + x]));
                }
            }
        }
    }
    std::cout << edges << " edge pixels continued by another image, largest alpha " << worst << ", "
              << leaking << " above " << kLeak << "\n";
    EXPECT_GT(edges, 200);
    // Measured with the nominal projectors: largest 0.130, 6 above 0.02 (with the fade over
    // half a ramp 0.166 and 10). Asserted between the two.
    EXPECT_LT(worst, 0.15);
    EXPECT_LE(leaking, 8);
}

// The nominal dome layout (nominalDomeProjector): every point of the front half of the dome is
// lit, every seam between neighbouring cells overlaps at least by the configured ~10 %, and the
// extra coverage a pinhole layout cannot avoid on a sphere is measured, not assumed.
#include "speculum/common/dome.h"
#include "speculum/common/projector.h"

#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

using namespace speculum;

namespace {
constexpr double kPi = std::numbers::pi;

bool lights(const ProjectorModel& p, const glm::dvec3& point) {
    auto px = p.project(point);
    return px && p.contains(*px);
}

// Fraction of `steps` points (dome coordinates from `at(s)`, s in (0, 1)) lit by both a and b.
template <typename At>
double litByBoth(const ProjectorModel& a, const ProjectorModel& b, const DomeModel& dome, At at,
                 int steps) {
    int both = 0;
    for (int k = 0; k < steps; ++k) {
        const glm::dvec3 p = dome.pointAt(at((k + 0.5) / steps));
        both += lights(a, p) && lights(b, p);
    }
    return static_cast<double>(both) / steps;
}

int coverage(const std::vector<ProjectorModel>& projectors, const glm::dvec3& point) {
    int count = 0;
    for (const ProjectorModel& p : projectors) {
        count += lights(p, point);
    }
    return count;
}
} // namespace

TEST(DomeLayoutTest, FrontHalfIsLitEverywhereAndOverlapIsMeasured) {
    const WallConfig wall = test::domeWall({.scaleDivisor = 1, .fromShippedFile = true});
    const DomeModel dome = makeDomeModel(wall);
    std::vector<ProjectorModel> projectors;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        projectors.push_back(nominalDomeProjector(wall, dome, id));
    }
    // Equal-area samples: sin(elevation) uniform, azimuth on a golden-ratio sequence.
    constexpr int kSamples = 100000;
    long lit = 0;
    long multiple = 0;
    for (int i = 0; i < kSamples; ++i) {
        const double elevation = std::asin((i + 0.5) / kSamples);
        const double azimuth = -0.5 * kPi + kPi * std::fmod(i * 0.6180339887498949, 1.0);
        const int c = coverage(projectors, dome.pointAt({azimuth, elevation}));
        lit += c > 0;
        multiple += c > 1;
    }
    const double multiFraction = static_cast<double>(multiple) / kSamples;
    std::printf("front half-dome: %.4f lit, %.4f lit by two or more projectors\n",
                static_cast<double>(lit) / kSamples, multiFraction);
    EXPECT_EQ(lit, kSamples) << "part of the front half-dome is dark";
    // A 3x2 planar wall with these overlaps has 11.9 % of its area in overlaps; on the dome the
    // top row's three cells meet at the zenith and a pinhole image (bounded by great circles)
    // must bound each wedge, so 45.8 % is measured (the layout before it was fitted per cell:
    // 49.8 %). The bound catches a layout that gets worse.
    EXPECT_LT(multiFraction, 0.47);
}

TEST(DomeLayoutTest, EverySeamOverlapsByAtLeastTheConfiguredFraction) {
    const WallConfig wall = test::domeWall({.scaleDivisor = 1, .fromShippedFile = true});
    const DomeModel dome = makeDomeModel(wall);
    const double cellAz = kPi / wall.columns;
    const double cellEl = 0.5 * kPi / wall.rows;
    // The configured overlap as a fraction of the cell pitch (102 / 922 = 11 %).
    const double wantAz = static_cast<double>(wall.overlapX) / (wall.tileWidth - wall.overlapX);
    const double wantEl = static_cast<double>(wall.overlapY) / (wall.tileHeight - wall.overlapY);
    constexpr int kSteps = 2000;
    // Vertical seams (between columns), sampled along several parallels of each row.
    for (int row = 0; row < wall.rows; ++row) {
        for (int column = 0; column + 1 < wall.columns; ++column) {
            const int a = row * wall.columns + column;
            ProjectorModel left = nominalDomeProjector(wall, dome, a);
            ProjectorModel right = nominalDomeProjector(wall, dome, a + 1);
            const double seam = -0.5 * kPi + (column + 1) * cellAz;
            for (double t : {0.2, 0.5, 0.8}) {
                const double elevation = 0.5 * kPi - (row + 1 - t) * cellEl;
                const double fraction = litByBoth(
                    left, right, dome,
                    [&](double s) {
                        return DomeCoord{seam + cellAz * (s - 0.5), elevation};
                    },
                    kSteps);
                EXPECT_GE(fraction, 0.999 * wantAz)
                    << "tiles " << a << "|" << a + 1 << " at elevation " << elevation * 180.0 / kPi
                    << " deg";
            }
        }
    }
    // Horizontal seams (between rows), along several meridians of each column.
    for (int column = 0; column < wall.columns; ++column) {
        ProjectorModel top = nominalDomeProjector(wall, dome, column);
        ProjectorModel bottom = nominalDomeProjector(wall, dome, wall.columns + column);
        const double seam = 0.5 * kPi - cellEl;
        for (double t : {0.2, 0.5, 0.8}) {
            const double azimuth = -0.5 * kPi + (column + t) * cellAz;
            const double fraction = litByBoth(
                top, bottom, dome,
                [&](double s) {
                    return DomeCoord{azimuth, seam + cellEl * (s - 0.5)};
                },
                kSteps);
            EXPECT_GE(fraction, 0.999 * wantEl)
                << "column " << column << " at azimuth " << azimuth * 180.0 / kPi << " deg";
        }
    }
}

TEST(DomeLayoutTest, CentredImagesWithNoLensShift) {
    const WallConfig wall = test::domeWall({.scaleDivisor = 1, .fromShippedFile = true});
    const DomeModel dome = makeDomeModel(wall);
    for (int id = 0; id < wall.nodeCount(); ++id) {
        ProjectorModel p = nominalDomeProjector(wall, dome, id);
        EXPECT_DOUBLE_EQ(p.intrinsics().cx, 0.5 * (wall.tileWidth - 1));
        EXPECT_DOUBLE_EQ(p.intrinsics().cy, 0.5 * (wall.tileHeight - 1));
        EXPECT_TRUE(std::isfinite(p.intrinsics().fx) && p.intrinsics().fx > 0.0);
        // The cell's centre direction is imaged (the cell is inside the picture).
        const int column = id % wall.columns;
        const int row = id / wall.columns;
        const DomeCoord centre{-0.5 * kPi + (column + 0.5) * kPi / wall.columns,
                               0.5 * kPi - (row + 0.5) * 0.5 * kPi / wall.rows};
        auto px = p.project(dome.pointAt(centre));
        ASSERT_TRUE(px.has_value()) << id;
        EXPECT_TRUE(p.contains(*px)) << id;
    }
}

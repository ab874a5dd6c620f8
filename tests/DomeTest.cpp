// Dome geometry: ray exits on the sphere to rounding (also from near the surface and grazing),
// dome coordinates finite and exact at the zenith and the rim, slerp at its degenerate inputs,
// and per-projector frusta that bound their patches at the zenith and at the rim.
//
// Tolerances:
//  - kSphereRelTol 1e-12: a hit is a dozen double operations on values of order R; each costs
//    ~1.1e-16 relative, so 1e-12 is four orders of margin and still catches float (1e-7).
//  - kExitDistanceRelTol 1e-12: the distance to the exit from 1e-9 R inside the surface. The
//    textbook root -b + sqrt(b^2 - c) cancels there and errs by ~eps R / t = 1e-7 relative; the
//    stable form is exact to a few eps.
//  - kDirTol 1e-12: direction round trips through dome coordinates are sin/cos/atan2 of order-1
//    values (few eps); the brief's bound.
//  - kAngleTol 1e-12 rad: angles recovered with atan2, accurate to a few eps everywhere.
//  - kNdcTol 1e-9: the frustum tests' NDC bound (FrustumTest uses the same): a pixel of a
//    1024-pixel tile is 2e-3 in NDC.

#include "speculum/common/check.h"
#include "speculum/common/dome.h"
#include "speculum/common/wall.h"

#include <gtest/gtest.h>

#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

namespace speculum {
namespace {

constexpr double kSphereRelTol = 1e-12;
constexpr double kExitDistanceRelTol = 1e-12;
constexpr double kDirTol = 1e-12;
constexpr double kAngleTol = 1e-12;
constexpr double kNdcTol = 1e-9;
constexpr double kPi = std::numbers::pi;

// A dome with a tilted, not-quite-orthogonal frame and an off-origin centre, so no test passes
// only because the frame is the identity.
DomeModel tiltedDome() {
    DomeScreen s;
    s.center = {0.3, -0.2, 1.5};
    s.radius = 2.5;
    s.zenith = {0.1, 1.0, 0.05};
    s.forward = {0.0, 0.2, -1.0};
    return makeDomeModel(s);
}

double angleBetween(const glm::dvec3& a, const glm::dvec3& b) {
    return std::atan2(glm::length(glm::cross(a, b)), glm::dot(a, b));
}

glm::dvec3 randomUnit(std::mt19937_64& rng) {
    std::normal_distribution<double> n(0.0, 1.0);
    return glm::normalize(glm::dvec3(n(rng), n(rng), n(rng)));
}

TEST(DomeTest, ModelFrameIsOrthonormal) {
    const DomeModel d = tiltedDome();
    EXPECT_NEAR(glm::length(d.zenith), 1.0, 1e-15); // normalize: one rounding
    EXPECT_NEAR(glm::length(d.forward), 1.0, 1e-15);
    EXPECT_NEAR(glm::dot(d.zenith, d.forward), 0.0, 1e-15); // Gram-Schmidt twice
    EXPECT_NEAR(glm::length(d.right()), 1.0, 1e-15);
    // forward keeps its horizontal part: it is still mostly -Z.
    EXPECT_LT(d.forward.z, -0.9);

    DomeScreen bad;
    bad.radius = 0.0;
    EXPECT_THROW(makeDomeModel(bad), ContractViolation);
    bad = DomeScreen{};
    bad.forward = bad.zenith * -3.0;
    EXPECT_THROW(makeDomeModel(bad), ContractViolation);
    bad = DomeScreen{};
    bad.zenith = glm::dvec3(0.0);
    EXPECT_THROW(makeDomeModel(bad), ContractViolation);
}

TEST(DomeTest, IntersectionsLandOnTheSphere) {
    const DomeModel d = tiltedDome();
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    // How far inside the surface the origin is, relative to R: deep, ordinary, near, nearly on.
    const double depths[] = {1.0, 0.5, 1e-3, 1e-9, 1e-14, 0.0};
    int checked = 0;
    for (double depth : depths) {
        for (int i = 0; i < 200; ++i) {
            const glm::dvec3 radial = randomUnit(rng);
            const glm::dvec3 origin = d.center + radial * (d.radius * (1.0 - depth));
            glm::dvec3 dir = randomUnit(rng);
            if (i % 4 == 0) {
                // Grazing: (almost) tangent to the sphere at the origin, slightly inwards.
                dir = glm::normalize(glm::cross(radial, dir)) - radial * (1e-6 * u(rng));
            }
            const std::optional<glm::dvec3> hit = d.intersectFromInside(origin, dir * 3.7);
            if (depth == 0.0 && glm::dot(dir, radial) > 0.0) {
                // On the surface, heading out: the exit is the origin itself, or nothing.
                if (hit) {
                    EXPECT_LT(glm::length(*hit - origin), kSphereRelTol * d.radius);
                }
                continue;
            }
            ASSERT_TRUE(hit.has_value()) << "depth " << depth << " i " << i;
            const double rel = std::abs(glm::length(*hit - d.center) - d.radius) / d.radius;
            EXPECT_LT(rel, kSphereRelTol) << "depth " << depth << " i " << i;
            // On the ray, in front of the origin.
            const glm::dvec3 along = *hit - origin;
            EXPECT_GE(glm::dot(along, dir), 0.0);
            EXPECT_LT(glm::length(glm::cross(along, dir)), kSphereRelTol * d.radius);
            ++checked;
        }
    }
    EXPECT_GT(checked, 1000);
}

TEST(DomeTest, ShortExitIsAccurateNotJustOnTheSphere) {
    // Centre at the origin so the origin and the exact exit distance are representable.
    DomeScreen s;
    s.radius = 2.0;
    const DomeModel d = makeDomeModel(s);
    for (double delta : {1e-3, 1e-6, 1e-9, 1e-12}) {
        const glm::dvec3 origin(0.0, 0.0, d.radius - delta);
        const double expected = d.radius - origin.z; // exact (Sterbenz)
        const std::optional<glm::dvec3> hit = d.intersectFromInside(origin, {0.0, 0.0, 1.0});
        ASSERT_TRUE(hit.has_value());
        EXPECT_LT(std::abs((hit->z - origin.z) - expected) / expected, kExitDistanceRelTol)
            << "delta " << delta;
    }
    // From the centre every exit is at exactly R.
    const std::optional<glm::dvec3> hit = d.intersectFromInside(d.center, {1.0, 2.0, -2.0});
    ASSERT_TRUE(hit.has_value());
    EXPECT_NEAR(glm::length(*hit), d.radius, kSphereRelTol * d.radius);
    // Inward from the surface: the far side.
    const std::optional<glm::dvec3> far = d.intersectFromInside({0.0, 0.0, 2.0}, {0.0, 0.0, -1.0});
    ASSERT_TRUE(far.has_value());
    EXPECT_NEAR(far->z, -2.0, kSphereRelTol * d.radius);
}

TEST(DomeTest, IntersectionContracts) {
    const DomeModel d = tiltedDome();
    EXPECT_THROW((void)d.intersectFromInside(d.center + glm::dvec3(0.0, 0.0, 2.6), {0, 0, 1}),
                 ContractViolation);
    EXPECT_THROW((void)d.intersectFromInside(d.center, glm::dvec3(0.0)), ContractViolation);
}

TEST(DomeTest, OnScreenIsTheUpperHemisphere) {
    const DomeModel d = tiltedDome();
    EXPECT_TRUE(d.onScreen(d.pointAt({0.3, 0.0})));                // on the rim
    EXPECT_TRUE(d.onScreen(d.pointAt({-2.0, glm::radians(0.1)}))); // just above it
    EXPECT_TRUE(d.onScreen(d.pointAt({0.0, kPi / 2.0})));          // zenith
    EXPECT_FALSE(d.onScreen(d.pointAt({1.0, -1e-6})));             // 2.5 um below the rim
    EXPECT_FALSE(d.onScreen(d.pointAt({1.0, -kPi / 4.0})));
    // Looking down from the centre leaves below the rim: no screen hit.
    EXPECT_FALSE(d.intersectScreen(d.center, -d.zenith + 0.3 * d.forward).has_value());
    const std::optional<glm::dvec3> up = d.intersectScreen(d.center, d.zenith + d.forward);
    ASSERT_TRUE(up.has_value());
    EXPECT_NEAR(d.toDomeCoord(*up - d.center).elevation, kPi / 4.0, kAngleTol);
}

TEST(DomeTest, CoordinateRoundTrips) {
    const DomeModel d = tiltedDome();
    for (int ia = -17; ia <= 18; ++ia) {
        const double az = ia * kPi / 18.0;
        for (int ie = -8; ie <= 8; ++ie) {
            const double el = ie * kPi / 18.0 * (ie == 9 ? 1.0 : 0.999);
            const glm::dvec3 dir = d.domeDirection(az, el);
            EXPECT_NEAR(glm::length(dir), 1.0, kDirTol);
            const DomeCoord c = d.toDomeCoord(dir * 2.0);
            EXPECT_NEAR(c.elevation, el, kAngleTol) << az << " " << el;
            EXPECT_NEAR(c.azimuth, az, kAngleTol) << az << " " << el;
            EXPECT_LT(glm::length(d.domeDirection(c) - dir), kDirTol);
        }
    }
    // The range is (-pi, pi]: -pi comes back as +pi.
    EXPECT_DOUBLE_EQ(d.toDomeCoord(d.domeDirection(-kPi, 0.2)).azimuth, kPi);
    // Azimuth from forward towards right.
    EXPECT_LT(glm::length(d.domeDirection(0.0, 0.0) - d.forward), kDirTol);
    EXPECT_LT(glm::length(d.domeDirection(kPi / 2.0, 0.0) - d.right()), kDirTol);
}

TEST(DomeTest, ZenithAndRimAreFiniteAndAccurate) {
    const DomeModel d = tiltedDome();
    // Exactly the zenith: azimuth is defined as 0, elevation exactly 90 deg.
    const DomeCoord pole = d.toDomeCoord(d.zenith * 3.0);
    EXPECT_EQ(pole.azimuth, 0.0);
    EXPECT_DOUBLE_EQ(pole.elevation, kPi / 2.0);
    // The exact frame vector, not one rebuilt from angles: its horizontal part is exactly 0 only
    // for an axis-aligned zenith, so check that one too.
    const DomeModel axis = makeDomeModel(DomeScreen{});
    const DomeCoord axisPole = axis.toDomeCoord({0.0, 1.0, 0.0});
    EXPECT_EQ(axisPole.azimuth, 0.0);
    EXPECT_EQ(axisPole.elevation, kPi / 2.0);
    EXPECT_EQ(axis.toDomeCoord({0.0, -1.0, 0.0}).azimuth, 0.0);

    const double elevationsDeg[] = {90.0, 89.9, 89.999999, 0.1, 0.0};
    for (double elDeg : elevationsDeg) {
        for (double az : {0.0, 1.0, -2.5, kPi}) {
            const double el = glm::radians(elDeg);
            const glm::dvec3 dir = d.domeDirection(az, el);
            const DomeCoord c = d.toDomeCoord(dir);
            ASSERT_TRUE(std::isfinite(c.azimuth) && std::isfinite(c.elevation))
                << elDeg << " " << az;
            EXPECT_NEAR(c.elevation, el, kAngleTol) << elDeg << " " << az;
            EXPECT_LT(glm::length(d.domeDirection(c) - dir), kDirTol) << elDeg << " " << az;
            if (elDeg == 90.0) {
                EXPECT_LT(glm::length(dir - d.zenith), kDirTol);
            } else {
                // Off the pole the azimuth comes back, but it is the angle of a horizontal part
                // of length cos(el) whose rounding is ~1e-16 absolute: error ~1e-16 / cos(el)
                // (6e-9 rad at 89.999999 deg). That is the singularity itself; the direction
                // above stays within kDirTol.
                const double azTol = kAngleTol + 1e-15 / std::cos(el);
                EXPECT_NEAR(std::remainder(c.azimuth - az, 2.0 * kPi), 0.0, azTol);
            }
        }
    }
}

TEST(DomeTest, SlerpAtDegenerateInputs) {
    const glm::dvec3 x(1.0, 0.0, 0.0);
    const glm::dvec3 y(0.0, 1.0, 0.0);
    // Identical inputs: the input, for every t (no 0/0).
    for (double t : {0.0, 0.3, 1.0, 2.0}) {
        const glm::dvec3 r = slerpDirection(x * 5.0, x * 5.0, t);
        EXPECT_LT(glm::length(r - x), kDirTol);
    }
    // Nearly identical: still on the arc.
    const glm::dvec3 near1 = glm::normalize(glm::dvec3(1.0, 1e-9, 0.0));
    EXPECT_NEAR(angleBetween(slerpDirection(x, near1, 0.5), x), 0.5e-9, 1e-20);
    // Orthogonal: the midpoint is the bisector, endpoints exact.
    EXPECT_LT(glm::length(slerpDirection(x, y, 0.5) - glm::normalize(x + y)), kDirTol);
    EXPECT_LT(glm::length(slerpDirection(x, y, 0.0) - x), kDirTol);
    EXPECT_LT(glm::length(slerpDirection(x, y, 1.0) - y), kDirTol);

    // Antipodal-ish: b is -x turned 1e-6 rad about z; the arc lies in the xy plane.
    const double eps = 1e-6;
    const glm::dvec3 b(-std::cos(eps), -std::sin(eps), 0.0);
    const double omega = kPi - eps;
    for (double t : {0.0, 0.25, 0.5, 0.75, 1.0}) {
        const glm::dvec3 r = slerpDirection(x, b, t);
        EXPECT_NEAR(glm::length(r), 1.0, kDirTol);
        EXPECT_NEAR(angleBetween(x, r), t * omega, kAngleTol) << t;
        EXPECT_NEAR(angleBetween(r, b), (1.0 - t) * omega, kAngleTol) << t;
        EXPECT_NEAR(r.z, 0.0, kDirTol);
    }
    // Exactly antipodal: some great circle, deterministically, with unit results.
    const glm::dvec3 h1 = slerpDirection(x, -x, 0.5);
    const glm::dvec3 h2 = slerpDirection(x, -x, 0.5);
    EXPECT_EQ(h1, h2);
    EXPECT_NEAR(glm::length(h1), 1.0, kDirTol);
    EXPECT_NEAR(angleBetween(x, h1), kPi / 2.0, kAngleTol);
    EXPECT_LT(glm::length(slerpDirection(x, -x, 1.0) + x), kDirTol);

    // Why slerp and not angles: across the zenith, halfway between azimuth 0 and 180 at 80 deg
    // elevation is the zenith; averaging angles would give 80 deg at azimuth 90 (20 deg off).
    const DomeModel d = tiltedDome();
    const glm::dvec3 mid = slerpDirection(d.domeDirection(0.0, glm::radians(80.0)),
                                          d.domeDirection(kPi, glm::radians(80.0)), 0.5);
    EXPECT_LT(glm::length(mid - d.zenith), kDirTol);
}

// Every point inside NDC [-1, 1]^3 and the patch touching all four sides (the frustum is tight).
void expectBounds(const Frustum& f, const std::vector<glm::dvec3>& points) {
    double xMin = 2.0, xMax = -2.0, yMin = 2.0, yMax = -2.0;
    for (const glm::dvec3& p : points) {
        const glm::dvec4 clip = f.projection * f.view * glm::dvec4(p, 1.0);
        ASSERT_GT(clip.w, 0.0);
        const glm::dvec3 ndc = glm::dvec3(clip) / clip.w;
        EXPECT_LE(std::abs(ndc.x), 1.0 + kNdcTol);
        EXPECT_LE(std::abs(ndc.y), 1.0 + kNdcTol);
        EXPECT_LE(std::abs(ndc.z), 1.0 + kNdcTol);
        xMin = std::min(xMin, ndc.x);
        xMax = std::max(xMax, ndc.x);
        yMin = std::min(yMin, ndc.y);
        yMax = std::max(yMax, ndc.y);
    }
    EXPECT_NEAR(xMin, -1.0, kNdcTol);
    EXPECT_NEAR(xMax, 1.0, kNdcTol);
    EXPECT_NEAR(yMin, -1.0, kNdcTol);
    EXPECT_NEAR(yMax, 1.0, kNdcTol);
}

std::vector<glm::dvec3> patch(const DomeModel& d, double az0, double az1, double el0, double el1,
                              int n) {
    std::vector<glm::dvec3> points;
    for (int i = 0; i <= n; ++i) {
        for (int j = 0; j <= n; ++j) {
            const double az = az0 + (az1 - az0) * i / n;
            const double el = el0 + (el1 - el0) * j / n;
            points.push_back(d.pointAt({az, el}));
        }
    }
    return points;
}

TEST(DomeTest, TileFrustumBoundsPatchAtTheZenith) {
    WallConfig wall = planarWall();
    wall.screenType = ScreenType::Dome;
    const DomeModel d = tiltedDome();
    // A cap around the pole, the pole itself included (elevation exactly 90 deg), seen from an
    // eye off the centre.
    const std::vector<glm::dvec3> cap = patch(d, -kPi, kPi, glm::radians(70.0), kPi / 2.0, 24);
    for (const glm::dvec3& eye : {d.center, d.center + glm::dvec3(0.2, -0.4, 0.3)}) {
        const Frustum f = domeTileFrustum(wall, d, cap, eye);
        expectBounds(f, cap);
    }
    // A patch next to the pole, on one side of it.
    const std::vector<glm::dvec3> side = patch(d, 0.5, 1.5, glm::radians(60.0), kPi / 2.0, 16);
    expectBounds(domeTileFrustum(wall, d, side, d.center), side);
}

TEST(DomeTest, TileFrustumBoundsPatchAtTheRim) {
    WallConfig wall = planarWall();
    wall.screenType = ScreenType::Dome;
    const DomeModel d = tiltedDome();
    // The paper's bottom-row cells: 60 deg of azimuth from the rim (elevation exactly 0) up.
    for (int column = 0; column < 3; ++column) {
        const double az0 = -kPi / 2.0 + column * kPi / 3.0;
        const std::vector<glm::dvec3> cell =
            patch(d, az0 - 0.1, az0 + kPi / 3.0 + 0.1, 0.0, glm::radians(50.0), 20);
        expectBounds(domeTileFrustum(wall, d, cell, d.center + glm::dvec3(0.0, -0.2, 0.1)), cell);
    }
    // A thin rim band: very asymmetric extents.
    const std::vector<glm::dvec3> band = patch(d, -0.3, 0.9, 0.0, glm::radians(0.1), 12);
    expectBounds(domeTileFrustum(wall, d, band, d.center), band);
}

TEST(DomeTest, TileFrustumContracts) {
    WallConfig wall = planarWall();
    const DomeModel d = tiltedDome();
    EXPECT_THROW(domeTileFrustum(wall, d, {}, d.center), ContractViolation);
    // Front and back of the rim: the mean is the zenith-ish, both rim points at 90 deg from it.
    const std::vector<glm::dvec3> opposite = {d.pointAt({0.0, 0.0}), d.pointAt({kPi, 0.0}),
                                              d.pointAt({kPi / 2.0, 0.0}),
                                              d.pointAt({-kPi / 2.0, 0.0})};
    EXPECT_THROW(domeTileFrustum(wall, d, opposite, d.center), ContractViolation);
    // A single line of sight has no extent.
    const glm::dvec3 p = d.pointAt({0.2, 0.3});
    EXPECT_THROW(domeTileFrustum(wall, d, {p, p}, d.center), ContractViolation);
}

} // namespace
} // namespace speculum

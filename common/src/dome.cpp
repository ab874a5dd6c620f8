// Dome geometry. The awkward places are where the textbook formulas lose digits: the ray exit
// near the surface (cancellation in -b + sqrt(b^2 - c)), azimuth at the zenith (undefined) and
// elevation near it (asin is ill-conditioned at 1, atan2 is not), and slerp near identical or
// antipodal inputs (sin(omega) -> 0).

#include "speculum/common/dome.h"

#include "speculum/common/check.h"

#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace speculum {

namespace {

// Frame vectors shorter than this cannot be normalised meaningfully; same limit as the wall
// config parser (kMinVectorLength), so anything the parser accepts passes here.
constexpr double kMinVectorLength = 1e-9;
// zenith and forward closer to parallel than this (sine of the angle) give no azimuth origin;
// the parser's kMinCrossLength.
constexpr double kMinFrameCross = 1e-6;
// An origin this far outside the sphere (relative to the radius) still counts as "on it": a
// point computed on the sphere carries a few 1e-16 relative error, a real outside point is
// millimetres out (1e-3 relative).
constexpr double kSurfaceTolerance = 1e-12;
// Points this far (relative to the radius) below the rim plane still count as on screen, so a
// rim point computed in double (error ~1e-16 R) is not lost. 1e-9 R is nanometres on a
// metre-sized dome, far below a projector pixel.
constexpr double kRimTolerance = 1e-9;
// Below this angle between the inputs slerp falls back to normalised lerp: the difference in
// angle is at most ~0.016 omega^3 (1.6e-17 rad here), below rounding, and it avoids dividing
// by a vanishing sin(omega).
constexpr double kNlerpAngle = 1e-5;
// A perpendicular component of b shorter than this (for unit inputs) is rounding noise of a
// few ulps: the inputs are exactly parallel or antipodal and carry no great circle.
constexpr double kMinPerpLength = 1e-15;
// Cosine of the angle between a patch point and the mean direction must exceed this: the
// projection onto the unit plane grows as 1/cos, so 1e-6 caps the extents at 1e6 (a field of
// view within 2e-4 deg of 180), far beyond any real projector, while rejecting points at or
// behind 90 degrees where the projection flips sign.
constexpr double kMinFrontCos = 1e-6;
// The mean of the unit directions must be at least this long: shorter means the points are
// spread all around the eye and no single frustum (< 180 deg) can hold them.
constexpr double kMinMeanLength = 1e-6;
// When the mean direction is within this sine of the zenith, "horizontal" image right is
// undefined; use the dome's right instead. Any orthonormal frame bounds the points correctly,
// so this only picks the image roll.
constexpr double kPoleCross = 1e-6;
// A horizontal part shorter than this, relative to the direction's length, is the rounding of
// the dot products with the frame (~3e-16 each): the direction is the pole and has no azimuth.
constexpr double kPoleHorizontal = 1e-15;
// Extents below this on the unit plane would make offAxisFrustum reject the rectangle (its
// kMinEdgeLength); say why here instead.
constexpr double kMinExtent = 1e-12;

bool isFinite(const glm::dvec3& v) {
    return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

// A unit vector perpendicular to unit `a`, from the basis axis least aligned with it.
glm::dvec3 anyPerpendicular(const glm::dvec3& a) {
    const glm::dvec3 m = glm::abs(a);
    glm::dvec3 axis(0.0);
    if (m.x <= m.y && m.x <= m.z) {
        axis.x = 1.0;
    } else if (m.y <= m.z) {
        axis.y = 1.0;
    } else {
        axis.z = 1.0;
    }
    return glm::normalize(axis - glm::dot(axis, a) * a);
}

} // namespace

DomeModel makeDomeModel(const DomeScreen& screen) {
    SPECULUM_CHECK(isFinite(screen.center)) << "makeDomeModel: non-finite center";
    SPECULUM_CHECK(std::isfinite(screen.radius) && screen.radius > 0.0)
        << "makeDomeModel: radius must be positive and finite, got " << screen.radius;
    SPECULUM_CHECK(isFinite(screen.zenith) && glm::length(screen.zenith) > kMinVectorLength)
        << "makeDomeModel: zenith must be non-zero and finite";
    SPECULUM_CHECK(isFinite(screen.forward) && glm::length(screen.forward) > kMinVectorLength)
        << "makeDomeModel: forward must be non-zero and finite";
    DomeModel d;
    d.center = screen.center;
    d.radius = screen.radius;
    d.zenith = glm::normalize(screen.zenith);
    const glm::dvec3 f = glm::normalize(screen.forward);
    const glm::dvec3 horizontal = f - glm::dot(f, d.zenith) * d.zenith;
    SPECULUM_CHECK(glm::length(horizontal) > kMinFrameCross)
        << "makeDomeModel: forward is parallel to zenith";
    // Second Gram-Schmidt pass: after the first, a nearly-vertical forward keeps a zenith
    // component of order eps / |horizontal|; twice is enough for orthogonality to rounding.
    glm::dvec3 h = glm::normalize(horizontal);
    h = glm::normalize(h - glm::dot(h, d.zenith) * d.zenith);
    d.forward = h;
    return d;
}

DomeModel makeDomeModel(const WallConfig& wall) {
    return makeDomeModel(wall.dome);
}

std::optional<glm::dvec3> DomeModel::intersectFromInside(const glm::dvec3& origin,
                                                         const glm::dvec3& dir) const {
    SPECULUM_CHECK(isFinite(origin) && isFinite(dir)) << "DomeModel::intersectFromInside: "
                                                         "non-finite origin or direction";
    const double dirLength = glm::length(dir);
    SPECULUM_CHECK(dirLength > 0.0) << "DomeModel::intersectFromInside: zero direction";
    const glm::dvec3 d = dir / dirLength;
    const glm::dvec3 oc = origin - center;
    const double len = glm::length(oc);
    SPECULUM_CHECK(len <= radius * (1.0 + kSurfaceTolerance))
        << "DomeModel::intersectFromInside: origin is outside the dome (distance " << len
        << " from the centre, radius " << radius << ")";

    // t^2 + 2 b t + c = 0 with unit d. c = |oc|^2 - R^2 as a product of factors so an origin
    // near the surface does not subtract two nearly equal squares.
    const double b = glm::dot(oc, d);
    const double c = (len - radius) * (len + radius);
    const double disc = b * b - c; // c <= 0 inside: a sum of non-negatives, no cancellation
    if (disc < 0.0) {
        return std::nullopt; // only for an origin just outside, grazing past
    }
    const double sq = std::sqrt(disc);
    // Larger root -b + sq. When b > 0 that subtracts nearly equal numbers for a short exit
    // (origin near the surface, ray outwards); use the product of the roots (= c) instead.
    const double t = b <= 0.0 ? sq - b : -c / (b + sq);
    if (!(t >= 0.0)) {
        return std::nullopt;
    }
    return origin + t * d;
}

std::optional<glm::dvec3> DomeModel::intersectScreen(const glm::dvec3& origin,
                                                     const glm::dvec3& dir) const {
    std::optional<glm::dvec3> hit = intersectFromInside(origin, dir);
    if (hit && !onScreen(*hit)) {
        return std::nullopt;
    }
    return hit;
}

bool DomeModel::onScreen(const glm::dvec3& point) const {
    return glm::dot(point - center, zenith) >= -kRimTolerance * radius;
}

glm::dvec3 DomeModel::domeDirection(double azimuth, double elevation) const {
    SPECULUM_CHECK(std::isfinite(azimuth) && std::isfinite(elevation))
        << "DomeModel::domeDirection: non-finite angle (azimuth " << azimuth << ", elevation "
        << elevation << ")";
    const double ce = std::cos(elevation);
    return ce * (std::cos(azimuth) * forward + std::sin(azimuth) * right()) +
           std::sin(elevation) * zenith;
}

DomeCoord DomeModel::toDomeCoord(const glm::dvec3& direction) const {
    SPECULUM_CHECK(isFinite(direction) && glm::length(direction) > 0.0)
        << "DomeModel::toDomeCoord: direction must be finite and non-zero";
    const double up = glm::dot(direction, zenith);
    const double x = glm::dot(direction, forward);
    const double y = glm::dot(direction, right());
    const double h = std::hypot(x, y);
    DomeCoord c;
    // atan2 rather than asin(up / |d|): asin's derivative blows up at 1, so near the zenith it
    // turns rounding in |d| into ~1e-8 rad of elevation error.
    c.elevation = std::atan2(up, h);
    if (h <= kPoleHorizontal * glm::length(direction)) {
        c.azimuth = 0.0; // the pole: every azimuth names this direction
    } else {
        c.azimuth = std::atan2(y, x);
        if (c.azimuth == -std::numbers::pi) {
            c.azimuth = std::numbers::pi; // keep the documented range (-pi, pi]
        }
    }
    return c;
}

glm::dvec3 slerpDirection(const glm::dvec3& aIn, const glm::dvec3& bIn, double t) {
    SPECULUM_CHECK(isFinite(aIn) && isFinite(bIn) && std::isfinite(t))
        << "slerpDirection: non-finite input";
    SPECULUM_CHECK(glm::length(aIn) > 0.0 && glm::length(bIn) > 0.0)
        << "slerpDirection: zero direction";
    const glm::dvec3 a = glm::normalize(aIn);
    const glm::dvec3 b = glm::normalize(bIn);
    // atan2(|a x b|, a . b) is accurate at every angle; acos(a . b) loses half the digits
    // near 0 and pi.
    const double cosAB = glm::dot(a, b);
    const double omega = std::atan2(glm::length(glm::cross(a, b)), cosAB);
    if (omega < kNlerpAngle) {
        return glm::normalize(a + t * (b - a));
    }
    // Unit tangent at a towards b. Re-orthogonalised: near-antipodal inputs leave a short
    // perpendicular part whose rounding is not perpendicular to a.
    glm::dvec3 u = b - cosAB * a;
    if (glm::length(u) < kMinPerpLength) {
        u = anyPerpendicular(a);
    } else {
        u = glm::normalize(u);
        u = glm::normalize(u - glm::dot(u, a) * a);
    }
    const double angle = t * omega;
    return std::cos(angle) * a + std::sin(angle) * u;
}

Frustum domeTileFrustum(const WallConfig& wall, const DomeModel& dome,
                        const std::vector<glm::dvec3>& patchPoints, const glm::dvec3& eye) {
    SPECULUM_CHECK(!patchPoints.empty()) << "domeTileFrustum: empty patch";
    SPECULUM_CHECK(isFinite(eye)) << "domeTileFrustum: non-finite eye";
    glm::dvec3 sum(0.0);
    for (size_t i = 0; i < patchPoints.size(); ++i) {
        const glm::dvec3 v = patchPoints[i] - eye;
        SPECULUM_CHECK(isFinite(v) && glm::length(v) > 0.0)
            << "domeTileFrustum: patch point " << i << " is non-finite or at the eye";
        sum += glm::normalize(v);
    }
    SPECULUM_CHECK(glm::length(sum) > kMinMeanLength * static_cast<double>(patchPoints.size()))
        << "domeTileFrustum: patch directions cancel out; no single frustum can hold them";
    const glm::dvec3 axis = glm::normalize(sum);

    glm::dvec3 right = glm::cross(axis, dome.zenith);
    if (glm::length(right) < kPoleCross) {
        right = dome.right() - glm::dot(dome.right(), axis) * axis;
    }
    right = glm::normalize(right);
    const glm::dvec3 up = glm::cross(right, axis);

    double xMin = std::numeric_limits<double>::infinity();
    double xMax = -xMin;
    double yMin = xMin;
    double yMax = -xMin;
    for (size_t i = 0; i < patchPoints.size(); ++i) {
        const glm::dvec3 v = patchPoints[i] - eye;
        const double depth = glm::dot(v, axis);
        SPECULUM_CHECK(depth > kMinFrontCos * glm::length(v))
            << "domeTileFrustum: patch point " << i << " is "
            << glm::degrees(std::acos(std::clamp(depth / glm::length(v), -1.0, 1.0)))
            << " deg from the patch's mean direction; it must be in front of the eye (< 90 deg)";
        const double x = glm::dot(v, right) / depth;
        const double y = glm::dot(v, up) / depth;
        xMin = std::min(xMin, x);
        xMax = std::max(xMax, x);
        yMin = std::min(yMin, y);
        yMax = std::max(yMax, y);
    }
    SPECULUM_CHECK(xMax - xMin > kMinExtent && yMax - yMin > kMinExtent)
        << "domeTileFrustum: patch is degenerate as seen from the eye (extents " << xMax - xMin
        << " x " << yMax - yMin << " at unit distance)";

    const glm::dvec3 centre = eye + axis;
    ScreenRect rect;
    rect.lowerLeft = centre + xMin * right + yMin * up;
    rect.lowerRight = centre + xMax * right + yMin * up;
    rect.upperLeft = centre + xMin * right + yMax * up;
    return offAxisFrustum(rect, eye, wall.nearPlane, wall.farPlane);
}

} // namespace speculum

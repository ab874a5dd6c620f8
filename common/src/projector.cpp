// Pinhole + Brown-Conrady model. undistort is the hard part: a fixed number of fixed-point
// iterations (OpenCV's undistortPoints: 5) returns a point whatever happens, including where
// the model folds and no inverse exists. Here Newton is damped and kept on the valid sheet of
// the model, and every way it can fail is reported.

#include "speculum/common/projector.h"

#include "speculum/common/check.h"

#include <glm/geometric.hpp>
#include <glm/matrix.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>
#include <vector>

namespace speculum {

namespace {

// Converged when distort(x) is this close to the target (normalised units, ~1e-9 px at
// f = 1000 px): Newton converges quadratically, so the last step is usually at rounding
// (~1e-16) and this bound is reached one iteration before.
constexpr double kUndistortTolerance = 1e-12;
// Quadratic convergence needs ~6 iterations from the distorted point for real lenses; damped
// steps near the fold need more. 50 means "it is not going to converge".
constexpr int kMaxNewtonIterations = 50;
// Step halvings before a Newton step is declared useless: 2^-40 ~ 1e-12 of a step.
constexpr int kMaxStepHalvings = 40;
// Below this Jacobian determinant the Newton step amplifies rounding (1e-16) past the
// tolerance; the point is at the fold for practical purposes.
constexpr double kMinJacobianDet = 1e-12;
// Start at most this fraction of r_max out: the derivative vanishes at r_max, and a start
// there gives Newton nothing to work with.
constexpr double kStartFraction = 0.5;
// Pose rotations must be orthonormal to this (per element of R^T R - I): a rotation built in
// double is good to ~1e-15; 1e-9 still catches a scaled or sheared matrix.
constexpr double kRotationTolerance = 1e-9;
// A cell's aim axis within this sine of the zenith has no horizontal "right"; use the dome's.
constexpr double kPoleCross = 1e-6;

std::string formatPoint(const glm::dvec2& p) {
    std::ostringstream s;
    s.precision(17);
    s << "(" << p.x << ", " << p.y << ")";
    return s.str();
}

std::string formatDistortion(const Distortion& d) {
    std::ostringstream s;
    s << "k1 = " << d.k1 << ", k2 = " << d.k2 << ", p1 = " << d.p1 << ", p2 = " << d.p2;
    return s.str();
}

// Distorted radius of undistorted radius r, radial part only.
double radialImage(double r, const Distortion& d) {
    const double r2 = r * r;
    return r * (1.0 + r2 * (d.k1 + r2 * d.k2));
}

} // namespace

glm::dvec2 distort(const glm::dvec2& xn, const Distortion& d) {
    const double x = xn.x;
    const double y = xn.y;
    const double r2 = x * x + y * y;
    const double radial = 1.0 + r2 * (d.k1 + r2 * d.k2);
    return {x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x),
            y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y};
}

glm::dmat2 distortJacobian(const glm::dvec2& xn, const Distortion& d) {
    const double x = xn.x;
    const double y = xn.y;
    const double r2 = x * x + y * y;
    const double radial = 1.0 + r2 * (d.k1 + r2 * d.k2);
    // d radial / d r2, so d radial / dx = 2 x g.
    const double g = d.k1 + 2.0 * d.k2 * r2;
    const double dxdx = radial + 2.0 * x * x * g + 2.0 * d.p1 * y + 6.0 * d.p2 * x;
    const double dydy = radial + 2.0 * y * y * g + 6.0 * d.p1 * y + 2.0 * d.p2 * x;
    const double cross = 2.0 * x * y * g + 2.0 * d.p1 * x + 2.0 * d.p2 * y;
    // Column-major: column 0 = d(xd, yd)/dx, column 1 = d(xd, yd)/dy.
    return glm::dmat2(dxdx, cross, cross, dydy);
}

std::optional<double> validRadius(const Distortion& d) {
    // d/dr [r + k1 r^3 + k2 r^5] = 1 + 3 k1 s + 5 k2 s^2 with s = r^2; it is 1 at s = 0, so the
    // fold is its smallest positive root.
    const double a = 5.0 * d.k2;
    const double b = 3.0 * d.k1;
    std::optional<double> s;
    if (a == 0.0) {
        if (b < 0.0) {
            s = -1.0 / b;
        }
    } else {
        const double disc = b * b - 4.0 * a;
        if (disc >= 0.0) {
            // Roots q / a and 1 / q (product 1 / a) without cancellation in -b +- sqrt(disc).
            const double q = -0.5 * (b + std::copysign(std::sqrt(disc), b));
            for (double root : {q / a, 1.0 / q}) {
                if (root > 0.0 && std::isfinite(root) && (!s || root < *s)) {
                    s = root;
                }
            }
        }
    }
    if (!s) {
        return std::nullopt;
    }
    return std::sqrt(*s);
}

Expected<glm::dvec2> undistort(const glm::dvec2& xd, const Distortion& d) {
    if (!std::isfinite(xd.x) || !std::isfinite(xd.y)) {
        return makeError("undistort: non-finite point " + formatPoint(xd));
    }
    const std::optional<double> rMaxOpt = validRadius(d);
    const double rMax = rMaxOpt.value_or(std::numeric_limits<double>::infinity());
    auto beyond = [&](const std::string& detail) {
        std::ostringstream s;
        s.precision(9);
        s << "undistort: distorted point " << formatPoint(xd)
          << " is beyond the valid radius r_max = " << rMax << " of the lens model ("
          << formatDistortion(d) << "): it has no preimage where the model is one-to-one ("
          << detail << ")";
        return makeError(s.str());
    };
    // Radial-only models map the valid disc onto the disc of radius radialImage(r_max)
    // exactly, so the answer is known before iterating.
    if (rMaxOpt && d.p1 == 0.0 && d.p2 == 0.0) {
        const double limit = radialImage(rMax, d);
        if (glm::length(xd) > limit) {
            std::ostringstream s;
            s.precision(9);
            s << "distorted radius " << glm::length(xd) << " > " << limit << " = image of r_max";
            return beyond(s.str());
        }
    }

    glm::dvec2 x = xd;
    if (glm::length(x) > kStartFraction * rMax) {
        x *= kStartFraction * rMax / glm::length(x);
    }
    bool pushedToBoundary = false;
    double residual = glm::length(distort(x, d) - xd);
    for (int iteration = 0; iteration < kMaxNewtonIterations; ++iteration) {
        const glm::dmat2 j = distortJacobian(x, d);
        const double det = glm::determinant(j);
        if (residual < kUndistortTolerance) {
            if (!(det > 0.0)) {
                return makeError("undistort: " + formatPoint(xd) + " undistorts to " +
                                 formatPoint(x) +
                                 " where the model is folded (Jacobian determinant " +
                                 std::to_string(det) + " <= 0)");
            }
            return x;
        }
        if (!(det > kMinJacobianDet)) {
            if (pushedToBoundary) {
                return beyond("Newton reached the fold");
            }
            return makeError("undistort: Jacobian singular (determinant " + std::to_string(det) +
                             ") at " + formatPoint(x) + " while undistorting " + formatPoint(xd) +
                             " (" + formatDistortion(d) + ")");
        }
        const glm::dvec2 step = -(glm::inverse(j) * (distort(x, d) - xd));
        // Damped: halve until the step stays inside r_max and lowers the residual. Without the
        // first condition Newton can jump over the fold and converge on the folded sheet.
        double lambda = 1.0;
        bool accepted = false;
        for (int h = 0; h < kMaxStepHalvings; ++h, lambda *= 0.5) {
            const glm::dvec2 candidate = x + lambda * step;
            if (!(glm::length(candidate) < rMax)) {
                pushedToBoundary = true;
                continue;
            }
            const double r = glm::length(distort(candidate, d) - xd);
            if (r < residual) {
                x = candidate;
                residual = r;
                accepted = true;
                break;
            }
        }
        if (!accepted) {
            if (pushedToBoundary) {
                return beyond("Newton stalled against r_max");
            }
            return makeError("undistort: diverged: no Newton step lowers the residual " +
                             std::to_string(residual) + " at " + formatPoint(x) +
                             " while undistorting " + formatPoint(xd) + " (" + formatDistortion(d) +
                             ")");
        }
    }
    if (residual < kUndistortTolerance && glm::determinant(distortJacobian(x, d)) > 0.0) {
        return x;
    }
    if (pushedToBoundary) {
        return beyond("no convergence in " + std::to_string(kMaxNewtonIterations) +
                      " iterations, pressed against r_max");
    }
    return makeError("undistort: diverged: residual " + std::to_string(residual) + " after " +
                     std::to_string(kMaxNewtonIterations) + " Newton iterations for " +
                     formatPoint(xd) + " (" + formatDistortion(d) + ")");
}

ProjectorModel::ProjectorModel(const Intrinsics& intrinsics, const Distortion& distortion,
                               const Pose& pose)
    : mIntrinsics(intrinsics), mDistortion(distortion), mPose(pose),
      mValidRadius(speculum::validRadius(distortion)) {
    SPECULUM_CHECK(std::isfinite(intrinsics.fx) && intrinsics.fx > 0.0 &&
                   std::isfinite(intrinsics.fy) && intrinsics.fy > 0.0)
        << "ProjectorModel: focal lengths must be positive, got fx " << intrinsics.fx << ", fy "
        << intrinsics.fy;
    SPECULUM_CHECK(std::isfinite(intrinsics.cx) && std::isfinite(intrinsics.cy))
        << "ProjectorModel: non-finite principal point";
    SPECULUM_CHECK(intrinsics.width > 0 && intrinsics.height > 0)
        << "ProjectorModel: image size must be positive, got " << intrinsics.width << "x"
        << intrinsics.height;
    SPECULUM_CHECK(std::isfinite(distortion.k1) && std::isfinite(distortion.k2) &&
                   std::isfinite(distortion.p1) && std::isfinite(distortion.p2))
        << "ProjectorModel: non-finite distortion";
    const glm::dmat3 gram = glm::transpose(pose.rotation) * pose.rotation;
    double worst = 0.0;
    for (int c = 0; c < 3; ++c) {
        for (int r = 0; r < 3; ++r) {
            worst = std::max(worst, std::abs(gram[c][r] - (c == r ? 1.0 : 0.0)));
        }
    }
    SPECULUM_CHECK(worst < kRotationTolerance && glm::determinant(pose.rotation) > 0.0)
        << "ProjectorModel: pose.rotation is not a rotation (|R^T R - I| = " << worst
        << ", det = " << glm::determinant(pose.rotation) << ")";
}

std::optional<glm::dvec2> ProjectorModel::project(const glm::dvec3& world) const {
    const glm::dvec3 c = mPose.rotation * (world - mPose.position);
    if (!(c.z > 0.0)) {
        return std::nullopt;
    }
    const glm::dvec2 xn(c.x / c.z, c.y / c.z);
    if (mValidRadius && !(glm::length(xn) < *mValidRadius)) {
        return std::nullopt;
    }
    // Tangential terms can fold the model too (far out); a folded pixel is ambiguous.
    if (!(glm::determinant(distortJacobian(xn, mDistortion)) > 0.0)) {
        return std::nullopt;
    }
    const glm::dvec2 xd = distort(xn, mDistortion);
    return glm::dvec2(mIntrinsics.fx * xd.x + mIntrinsics.cx,
                      mIntrinsics.fy * xd.y + mIntrinsics.cy);
}

Expected<Ray> ProjectorModel::pixelRay(const glm::dvec2& pixel) const {
    const glm::dvec2 xd((pixel.x - mIntrinsics.cx) / mIntrinsics.fx,
                        (pixel.y - mIntrinsics.cy) / mIntrinsics.fy);
    Expected<glm::dvec2> xn = undistort(xd, mDistortion);
    if (!xn) {
        return makeError("ProjectorModel::pixelRay: pixel " + formatPoint(pixel) + ": " +
                         xn.error().message);
    }
    const glm::dvec3 camera = glm::normalize(glm::dvec3(xn->x, xn->y, 1.0));
    // The inverse of a rotation is its transpose.
    return Ray{mPose.position, glm::transpose(mPose.rotation) * camera};
}

std::optional<glm::dvec3> ProjectorModel::screenPoint(const DomeModel& dome,
                                                      const glm::dvec2& pixel) const {
    Expected<Ray> ray = pixelRay(pixel);
    return ray ? dome.intersectScreen(ray->origin, ray->direction) : std::nullopt;
}

std::optional<glm::dvec3> ProjectorModel::spherePoint(const DomeModel& dome,
                                                      const glm::dvec2& pixel) const {
    Expected<Ray> ray = pixelRay(pixel);
    return ray ? dome.intersectFromInside(ray->origin, ray->direction) : std::nullopt;
}

bool ProjectorModel::contains(const glm::dvec2& pixel) const {
    return pixel.x >= -0.5 && pixel.x <= mIntrinsics.width - 0.5 && pixel.y >= -0.5 &&
           pixel.y <= mIntrinsics.height - 0.5;
}

ProjectorModel nominalDomeProjector(const WallConfig& wall, const DomeModel& dome, int tileId) {
    SPECULUM_CHECK(wall.screenType == ScreenType::Dome)
        << "nominalDomeProjector: the wall's screen is not a dome";
    SPECULUM_CHECK(tileId >= 0 && tileId < wall.nodeCount())
        << "nominalDomeProjector: tile id " << tileId << " out of range 0.."
        << wall.nodeCount() - 1;
    SPECULUM_CHECK(wall.overlapX < wall.tileWidth && wall.overlapY < wall.tileHeight)
        << "nominalDomeProjector: overlap must be smaller than the tile";
    const int column = tileId % wall.columns;
    const int row = tileId / wall.columns;
    const double pi = std::numbers::pi;
    const double cellAz = pi / wall.columns;
    const double cellEl = 0.5 * pi / wall.rows;
    // The cell, widened on its inner edges by half the overlap (as a planar tile reaches into
    // each neighbour by half of overlapX / overlapY); the wall's outer edges (rim, sides, and
    // the zenith for the top row) are not widened: light there would miss the front half.
    double az0 = -0.5 * pi + column * cellAz;
    double az1 = az0 + cellAz;
    double el1 = 0.5 * pi - row * cellEl;
    double el0 = el1 - cellEl;
    const double growAz = 0.5 * cellAz * wall.overlapX / (wall.tileWidth - wall.overlapX);
    const double growEl = 0.5 * cellEl * wall.overlapY / (wall.tileHeight - wall.overlapY);
    az0 -= column > 0 ? growAz : 0.0;
    az1 += column < wall.columns - 1 ? growAz : 0.0;
    el1 = std::min(0.5 * pi, el1 + (row > 0 ? growEl : 0.0));
    el0 -= row < wall.rows - 1 ? growEl : 0.0;
    // The extremes of a cell seen through a pinhole lie on its border.
    constexpr int kBorderSamples = 64;
    std::vector<glm::dvec3> border;
    for (int j = 0; j <= kBorderSamples; ++j) {
        for (int i = 0; i <= kBorderSamples; ++i) {
            if (i == 0 || j == 0 || i == kBorderSamples || j == kBorderSamples) {
                border.push_back(dome.pointAt({az0 + (az1 - az0) * i / kBorderSamples,
                                               el0 + (el1 - el0) * j / kBorderSamples}));
            }
        }
    }

    // Projectors cannot all sit at the centre (the viewer is there); below it and slightly
    // behind along their own aim keeps each one's throw short and its beam clear of the rim.
    const glm::dvec3 horizontalAim = dome.domeDirection(0.5 * (az0 + az1), 0.0);
    Pose pose;
    pose.position =
        dome.center - 0.1 * dome.radius * dome.zenith - 0.05 * dome.radius * horizontalAim;

    // Aim so the cell's image is centred (no lens shift), then the focal length that just fits
    // it: a fixed-point iteration on the aim, which converges because each step moves the
    // optical axis onto the centre of the previous bounding box (a contraction for cells well
    // inside the half-space in front of the projector).
    glm::dvec3 z =
        glm::normalize(dome.pointAt({0.5 * (az0 + az1), 0.5 * (el0 + el1)}) - pose.position);
    double focal = 0.0;
    bool converged = false;
    // 1e-12 in normalised image units is ~1e-9 px at these focal lengths: far below anything
    // a real projector's mounting could hold.
    constexpr double kCentred = 1e-12;
    constexpr int kMaxIterations = 100;
    for (int it = 0; it < kMaxIterations && !converged; ++it) {
        glm::dvec3 x = glm::cross(z, dome.zenith);
        if (glm::length(x) < kPoleCross) {
            x = dome.right() - glm::dot(dome.right(), z) * z;
        }
        x = glm::normalize(x);
        const glm::dvec3 y = glm::cross(z, x); // image down, as in OpenCV
        glm::dvec2 lo(std::numeric_limits<double>::max());
        glm::dvec2 hi(std::numeric_limits<double>::lowest());
        for (const glm::dvec3& p : border) {
            const glm::dvec3 d = p - pose.position;
            const double depth = glm::dot(d, z);
            SPECULUM_CHECK(depth > 0.0) << "nominalDomeProjector: tile " << tileId
                                        << "'s cell reaches behind its projector";
            const glm::dvec2 q(glm::dot(d, x) / depth, glm::dot(d, y) / depth);
            lo = glm::min(lo, q);
            hi = glm::max(hi, q);
        }
        // Square pixels: the shorter focal length of the two covers both directions.
        focal = std::min(wall.tileWidth / (hi.x - lo.x), wall.tileHeight / (hi.y - lo.y));
        pose.rotation = glm::transpose(glm::dmat3(x, y, z));
        const glm::dvec2 mid = 0.5 * (lo + hi);
        converged = std::abs(mid.x) < kCentred && std::abs(mid.y) < kCentred;
        z = glm::normalize(z + mid.x * x + mid.y * y);
    }
    SPECULUM_CHECK(converged) << "nominalDomeProjector: tile " << tileId
                              << ": aim did not converge in " << kMaxIterations << " steps";
    Intrinsics in;
    in.fx = focal;
    in.fy = focal;
    in.cx = 0.5 * (wall.tileWidth - 1);
    in.cy = 0.5 * (wall.tileHeight - 1);
    in.width = wall.tileWidth;
    in.height = wall.tileHeight;
    return ProjectorModel(in, Distortion{}, pose);
}

std::vector<ProjectorModel> nominalDomeProjectors(const WallConfig& wall, const DomeModel& dome) {
    std::vector<ProjectorModel> out;
    out.reserve(static_cast<size_t>(wall.nodeCount()));
    for (int id = 0; id < wall.nodeCount(); ++id) {
        out.push_back(nominalDomeProjector(wall, dome, id));
    }
    return out;
}

} // namespace speculum

#pragma once
// Pinhole projector / camera model with Brown-Conrady lens distortion (the OpenCV layout:
// k1, k2 radial, p1, p2 tangential, on normalised image coordinates).
//
// Conventions (OpenCV's): camera frame x right, y down, z along the optical axis; pixel
// (u, v) = (fx xd + cx, fy yd + cy) with pixel centres at integers, so the image spans
// [-0.5, width - 0.5] x [-0.5, height - 0.5]. A projector is a camera run backwards.
//
// The radial model r (1 + k1 r^2 + k2 r^4) stops being monotonic at some radius for barrel
// lenses (k1 < 0): beyond it two directions map to one pixel and "undistort" has no single
// answer. validRadius() gives that radius; undistort() and ProjectorModel refuse to go past
// it instead of returning a plausible-looking wrong point (OpenCV's undistortPoints does).

#include "speculum/common/dome.h"
#include "speculum/common/expected.h"
#include "speculum/common/wall.h"

#include <glm/glm.hpp>

#include <optional>
#include <vector>

namespace speculum {

struct Intrinsics {
    double fx = 1.0;
    double fy = 1.0;
    double cx = 0.0;
    double cy = 0.0;
    int width = 1;
    int height = 1;
};

struct Distortion {
    double k1 = 0.0;
    double k2 = 0.0;
    double p1 = 0.0;
    double p2 = 0.0;
};

// World -> camera: x_cam = rotation * (X - position). Rows of `rotation` are the camera axes
// in world coordinates; it must be a proper rotation.
struct Pose {
    glm::dmat3 rotation{1.0};
    glm::dvec3 position{0.0};
};

struct Ray {
    glm::dvec3 origin;
    glm::dvec3 direction; // unit
};

// Distorted normalised coordinates of undistorted normalised `xn`. Valid inside validRadius().
glm::dvec2 distort(const glm::dvec2& xn, const Distortion& d);

// d distort / d xn at `xn` (column-major: [0] = d/dx, [1] = d/dy).
glm::dmat2 distortJacobian(const glm::dvec2& xn, const Distortion& d);

// Smallest undistorted normalised radius where d/dr [r (1 + k1 r^2 + k2 r^4)] <= 0, i.e. where
// the radial model folds back; nullopt when it never does (closed form, a quadratic in r^2).
// Tangential terms are not included: they are small for real lenses, and undistort checks the
// full Jacobian separately.
std::optional<double> validRadius(const Distortion& d);

// Inverse of distort by damped Newton on the 2x2 Jacobian, kept inside validRadius(). Converged
// when |distort(x) - xd| < 1e-12 (normalised units), within 50 iterations. Errors (naming
// `undistort`) say why: the point is beyond the valid radius r_max (no preimage on the valid
// sheet of the model), the Jacobian is singular or folded, or the iteration did not converge.
Expected<glm::dvec2> undistort(const glm::dvec2& xd, const Distortion& d);

class ProjectorModel {
public:
    // Contract: fx, fy > 0 and finite, width, height > 0, `pose.rotation` orthonormal with
    // determinant +1 (to 1e-9).
    ProjectorModel(const Intrinsics& intrinsics, const Distortion& distortion, const Pose& pose);

    const Intrinsics& intrinsics() const { return mIntrinsics; }
    const Distortion& distortion() const { return mDistortion; }
    const Pose& pose() const { return mPose; }
    // Cached validRadius(distortion()).
    std::optional<double> validRadius() const { return mValidRadius; }

    // Pixel of world point `world`; nullopt when it is not in front of the lens or its
    // normalised radius is beyond validRadius() (the model cannot say where it lands). Not
    // clipped to the image: see contains().
    std::optional<glm::dvec2> project(const glm::dvec3& world) const;
    // Ray of world points that land on `pixel` (origin at the projection centre). Fails like
    // undistort.
    Expected<Ray> pixelRay(const glm::dvec2& pixel) const;
    // Where `pixel`'s ray meets the dome screen (nullopt where it leaves below the rim or the
    // lens model has no ray for the pixel); spherePoint ignores the rim. Contract: the
    // projection centre is inside the sphere (DomeModel::intersectFromInside).
    std::optional<glm::dvec3> screenPoint(const DomeModel& dome, const glm::dvec2& pixel) const;
    std::optional<glm::dvec3> spherePoint(const DomeModel& dome, const glm::dvec2& pixel) const;
    // Inside the image rectangle [-0.5, width - 0.5] x [-0.5, height - 0.5].
    bool contains(const glm::dvec2& pixel) const;

private:
    Intrinsics mIntrinsics;
    Distortion mDistortion;
    Pose mPose;
    std::optional<double> mValidRadius;
};

// The paper's dome rig, nominally: tile `tileId` (row-major, row 0 at the top, as in
// WallConfig::tileRect) of a columns x rows grid of azimuth x elevation cells over the front
// half of the hemisphere (azimuth -90..90 deg, elevation 0..90 deg). Each cell is widened on
// its inner edges by half the config's overlap fraction (overlapX / (tileWidth - overlapX) of
// the cell, as planar tiles reach into their neighbours). Each projector sits 0.1 R below the
// centre and 0.05 R behind it, has no lens shift or distortion, square pixels, and is aimed
// and zoomed so its image just bounds its widened cell (centred, fitted in the tighter
// direction). A pinhole image is bounded by great circles, and the cells' elevation edges are
// not: near the zenith three cells meet in a point, so the top row's images necessarily cover
// far more than their cells (measured in DomeLayoutTest). Contract: a dome wall.
ProjectorModel nominalDomeProjector(const WallConfig& wall, const DomeModel& dome, int tileId);
// nominalDomeProjector for every tile, in tile order.
std::vector<ProjectorModel> nominalDomeProjectors(const WallConfig& wall, const DomeModel& dome);

} // namespace speculum

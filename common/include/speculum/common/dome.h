#pragma once
// Hemispherical dome screen (the paper's §5.1 display): sphere geometry, dome coordinates and
// per-projector frusta. Rig space, metres, double precision throughout.
//
// Dome frame: `zenith` up, `forward` the azimuth origin on the rim, right = forward x zenith.
// Azimuth turns from forward towards right (seen from above: clockwise), elevation is the
// angle above the rim plane. Both in radians. Azimuth is singular at the zenith: interpolate
// directions with slerpDirection, never (azimuth, elevation) pairs.

#include "speculum/common/frustum.h"
#include "speculum/common/wall.h"

#include <glm/glm.hpp>

#include <optional>
#include <vector>

namespace speculum {

struct DomeCoord {
    double azimuth = 0.0;   // radians, (-pi, pi], 0 = forward, +pi/2 = right
    double elevation = 0.0; // radians, [-pi/2, pi/2], 0 = rim plane, pi/2 = zenith
};

// Plain data so it can be copied to nodes; build it with makeDomeModel, which normalises and
// orthogonalises the frame. Member functions assume that frame (unit, orthogonal vectors).
struct DomeModel {
    glm::dvec3 center{0.0};
    double radius = 1.0;
    glm::dvec3 zenith{0.0, 1.0, 0.0};
    glm::dvec3 forward{0.0, 0.0, -1.0};

    glm::dvec3 right() const { return glm::cross(forward, zenith); }

    // Where the ray origin + t dir leaves the whole sphere (the larger root, t >= 0). `origin`
    // must be inside the sphere or on it within 1e-12 radius (contract); `dir` non-zero, any
    // length. nullopt only for an origin on the surface whose ray points outwards.
    std::optional<glm::dvec3> intersectFromInside(const glm::dvec3& origin,
                                                  const glm::dvec3& dir) const;
    // The same, restricted to the screen: nullopt where the ray leaves below the rim.
    std::optional<glm::dvec3> intersectScreen(const glm::dvec3& origin,
                                              const glm::dvec3& dir) const;
    // On the upper side of the rim plane (the plane through the centre perpendicular to the
    // zenith), with a tolerance of 1e-9 radius so points computed on the rim itself count.
    bool onScreen(const glm::dvec3& point) const;

    // Unit direction from the centre.
    glm::dvec3 domeDirection(double azimuth, double elevation) const;
    glm::dvec3 domeDirection(const DomeCoord& c) const {
        return domeDirection(c.azimuth, c.elevation);
    }
    // Coordinates of a non-zero direction from the centre (any length). Finite everywhere;
    // at the zenith (and nadir) the azimuth is defined as 0, "at" meaning a horizontal part
    // below 1e-15 of the length (rounding noise). Near the pole the azimuth is ill-conditioned
    // (error ~1e-16 / cos(elevation)); the direction it names is not.
    DomeCoord toDomeCoord(const glm::dvec3& direction) const;
    // Point on the sphere.
    glm::dvec3 pointAt(const DomeCoord& c) const { return center + radius * domeDirection(c); }
};

// Contract-checks a positive finite radius and a non-degenerate zenith/forward pair (the config
// parser already rejects bad ones; a hand-built DomeScreen may not have been through it).
DomeModel makeDomeModel(const DomeScreen& screen);
DomeModel makeDomeModel(const WallConfig& wall);

// Spherical linear interpolation between two non-zero directions (normalised first): unit
// result at angle t * angle(a, b) from a on the great circle through both. t outside [0, 1]
// extrapolates. Exactly antipodal inputs have no unique great circle: a fixed perpendicular of
// `a` is used, so the result is deterministic but arbitrary.
glm::dvec3 slerpDirection(const glm::dvec3& a, const glm::dvec3& b, double t);

// Off-axis frustum from `eye` (rig space, no camera pose) that just bounds `patchPoints`: the
// view axis is the mean of the unit directions eye -> point, image "right" is horizontal in
// the dome frame (dome right at the zenith), and the extents come from projecting every point
// onto the plane at unit distance, so each point lands inside NDC [-1, 1] and the extreme ones
// on the border. Near/far come from `wall`. Contract: a non-empty patch, every point more than
// ~1e-6 rad in front of the eye's 90 degree limit around the mean direction, and a patch that
// does not collapse to a single line of sight.
Frustum domeTileFrustum(const WallConfig& wall, const DomeModel& dome,
                        const std::vector<glm::dvec3>& patchPoints, const glm::dvec3& eye);

} // namespace speculum

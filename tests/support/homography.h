#pragma once
// Plane-to-plane homographies: the structured-light tests' synthetic camera sees a projector
// through one, and HomographyTest keeps the DLT honest (Hartley normalisation). Test code only:
// the dome calibration fits a projector model, never a homography. Matrices are glm column-major:
// h[col][row], so `h * glm::dvec3(p, 1.0)` maps a point; element (2,2) of the usual row-major
// notation is h[2][2].

#include "speculum/common/expected.h"

#include <glm/glm.hpp>

#include <vector>

namespace speculum::test {

struct HomographyOptions {
    // Hartley normalisation of both point sets before the DLT. Only a test or a demonstration
    // should turn it off: without it a small patch far from the origin loses ~3 orders of
    // magnitude of accuracy (see tests/HomographyTest.cpp).
    bool normalize = true;
};

// Least-squares (algebraic, DLT) homography H with dst ~ H * src from >= 4 correspondences,
// scaled so that H(2,2) = 1 unless that element is ~0 (then ||H||_F = 1).
// Fails (Expected error naming fitHomography) on fewer than 4 points, mismatched sizes,
// non-finite coordinates and (nearly) collinear or otherwise degenerate configurations.
Expected<glm::dmat3> fitHomography(const std::vector<glm::dvec2>& src,
                                   const std::vector<glm::dvec2>& dst,
                                   const HomographyOptions& options = {});

// Maps p through h. Contract: p does not map to (or near) the line at infinity.
glm::dvec2 applyHomography(const glm::dmat3& h, glm::dvec2 p);

} // namespace speculum::test

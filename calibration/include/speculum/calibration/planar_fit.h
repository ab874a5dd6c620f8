#pragma once
// Camera-based calibration of a planar wall: from measured correspondences (projector pixel ->
// wall point) to the warp table the node applies on top of its tile frustum.
//
// The model is a homography (a pinhole projector onto a plane is exactly one) fitted by the
// Hartley-normalised DLT and refined by Levenberg-Marquardt (Ceres) on the transfer error in
// wall pixels, robust to stray decodes; what a homography cannot follow (the lens's distortion,
// a screen that is not quite flat) is a smooth residual on top: a least-squares polynomial of
// degree 4 in the projector pixel, which bends like a lens, and never jumps pixel to pixel.

#include "speculum/calibration/screen_image.h"
#include "speculum/display/dome_projection.h"
#include "speculum/display/warp_lut.h"
#include "speculum/common/expected.h"
#include "speculum/common/wall.h"

#include <glm/glm.hpp>

#include <array>
#include <limits>
#include <optional>
#include <vector>

namespace speculum::calibration {

struct PlanarCorrespondence {
    glm::dvec2 projectorPixel; // ProjectorModel convention (pixel centres at integers)
    glm::dvec2 wallPixel;      // planarWallPixel: x right, y down, the wall's pixel units
    double weight = 1.0;       // > 0
};

// Maps p through h (glm column-major: h[col][row]). Contract: p does not map to (or near) the
// line at infinity.
glm::dvec2 applyHomography(const glm::dmat3& h, const glm::dvec2& p);

// Weighted least-squares DLT homography dst ~ H src on Hartley-normalised points (centroid at
// the origin, mean distance sqrt 2), scaled so that H(2,2) = 1. Errors (naming
// fitHomographyDlt): fewer than 4 points, mismatched sizes, non-finite input, a degenerate
// (collinear) configuration.
Expected<glm::dmat3> fitHomographyDlt(const std::vector<glm::dvec2>& src,
                                      const std::vector<glm::dvec2>& dst,
                                      const std::vector<double>& weights);

// Terms of the residual polynomial: x^i y^j with i + j <= 4.
constexpr int kPlanarResidualTerms = 15;

// A projector's fitted image on a planar wall: wall pixel = homography(p) + residual(p) for
// projector pixel p.
struct PlanarModel {
    glm::dmat3 homography{1.0}; // projector pixel -> wall pixel
    // Coefficients per monomial of the projector pixel normalised to [-1, 1] over the image.
    std::array<glm::dvec2, kPlanarResidualTerms> residual{};
    int width = 1, height = 1; // the projector's image

    glm::dvec2 wallPixel(const glm::dvec2& projectorPixel) const;
    // The inverse, by Newton from the inverse homography's answer (|error| < 1e-9 wall px in
    // at most 30 steps); nullopt where that does not converge (far outside the image, where
    // the polynomial may fold).
    std::optional<glm::dvec2> projectorPixel(const glm::dvec2& wallPixel) const;
};

// A PlanarModel on its wall's screen (ScreenImage): screen points are the wall's points in rig
// space (planarWallPoint), light beyond the wall's rectangle is lost. Contract: a planar wall.
class PlanarScreenImage : public ScreenImage {
public:
    PlanarScreenImage(const WallConfig& wall, PlanarModel model);
    int width() const override { return mModel.width; }
    int height() const override { return mModel.height; }
    std::optional<glm::dvec3> screenPoint(const glm::dvec2& pixel) const override;
    std::optional<glm::dvec2> pixelOf(const glm::dvec3& point) const override;

private:
    WallConfig mWall;
    PlanarModel mModel;
};

struct PlanarFit {
    PlanarModel model;
    double homographyRmsPx = 0.0; // weighted transfer RMS of the homography alone (wall px)
    double rmsPx = 0.0;           // with the residual polynomial
    // Projector resolution, uv in the tile (tileFrustum's) frame, confidence 1 wherever the
    // pixel lands on the screen: uv beyond [0, 1] where its light leaves the tile, which the
    // calibration's re-fitted render frustum (display::boundingRenderFrustum) then holds.
    display::WarpLut warp;
    long litPixels = 0;  // projector pixels on the screen
    long lostPixels = 0; // of those, outside the tile's rectangle (black in the tile's frustum)
};

// Homography (DLT, then refined to convergence: Ceres reports it, its failure is an error),
// then the residual polynomial, then every projector pixel through both into tile `tileId`'s
// uv (planarWarpFrom, FrustumEdge::Keep). Errors (naming
// fitPlanarWarp and the tile): fewer than 50 correspondences, those of fitHomographyDlt, a
// refinement that does not converge. Contract: a planar wall, tile in range.
Expected<PlanarFit> fitPlanarWarp(const WallConfig& wall, int tileId,
                                  const std::vector<PlanarCorrespondence>& correspondences);

// The table a projector that lights wall pixel `wallOf(projector pixel)` needs (nullopt = off
// the screen), in tile `tileId`'s uv: the ground truth a simulation compares with. Confidence 0
// off the screen, and outside the tile unless `edge` is Keep (then uv beyond [0, 1] keeps
// confidence 1: the light a wider render frustum can still feed, display::warpInFrustum).
template <typename WallOf>
display::WarpLut planarWarpFrom(const WallConfig& wall, int tileId, WallOf wallOf,
                                display::FrustumEdge edge = display::FrustumEdge::Black) {
    display::WarpLut out{wall.tileWidth, wall.tileHeight,
                         std::vector<float>(static_cast<size_t>(wall.tileWidth) *
                                            static_cast<size_t>(wall.tileHeight) * 3)};
    const PixelRect r = wall.tileRect(tileId);
    for (int y = 0; y < wall.tileHeight; ++y) {
        for (int x = 0; x < wall.tileWidth; ++x) {
            float* t = out.at(x, y);
            t[0] = t[1] = std::numeric_limits<float>::quiet_NaN();
            t[2] = 0.0f;
            if (auto w = wallOf(glm::dvec2(x, y))) {
                const double u = (w->x - r.x) / r.width;
                const double v = (w->y - r.y) / r.height;
                t[0] = static_cast<float>(u);
                t[1] = static_cast<float>(v);
                const bool inTile = u >= 0.0 && u <= 1.0 && v >= 0.0 && v <= 1.0;
                t[2] = (inTile || edge == display::FrustumEdge::Keep) ? 1.0f : 0.0f;
            }
        }
    }
    return out;
}

} // namespace speculum::calibration

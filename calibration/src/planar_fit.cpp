#include "speculum/calibration/planar_fit.h"

#include "speculum/calibration/wall_sim.h"
#include "speculum/common/check.h"

#include <Eigen/Dense>
#include <ceres/ceres.h>

#include <array>
#include <cmath>
#include <string>

namespace speculum::calibration {

namespace {

// Hartley: centroid to the origin, mean distance to sqrt(2); returns T with x' = T x.
glm::dmat3 hartley(const std::vector<glm::dvec2>& pts, const std::vector<double>& w) {
    glm::dvec2 c(0.0);
    double sw = 0.0;
    for (size_t i = 0; i < pts.size(); ++i) {
        c += w[i] * pts[i];
        sw += w[i];
    }
    c /= sw;
    double d = 0.0;
    for (size_t i = 0; i < pts.size(); ++i) {
        d += w[i] * glm::length(pts[i] - c);
    }
    d /= sw;
    // A patch smaller than 1e-12 units is one point: degenerate, caught by the SVD's rank test.
    const double s = std::sqrt(2.0) / std::max(d, 1e-12);
    glm::dmat3 t(1.0);
    t[0][0] = s;
    t[1][1] = s;
    t[2][0] = -s * c.x;
    t[2][1] = -s * c.y;
    return t;
}

// Degree of the residual polynomial and its term count ((deg + 1)(deg + 2) / 2).
constexpr int kDegree = 4;
constexpr int kTerms = (kDegree + 1) * (kDegree + 2) / 2;
static_assert(kTerms == kPlanarResidualTerms);

// Monomials x^i y^j (i + j <= kDegree) of the projector pixel normalised to about [-1, 1], so
// the normal equations stay well conditioned. Powers by products: the inverse (Newton) and the
// photometry evaluate this millions of times.
std::array<double, kTerms> monomials(const glm::dvec2& p, int width, int height) {
    const double x = (2.0 * p.x + 1.0) / width - 1.0;
    const double y = (2.0 * p.y + 1.0) / height - 1.0;
    std::array<double, kDegree + 1> xp{}, yp{};
    xp[0] = yp[0] = 1.0;
    for (int d = 1; d <= kDegree; ++d) {
        xp[static_cast<size_t>(d)] = xp[static_cast<size_t>(d - 1)] * x;
        yp[static_cast<size_t>(d)] = yp[static_cast<size_t>(d - 1)] * y;
    }
    std::array<double, kTerms> m{};
    int k = 0;
    for (int d = 0; d <= kDegree; ++d) {
        for (int j = 0; j <= d; ++j) {
            m[static_cast<size_t>(k++)] =
                xp[static_cast<size_t>(d - j)] * yp[static_cast<size_t>(j)];
        }
    }
    return m;
}

struct TransferCost {
    double src[2], dst[2], sqrtWeight;
    template <typename T> bool operator()(const T* h, T* r) const {
        // h: the 8 entries of H row-major, H(2,2) = 1.
        const T x = T(src[0]), y = T(src[1]);
        const T w = h[6] * x + h[7] * y + T(1.0);
        r[0] = T(sqrtWeight) * ((h[0] * x + h[1] * y + h[2]) / w - T(dst[0]));
        r[1] = T(sqrtWeight) * ((h[3] * x + h[4] * y + h[5]) / w - T(dst[1]));
        return true;
    }
};

} // namespace

glm::dvec2 applyHomography(const glm::dmat3& h, const glm::dvec2& p) {
    const glm::dvec3 q = h * glm::dvec3(p, 1.0);
    return glm::dvec2(q) / q.z;
}

glm::dvec2 PlanarModel::wallPixel(const glm::dvec2& projectorPixel) const {
    const auto m = monomials(projectorPixel, width, height);
    glm::dvec2 q = applyHomography(homography, projectorPixel);
    for (size_t k = 0; k < m.size(); ++k) {
        q += m[k] * residual[k];
    }
    return q;
}

std::optional<glm::dvec2> PlanarModel::projectorPixel(const glm::dvec2& wall) const {
    const glm::dvec3 h0 = glm::inverse(homography) * glm::dvec3(wall, 1.0);
    if (!(std::abs(h0.z) > 0.0)) {
        return std::nullopt;
    }
    glm::dvec2 p = glm::dvec2(h0) / h0.z;
    // A thousandth of a pixel: the map is smooth at that scale, and the difference quotient's
    // error is far below what Newton's quadratic steps need.
    constexpr double kStep = 1e-3;
    // 1e-9 wall px: far below any pixel-scale use, well above double rounding at 10^4 px.
    constexpr double kTolerance = 1e-9;
    constexpr int kMaxSteps = 30;
    for (int i = 0; i < kMaxSteps; ++i) {
        const glm::dvec2 f = wallPixel(p) - wall;
        if (!std::isfinite(f.x) || !std::isfinite(f.y)) {
            return std::nullopt;
        }
        if (glm::length(f) < kTolerance) {
            return p;
        }
        const glm::dvec2 fx = (wallPixel(p + glm::dvec2(kStep, 0.0)) - wall - f) / kStep;
        const glm::dvec2 fy = (wallPixel(p + glm::dvec2(0.0, kStep)) - wall - f) / kStep;
        const glm::dmat2 j(fx, fy);
        const double det = glm::determinant(j);
        // Folded or degenerate: the model has no single preimage here.
        if (!(std::abs(det) > 1e-12)) {
            return std::nullopt;
        }
        p -= glm::inverse(j) * f;
    }
    return std::nullopt;
}

PlanarScreenImage::PlanarScreenImage(const WallConfig& wall, PlanarModel model)
    : mWall(wall), mModel(model) {
    SPECULUM_CHECK(wall.screenType == ScreenType::Planar) << "PlanarScreenImage: planar walls only";
}

std::optional<glm::dvec3> PlanarScreenImage::screenPoint(const glm::dvec2& pixel) const {
    const glm::dvec2 q = mModel.wallPixel(pixel);
    if (!(q.x >= 0.0 && q.y >= 0.0 && q.x <= mWall.totalWidth() && q.y <= mWall.totalHeight())) {
        return std::nullopt; // off the screen
    }
    return planarWallPoint(mWall, q);
}

std::optional<glm::dvec2> PlanarScreenImage::pixelOf(const glm::dvec3& point) const {
    return mModel.projectorPixel(planarWallPixel(mWall, point));
}

Expected<glm::dmat3> fitHomographyDlt(const std::vector<glm::dvec2>& src,
                                      const std::vector<glm::dvec2>& dst,
                                      const std::vector<double>& weights) {
    if (src.size() != dst.size() || src.size() != weights.size()) {
        return makeError("fitHomographyDlt: " + std::to_string(src.size()) + " source, " +
                         std::to_string(dst.size()) + " destination points, " +
                         std::to_string(weights.size()) + " weights");
    }
    if (src.size() < 4) {
        return makeError("fitHomographyDlt: " + std::to_string(src.size()) +
                         " points, need at least 4");
    }
    for (size_t i = 0; i < src.size(); ++i) {
        if (!std::isfinite(src[i].x) || !std::isfinite(src[i].y) || !std::isfinite(dst[i].x) ||
            !std::isfinite(dst[i].y) || !(weights[i] > 0.0) || !std::isfinite(weights[i])) {
            return makeError("fitHomographyDlt: point " + std::to_string(i) +
                             " is not finite or has no positive weight");
        }
    }
    const glm::dmat3 ts = hartley(src, weights);
    const glm::dmat3 td = hartley(dst, weights);
    // Accumulated as A^T A (9x9, double): the point count does not bound the memory.
    Eigen::Matrix<double, 9, 9> ata = Eigen::Matrix<double, 9, 9>::Zero();
    for (size_t i = 0; i < src.size(); ++i) {
        const glm::dvec3 a = ts * glm::dvec3(src[i], 1.0);
        const glm::dvec3 b = td * glm::dvec3(dst[i], 1.0);
        Eigen::Matrix<double, 9, 1> r1, r2;
        r1 << 0, 0, 0, -b.z * a.x, -b.z * a.y, -b.z * a.z, b.y * a.x, b.y * a.y, b.y * a.z;
        r2 << b.z * a.x, b.z * a.y, b.z * a.z, 0, 0, 0, -b.x * a.x, -b.x * a.y, -b.x * a.z;
        ata += weights[i] * (r1 * r1.transpose() + r2 * r2.transpose());
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> eig(ata);
    const Eigen::VectorXd ev = eig.eigenvalues();
    // The null vector must be alone: a second (near-)zero eigenvalue means the points do not
    // fix the homography (collinear, or fewer than 4 distinct). Relative 1e-12 of the largest.
    constexpr double kRank = 1e-12;
    if (!(ev(1) > kRank * ev(8))) {
        return makeError("fitHomographyDlt: degenerate points (collinear or repeated)");
    }
    const Eigen::Matrix<double, 9, 1> hv = eig.eigenvectors().col(0);
    glm::dmat3 hn;
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
            hn[c][r] = hv(3 * r + c);
        }
    }
    glm::dmat3 h = glm::inverse(td) * hn * ts;
    if (!(std::abs(h[2][2]) > 0.0)) {
        return makeError("fitHomographyDlt: the fitted homography maps the origin to infinity");
    }
    return h / h[2][2];
}

Expected<PlanarFit> fitPlanarWarp(const WallConfig& wall, int tileId,
                                  const std::vector<PlanarCorrespondence>& correspondences) {
    SPECULUM_CHECK(wall.screenType == ScreenType::Planar && tileId >= 0 &&
                   tileId < wall.nodeCount())
        << "fitPlanarWarp: tile " << tileId << " (planar walls only)";
    const std::string who = "fitPlanarWarp: tile " + std::to_string(tileId) + ": ";
    // 8 homography and 2 x 15 polynomial unknowns: 50 points is the least that over-determines
    // them with margin.
    constexpr size_t kMinCorrespondences = 50;
    if (correspondences.size() < kMinCorrespondences) {
        return makeError(who + std::to_string(correspondences.size()) +
                         " correspondences, need at least " + std::to_string(kMinCorrespondences));
    }
    std::vector<glm::dvec2> src, dst;
    std::vector<double> w;
    for (const PlanarCorrespondence& c : correspondences) {
        src.push_back(c.projectorPixel);
        dst.push_back(c.wallPixel);
        w.push_back(c.weight);
    }
    auto dlt = fitHomographyDlt(src, dst, w);
    if (!dlt) {
        return makeError(who + dlt.error().message);
    }
    // Refinement on the transfer error in wall pixels; the DLT's algebraic error is not a
    // distance and weights the image unevenly.
    const glm::dmat3 h0 = dlt.value();
    double h[8] = {h0[0][0], h0[1][0], h0[2][0], h0[0][1], h0[1][1], h0[2][1], h0[0][2], h0[1][2]};
    ceres::Problem problem;
    for (const PlanarCorrespondence& c : correspondences) {
        problem.AddResidualBlock(
            new ceres::AutoDiffCostFunction<TransferCost, 2, 8>(
                new TransferCost{{c.projectorPixel.x, c.projectorPixel.y},
                                 {c.wallPixel.x, c.wallPixel.y},
                                 std::sqrt(c.weight)}),
            // A decode a few px off is an outlier; the lens's bend (< 1 % of the tile) is not.
            new ceres::HuberLoss(3.0), h);
    }
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_QR;
    so.max_num_iterations = 100;
    // Relative cost change 1e-12, parameter step 1e-12 relative: far below a warp's 1e-3 px.
    so.function_tolerance = 1e-12;
    so.parameter_tolerance = 1e-12;
    so.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    if (summary.termination_type != ceres::CONVERGENCE) {
        return makeError(who + "homography refinement did not converge after " +
                         std::to_string(summary.iterations.size()) + " iterations (" +
                         summary.message + ")");
    }
    PlanarFit out;
    out.model.width = wall.tileWidth;
    out.model.height = wall.tileHeight;
    glm::dmat3& H = out.model.homography;
    H[0][0] = h[0], H[1][0] = h[1], H[2][0] = h[2];
    H[0][1] = h[3], H[1][1] = h[4], H[2][1] = h[5];
    H[0][2] = h[6], H[1][2] = h[7], H[2][2] = 1.0;

    // The residual polynomial: weighted least squares of measured - homography, per axis.
    Eigen::Matrix<double, kTerms, kTerms> ata = Eigen::Matrix<double, kTerms, kTerms>::Zero();
    Eigen::Matrix<double, kTerms, 2> atb = Eigen::Matrix<double, kTerms, 2>::Zero();
    double sw = 0.0, sumH = 0.0;
    for (const PlanarCorrespondence& c : correspondences) {
        const auto m = monomials(c.projectorPixel, wall.tileWidth, wall.tileHeight);
        const Eigen::Map<const Eigen::Matrix<double, kTerms, 1>> mv(m.data());
        const glm::dvec2 r = c.wallPixel - applyHomography(H, c.projectorPixel);
        ata += c.weight * mv * mv.transpose();
        atb.col(0) += c.weight * r.x * mv;
        atb.col(1) += c.weight * r.y * mv;
        sw += c.weight;
        sumH += c.weight * glm::dot(r, r);
    }
    const Eigen::LDLT<Eigen::Matrix<double, kTerms, kTerms>> ldlt(ata);
    if (ldlt.info() != Eigen::Success) {
        return makeError(who + "the correspondences do not cover the image (residual fit "
                               "singular)");
    }
    const Eigen::Matrix<double, kTerms, 2> coeff = ldlt.solve(atb);
    for (int k = 0; k < kTerms; ++k) {
        out.model.residual[static_cast<size_t>(k)] = glm::dvec2(coeff(k, 0), coeff(k, 1));
    }
    double sum = 0.0;
    for (const PlanarCorrespondence& c : correspondences) {
        const glm::dvec2 d = c.wallPixel - out.model.wallPixel(c.projectorPixel);
        sum += c.weight * glm::dot(d, d);
    }
    out.homographyRmsPx = std::sqrt(sumH / sw);
    out.rmsPx = std::sqrt(sum / sw);
    const double wallW = wall.totalWidth(), wallH = wall.totalHeight();
    out.warp = planarWarpFrom(
        wall, tileId,
        [&](const glm::dvec2& p) -> std::optional<glm::dvec2> {
            const glm::dvec2 q = out.model.wallPixel(p);
            if (q.x < 0.0 || q.y < 0.0 || q.x > wallW || q.y > wallH) {
                return std::nullopt; // off the screen
            }
            return q;
        },
        display::FrustumEdge::Keep);
    for (int y = 0; y < out.warp.height; ++y) {
        for (int x = 0; x < out.warp.width; ++x) {
            const float* t = out.warp.at(x, y);
            if (t[2] > 0.0f) {
                ++out.litPixels;
                out.lostPixels += !(t[0] >= 0.0f && t[0] <= 1.0f && t[1] >= 0.0f && t[1] <= 1.0f);
            }
        }
    }
    return out;
}

} // namespace speculum::calibration

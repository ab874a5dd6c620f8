#include "homography.h"

#include <opencv2/core.hpp>

#include <array>
#include <cmath>
#include <sstream>

namespace speculum::test {

namespace {

// Singular-value ratio of the centred point scatter below which a point set counts as
// collinear: the points then fill a band a millionth as wide as it is long, so the component
// across the line is pure noise (and a homography is undetermined in that direction).
constexpr double kCollinearRatio = 1e-6;

// Second-smallest over largest singular value of the normalised 2N x 9 DLT system below which
// its null space is taken as (at least) two-dimensional: e.g. three of four points collinear.
// A well-spread configuration gives ~1e-2..1; exact degeneracies give ~1e-16 (rounding), so
// 1e-8 separates them with margin on both sides.
constexpr double kRankRatio = 1e-8;

// H(2,2) below this fraction of ||H||_F is treated as zero (the origin maps to infinity), so
// scaling by it would blow up rounding; such H are scaled to unit Frobenius norm instead.
constexpr double kTinyH22 = 1e-12;

// Mapped w below this fraction of |x| + |y| puts the point > 1e12 units away: no screen or
// camera coordinate is that large, so the caller has passed a point on the vanishing line.
constexpr double kMinW = 1e-12;

using Mat3 = std::array<std::array<double, 3>, 3>; // row-major [row][col]

Mat3 multiply(const Mat3& a, const Mat3& b) {
    Mat3 r{};
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            double s = 0.0;
            for (int k = 0; k < 3; ++k) {
                s += a[i][k] * b[k][j];
            }
            r[i][j] = s;
        }
    }
    return r;
}

struct Normalisation {
    glm::dvec2 centroid{0.0};
    double scale = 1.0;        // applied after centring
    double spreadRatio = 0.0;  // sigma_min / sigma_max of the centred points
    double meanDistance = 0.0; // before scaling
};

Normalisation analyse(const std::vector<glm::dvec2>& pts) {
    Normalisation n;
    for (const auto& p : pts) {
        n.centroid += p;
    }
    n.centroid /= static_cast<double>(pts.size());
    double sxx = 0.0;
    double sxy = 0.0;
    double syy = 0.0;
    for (const auto& p : pts) {
        glm::dvec2 q = p - n.centroid;
        n.meanDistance += glm::length(q);
        sxx += q.x * q.x;
        sxy += q.x * q.y;
        syy += q.y * q.y;
    }
    n.meanDistance /= static_cast<double>(pts.size());
    // Eigenvalues of the 2x2 scatter matrix in closed form; their square roots are the
    // singular values of the centred N x 2 point matrix.
    double half = 0.5 * (sxx + syy);
    double disc = std::sqrt(0.25 * (sxx - syy) * (sxx - syy) + sxy * sxy);
    double lMax = half + disc;
    double lMin = std::max(0.0, half - disc);
    n.spreadRatio = lMax > 0.0 ? std::sqrt(lMin / lMax) : 0.0;
    n.scale = n.meanDistance > 0.0 ? std::sqrt(2.0) / n.meanDistance : 1.0;
    return n;
}

Mat3 toMatrix(const Normalisation& n) {
    return Mat3{{{n.scale, 0.0, -n.scale * n.centroid.x},
                 {0.0, n.scale, -n.scale * n.centroid.y},
                 {0.0, 0.0, 1.0}}};
}

Mat3 inverseOf(const Normalisation& n) {
    return Mat3{
        {{1.0 / n.scale, 0.0, n.centroid.x}, {0.0, 1.0 / n.scale, n.centroid.y}, {0.0, 0.0, 1.0}}};
}

struct DltSolution {
    Mat3 h{};
    double rankRatio = 0.0; // sigma_8 / sigma_1
};

// Solves A h = 0 for the 2N x 9 DLT system in the given (already transformed) coordinates.
DltSolution solveDlt(const std::vector<glm::dvec2>& src, const std::vector<glm::dvec2>& dst,
                     const Mat3& tSrc, const Mat3& tDst) {
    auto transform = [](const Mat3& t, glm::dvec2 p) {
        return glm::dvec2(t[0][0] * p.x + t[0][1] * p.y + t[0][2],
                          t[1][0] * p.x + t[1][1] * p.y + t[1][2]);
    };
    // At least 9 rows so that the thin SVD still yields the whole right singular basis
    // (4 points give only 8 equations).
    int rows = std::max(9, static_cast<int>(2 * src.size()));
    cv::Mat a = cv::Mat::zeros(rows, 9, CV_64F);
    for (size_t i = 0; i < src.size(); ++i) {
        glm::dvec2 s = transform(tSrc, src[i]);
        glm::dvec2 d = transform(tDst, dst[i]);
        auto* r0 = a.ptr<double>(static_cast<int>(2 * i));
        auto* r1 = a.ptr<double>(static_cast<int>(2 * i + 1));
        const double row0[9] = {-s.x, -s.y, -1.0, 0.0, 0.0, 0.0, d.x * s.x, d.x * s.y, d.x};
        const double row1[9] = {0.0, 0.0, 0.0, -s.x, -s.y, -1.0, d.y * s.x, d.y * s.y, d.y};
        for (int c = 0; c < 9; ++c) {
            r0[c] = row0[c];
            r1[c] = row1[c];
        }
    }
    cv::Mat w;
    cv::Mat u;
    cv::Mat vt;
    cv::SVD::compute(a, w, u, vt, cv::SVD::MODIFY_A);
    DltSolution sol;
    double w0 = w.at<double>(0);
    sol.rankRatio = w0 > 0.0 ? w.at<double>(7) / w0 : 0.0;
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
            sol.h[r][c] = vt.at<double>(8, 3 * r + c);
        }
    }
    return sol;
}

} // namespace

Expected<glm::dmat3> fitHomography(const std::vector<glm::dvec2>& src,
                                   const std::vector<glm::dvec2>& dst,
                                   const HomographyOptions& options) {
    if (src.size() != dst.size()) {
        std::ostringstream msg;
        msg << "fitHomography: " << src.size() << " source points but " << dst.size()
            << " destination points";
        return makeError(msg.str());
    }
    if (src.size() < 4) {
        std::ostringstream msg;
        msg << "fitHomography: needs at least 4 correspondences, got " << src.size();
        return makeError(msg.str());
    }
    for (size_t i = 0; i < src.size(); ++i) {
        if (!std::isfinite(src[i].x) || !std::isfinite(src[i].y) || !std::isfinite(dst[i].x) ||
            !std::isfinite(dst[i].y)) {
            std::ostringstream msg;
            msg << "fitHomography: correspondence " << i << " is not finite (src " << src[i].x
                << "," << src[i].y << " dst " << dst[i].x << "," << dst[i].y << ")";
            return makeError(msg.str());
        }
    }
    Normalisation nSrc = analyse(src);
    Normalisation nDst = analyse(dst);
    double spread = std::min(nSrc.spreadRatio, nDst.spreadRatio);
    if (spread < kCollinearRatio) {
        std::ostringstream msg;
        msg << "fitHomography: points are (nearly) collinear (spread ratio " << spread << " < "
            << kCollinearRatio << " in the "
            << (nSrc.spreadRatio <= nDst.spreadRatio ? "source" : "destination") << " set)";
        return makeError(msg.str());
    }
    Mat3 tSrc = toMatrix(nSrc);
    Mat3 tDst = toMatrix(nDst);
    // Degeneracy is a property of the geometry, so it is judged on the well-conditioned
    // normalised system even when the caller asks for the unnormalised solution.
    DltSolution normalised = solveDlt(src, dst, tSrc, tDst);
    if (normalised.rankRatio < kRankRatio) {
        std::ostringstream msg;
        msg << "fitHomography: points are (nearly) collinear or otherwise degenerate (three or "
               "more on a line?): DLT singular value ratio "
            << normalised.rankRatio << " < " << kRankRatio;
        return makeError(msg.str());
    }
    Mat3 h{};
    if (options.normalize) {
        h = multiply(inverseOf(nDst), multiply(normalised.h, tSrc));
    } else {
        const Mat3 identity{{{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}}};
        h = solveDlt(src, dst, identity, identity).h;
    }
    double norm = 0.0;
    for (const auto& row : h) {
        for (double v : row) {
            norm += v * v;
        }
    }
    norm = std::sqrt(norm);
    double scale = std::abs(h[2][2]) > kTinyH22 * norm ? h[2][2] : norm;
    glm::dmat3 out(0.0);
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
            out[c][r] = h[r][c] / scale;
        }
    }
    for (int c = 0; c < 3; ++c) {
        for (int r = 0; r < 3; ++r) {
            if (!std::isfinite(out[c][r])) {
                return makeError("fitHomography: solution is not finite (degenerate input)");
            }
        }
    }
    return out;
}

glm::dvec2 applyHomography(const glm::dmat3& h, glm::dvec2 p) {
    glm::dvec3 q = h * glm::dvec3(p, 1.0);
    SPECULUM_CHECK(std::abs(q.z) > kMinW * (std::abs(q.x) + std::abs(q.y)) && q.z != 0.0)
        << "applyHomography: point (" << p.x << "," << p.y << ") maps to w = " << q.z
        << " (on or near the vanishing line)";
    return glm::dvec2(q.x / q.z, q.y / q.z);
}

} // namespace speculum::test

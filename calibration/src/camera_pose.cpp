#include "speculum/calibration/camera_pose.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <string>

namespace speculum::calibration {

namespace {

// Both pose solves run to convergence: relative cost change 1e-12 is far below what moves a warp
// (the RMS changes by 5e-13 of itself); parameters are of order 1e-3..1e3, so 1e-10 relative is
// below the rounding of a pixel.
ceres::Solver::Options poseSolverOptions(ceres::LinearSolverType solver, int maxIterations) {
    ceres::Solver::Options so;
    so.linear_solver_type = solver;
    so.max_num_iterations = maxIterations;
    so.function_tolerance = 1e-12;
    so.parameter_tolerance = 1e-10;
    so.gradient_tolerance = 1e-14;
    so.logging_type = ceres::SILENT;
    return so;
}

constexpr double kDegToRad = std::numbers::pi / 180.0;

// Row-major copy of a rotation (rows = the frame's axes in world coordinates), for the
// templated cost functions.
struct Mat3 {
    double m[3][3];
    explicit Mat3(const glm::dmat3& r) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                m[i][j] = r[j][i]; // glm is column-major: r[column][row]
            }
        }
    }
    template <typename T> void apply(const T* v, T* out) const {
        for (int i = 0; i < 3; ++i) {
            out[i] = T(m[i][0]) * v[0] + T(m[i][1]) * v[1] + T(m[i][2]) * v[2];
        }
    }
    template <typename T> void applyTransposed(const T* v, T* out) const {
        for (int i = 0; i < 3; ++i) {
            out[i] = T(m[0][i]) * v[0] + T(m[1][i]) * v[1] + T(m[2][i]) * v[2];
        }
    }
};

// Rotation by the axis-angle vector `w` (Rodrigues), acting on column vectors: the same
// convention as ceres::AngleAxisRotatePoint.
glm::dmat3 rotationFromVector(const glm::dvec3& w) {
    glm::dmat3 r(1.0);
    for (int i = 0; i < 3; ++i) {
        double e[3] = {0.0, 0.0, 0.0};
        e[i] = 1.0;
        double out[3];
        const double wv[3] = {w.x, w.y, w.z};
        ceres::AngleAxisRotatePoint(wv, e, out);
        r[i] = glm::dvec3(out[0], out[1], out[2]);
    }
    return r;
}

// The camera's lens as the adjustment sees it: one parameter block [f, k1, k2, cx, cy]
// (fx = f, fy = f * aspect), the rest fixed at the guess (camera_pose.h).
struct CameraLens {
    double aspect; // fy / fx
    double cx, cy; // the guess's (the first lens is fitted about it)
    double p1, p2;
};

double valueOf(double v) {
    return v;
}
template <typename T, int N> double valueOf(const ceres::Jet<T, N>& v) {
    return v.a;
}

// The lens model's forward map (speculum::distort) and its Jacobian d xd / d xn.
template <typename T>
void distortWithJacobian(const T& x, const T& y, const T& k1, const T& k2, double p1, double p2,
                         T xd[2], T j[4]) {
    const T r2 = x * x + y * y;
    const T radial = T(1.0) + k1 * r2 + k2 * r2 * r2;
    const T g = T(2.0) * k1 + T(4.0) * k2 * r2; // d radial / d(x, y) = g (x, y)
    xd[0] = x * radial + T(2.0 * p1) * x * y + T(p2) * (r2 + T(2.0) * x * x);
    xd[1] = y * radial + T(p1) * (r2 + T(2.0) * y * y) + T(2.0 * p2) * x * y;
    j[0] = radial + g * x * x + T(2.0 * p1) * y + T(6.0 * p2) * x; // d xd / d x
    j[1] = g * x * y + T(2.0 * p1) * x + T(2.0 * p2) * y;          // d xd / d y
    j[2] = g * x * y + T(2.0 * p1) * x + T(2.0 * p2) * y;          // d yd / d x
    j[3] = radial + g * y * y + T(6.0 * p1) * y + T(2.0 * p2) * x; // d yd / d y
}

// Undistorted normalised coordinates of `xd` with a free k1, k2: solved in double
// (speculum::undistort, which refuses past the valid radius), then one Newton step in T from
// that solution. From a converged point the step changes the value by rounding only and gives
// the implicit function's exact derivative, -J^-1 d(distort)/d(parameters).
template <typename T>
bool undistortT(const T xd[2], const T& k1, const T& k2, double p1, double p2, T xn[2]) {
    Distortion d;
    d.k1 = valueOf(k1);
    d.k2 = valueOf(k2);
    d.p1 = p1;
    d.p2 = p2;
    Expected<glm::dvec2> x0 = undistort(glm::dvec2(valueOf(xd[0]), valueOf(xd[1])), d);
    if (!x0) {
        return false;
    }
    const T x(x0->x), y(x0->y);
    T f[2], j[4];
    distortWithJacobian(x, y, k1, k2, p1, p2, f, j);
    const T det = j[0] * j[3] - j[1] * j[2];
    if (!(valueOf(det) > 0.0)) {
        return false; // folded: undistort would have refused
    }
    const T e0 = f[0] - xd[0], e1 = f[1] - xd[1];
    xn[0] = x - (j[3] * e0 - j[1] * e1) / det;
    xn[1] = y - (j[0] * e1 - j[2] * e0) / det;
    return true;
}

// One observation: camera pixel -> ray through the camera's lens -> where it leaves the
// sphere -> projected into the projector. Parameters: camera [rotation vector (3), position
// (3)], applied as R = rot(w) R0; the camera's lens [f, k1, k2, cx, cy] (constant unless the
// intrinsics are estimated); projector pose likewise; projector intrinsics
// [fx, fy, cx, cy, k1, k2] (p1, p2 kept).
struct ReprojectionCost {
    double pixel[2]; // camera pixel
    CameraLens lens;
    Mat3 cameraR0;
    Mat3 projectorR0;
    double p1, p2;
    double observed[2];
    double sqrtWeight;
    double centre[3];
    double radius;

    template <typename T>
    bool operator()(const T* camera, const T* cam, const T* pose, const T* in, T* residual) const {
        const T xd[2] = {(T(pixel[0]) - cam[3]) / cam[0],
                         (T(pixel[1]) - cam[4]) / (cam[0] * T(lens.aspect))};
        T xn[2];
        if (!undistortT(xd, cam[1], cam[2], lens.p1, lens.p2, xn)) {
            return false; // the lens has no ray there
        }
        const T norm = sqrt(xn[0] * xn[0] + xn[1] * xn[1] + T(1.0));
        const T rayT[3] = {xn[0] / norm, xn[1] / norm, T(1.0) / norm};
        const T minusW[3] = {-camera[0], -camera[1], -camera[2]};
        T r0[3];
        ceres::AngleAxisRotatePoint(minusW, rayT, r0);
        T d[3];
        cameraR0.applyTransposed(r0, d); // world direction: R0^T rot(-w) ray
        T o[3];
        for (int i = 0; i < 3; ++i) {
            o[i] = camera[3 + i] - T(centre[i]);
        }
        // |o + t d| = radius with |d| = 1: the larger root, the camera being inside.
        const T b = o[0] * d[0] + o[1] * d[1] + o[2] * d[2];
        const T c = o[0] * o[0] + o[1] * o[1] + o[2] * o[2] - T(radius * radius);
        const T disc = b * b - c;
        if (!(disc > T(0.0))) {
            return false; // the camera has left the sphere
        }
        const T t = -b + sqrt(disc);
        T rel[3];
        for (int i = 0; i < 3; ++i) {
            rel[i] = camera[3 + i] + t * d[i] - pose[3 + i];
        }
        T y[3];
        projectorR0.apply(rel, y);
        T xc[3];
        ceres::AngleAxisRotatePoint(pose, y, xc);
        if (!(xc[2] > T(0.0))) {
            return false;
        }
        const T x = xc[0] / xc[2];
        const T yy = xc[1] / xc[2];
        const T r2 = x * x + yy * yy;
        const T radial = T(1.0) + in[4] * r2 + in[5] * r2 * r2;
        const T xdp = x * radial + T(2.0 * p1) * x * yy + T(p2) * (r2 + T(2.0) * x * x);
        const T ydp = yy * radial + T(p1) * (r2 + T(2.0) * yy * yy) + T(2.0 * p2) * x * yy;
        residual[0] = T(sqrtWeight) * (in[0] * xdp + in[2] - T(observed[0]));
        residual[1] = T(sqrtWeight) * (in[1] * ydp + in[3] - T(observed[1]));
        return true;
    }
};

// A fiducial: its known dome point through the camera (pose and lens as adjusted).
struct FiducialCost {
    double point[3];
    Mat3 cameraR0;
    CameraLens lens;
    double observed[2];
    double invSigma;

    template <typename T> bool operator()(const T* camera, const T* cam, T* residual) const {
        T rel[3];
        for (int i = 0; i < 3; ++i) {
            rel[i] = T(point[i]) - camera[3 + i];
        }
        T y[3];
        cameraR0.apply(rel, y);
        T xc[3];
        ceres::AngleAxisRotatePoint(camera, y, xc);
        if (!(xc[2] > T(0.0))) {
            return false;
        }
        T xd[2], j[4];
        distortWithJacobian(xc[0] / xc[2], xc[1] / xc[2], cam[1], cam[2], lens.p1, lens.p2, xd, j);
        residual[0] = T(invSigma) * (cam[0] * xd[0] + cam[3] - T(observed[0]));
        residual[1] = T(invSigma) * (cam[0] * T(lens.aspect) * xd[1] + cam[4] - T(observed[1]));
        return true;
    }
};

// The gauge prior: a projector's pose near its nominal mount (see camera_pose.h).
struct MountPrior {
    double position0[3];
    double invRotationSigma;
    double invPositionSigma;

    template <typename T> bool operator()(const T* pose, T* residual) const {
        for (int i = 0; i < 3; ++i) {
            residual[i] = pose[i] * T(invRotationSigma);
            residual[3 + i] = (pose[3 + i] - T(position0[i])) * T(invPositionSigma);
        }
        return true;
    }
};

struct Unknowns {
    double camera[6];
    double lens[5]; // f, k1, k2, cx, cy

    std::vector<std::array<double, 6>> poses;
    std::vector<std::array<double, 6>> intrinsics;
};

// Weighted RMS (projector px, no robust loss) of the observations at `u`; infinite when one
// does not project.
double weightedRms(const std::vector<ReprojectionCost>& costs, const std::vector<int>& projector,
                   const Unknowns& u) {
    double sum = 0.0, weights = 0.0;
    for (size_t i = 0; i < costs.size(); ++i) {
        const auto j = static_cast<size_t>(projector[i]);
        double r[2];
        if (!costs[i](u.camera, u.lens, u.poses[j].data(), u.intrinsics[j].data(), r)) {
            return std::numeric_limits<double>::infinity();
        }
        const double w = costs[i].sqrtWeight * costs[i].sqrtWeight;
        sum += r[0] * r[0] + r[1] * r[1];
        weights += w;
    }
    return weights > 0.0 ? std::sqrt(sum / weights) : 0.0;
}

// A first lens for estimateIntrinsics, from the correspondences: each observation's dome point
// as its projector guess sees it, in the camera guess's frame, gives the undistorted radius r
// of its camera pixel, whose distance from the principal point is rho = f r (1 + k1 r^2 +
// k2 r^4), linear in (f, f k1, f k2). Least squares over the observations. The guesses' pose
// errors scatter it, but it starts a wide lens near the right shape: from no distortion the
// adjustment would have to pass through lenses that fold inside the image, where it stops.
// nullopt where the fit is degenerate or gives no positive focal length.
std::optional<std::array<double, 3>> radialLensFromProjectors(
    const DomeModel& dome, const ProjectorModel& cameraGuess, const CameraLens& lens,
    const std::vector<ProjectorModel>& projectorGuesses, const std::vector<ReprojectionCost>& costs,
    const std::vector<int>& costProjector) {
    double ata[3][3] = {}, atb[3] = {};
    for (size_t i = 0; i < costs.size(); ++i) {
        const ProjectorModel& p = projectorGuesses[static_cast<size_t>(costProjector[i])];
        const auto point =
            p.spherePoint(dome, glm::dvec2(costs[i].observed[0], costs[i].observed[1]));
        if (!point) {
            continue;
        }
        const glm::dvec3 xc = cameraGuess.pose().rotation * (*point - cameraGuess.pose().position);
        if (!(xc.z > 0.0)) {
            continue;
        }
        const double r = std::hypot(xc.x, xc.y) / xc.z;
        const double rho =
            std::hypot(costs[i].pixel[0] - lens.cx, (costs[i].pixel[1] - lens.cy) / lens.aspect);
        const double a[3] = {r, r * r * r, r * r * r * r * r};
        for (int j = 0; j < 3; ++j) {
            for (int k = 0; k < 3; ++k) {
                ata[j][k] += a[j] * a[k];
            }
            atb[j] += a[j] * rho;
        }
    }
    // Cramer's rule; a relative determinant this small means the radii do not span the model.
    auto det3 = [](const double m[3][3]) {
        return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
               m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
               m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    };
    const double det = det3(ata);
    constexpr double kMinRelativeDet = 1e-15;
    if (!(std::abs(det) > kMinRelativeDet * ata[0][0] * ata[1][1] * ata[2][2])) {
        return std::nullopt;
    }
    std::array<double, 3> x{};
    for (int c = 0; c < 3; ++c) {
        double m[3][3];
        for (int j = 0; j < 3; ++j) {
            for (int k = 0; k < 3; ++k) {
                m[j][k] = k == c ? atb[j] : ata[j][k];
            }
        }
        x[static_cast<size_t>(c)] = det3(m) / det;
    }
    if (!(x[0] > 0.0)) {
        return std::nullopt;
    }
    return std::array<double, 3>{x[0], x[1] / x[0], x[2] / x[0]};
}

std::string str(double v) {
    return std::to_string(v);
}

} // namespace

double rotationAngleDeg(const glm::dmat3& a, const glm::dmat3& b) {
    const glm::dmat3 r = b * glm::transpose(a);
    const double c = std::clamp((r[0][0] + r[1][1] + r[2][2] - 1.0) * 0.5, -1.0, 1.0);
    return std::acos(c) / kDegToRad;
}

Expected<CameraPoseEstimate> estimateCameraPose(const DomeModel& dome,
                                                const ProjectorModel& cameraGuess,
                                                const std::vector<ProjectorModel>& projectorGuesses,
                                                const std::vector<CameraObservation>& observations,
                                                const CameraPoseOptions& options) {
    const std::string fn = "estimateCameraPose: ";
    const int n = static_cast<int>(projectorGuesses.size());
    if (n == 0 || observations.empty()) {
        return makeError(fn + "no projectors or no observations");
    }
    const glm::dvec3 camPos = cameraGuess.pose().position;
    if (!(glm::length(camPos - dome.center) < dome.radius)) {
        return makeError(fn + "the camera guess at (" + str(camPos.x) + ", " + str(camPos.y) +
                         ", " + str(camPos.z) + ") is not inside the dome");
    }
    // An even subsample per projector (see maxObservationsPerProjector).
    std::vector<long> perProjector(static_cast<size_t>(n), 0);
    for (const CameraObservation& o : observations) {
        if (o.projector < 0 || o.projector >= n) {
            return makeError(fn + "observation of projector " + std::to_string(o.projector) +
                             " outside 0.." + std::to_string(n - 1));
        }
        if (!std::isfinite(o.cameraPixel.x) || !std::isfinite(o.cameraPixel.y) ||
            !std::isfinite(o.projectorPixel.x) || !std::isfinite(o.projectorPixel.y) ||
            !(o.weight > 0.0) || !std::isfinite(o.weight)) {
            return makeError(fn + "an observation of projector " + std::to_string(o.projector) +
                             " is not finite or has no positive weight");
        }
        ++perProjector[static_cast<size_t>(o.projector)];
    }
    const long cap = std::max(1, options.maxObservationsPerProjector);
    std::vector<long> seen(static_cast<size_t>(n), 0);
    const Mat3 cameraR0(cameraGuess.pose().rotation);
    const Intrinsics& ci = cameraGuess.intrinsics();
    const CameraLens lens{ci.fy / ci.fx, ci.cx, ci.cy, cameraGuess.distortion().p1,
                          cameraGuess.distortion().p2};
    std::vector<ReprojectionCost> costs;
    std::vector<int> costProjector;
    for (const CameraObservation& o : observations) {
        const auto j = static_cast<size_t>(o.projector);
        const long stride = (perProjector[j] + cap - 1) / cap;
        if (seen[j]++ % stride != 0) {
            continue;
        }
        Expected<Ray> ray = cameraGuess.pixelRay(o.cameraPixel);
        if (!ray) {
            continue; // the camera's lens has no ray there: nothing to adjust with
        }
        const ProjectorModel& p = projectorGuesses[j];
        ReprojectionCost c{{o.cameraPixel.x, o.cameraPixel.y},
                           lens,
                           cameraR0,
                           Mat3(p.pose().rotation),
                           p.distortion().p1,
                           p.distortion().p2,
                           {o.projectorPixel.x, o.projectorPixel.y},
                           std::sqrt(o.weight),
                           {dome.center.x, dome.center.y, dome.center.z},
                           dome.radius};
        costs.push_back(c);
        costProjector.push_back(o.projector);
    }
    for (int j = 0; j < n; ++j) {
        // 12 unknowns per projector; far fewer observations cannot pin them.
        constexpr long kMinPerProjector = 50;
        if (perProjector[static_cast<size_t>(j)] < kMinPerProjector) {
            return makeError(fn + "projector " + std::to_string(j) + " has " +
                             std::to_string(perProjector[static_cast<size_t>(j)]) +
                             " observations, need at least " + std::to_string(kMinPerProjector));
        }
    }

    Unknowns u;
    u.camera[0] = u.camera[1] = u.camera[2] = 0.0;
    u.camera[3] = camPos.x;
    u.camera[4] = camPos.y;
    u.camera[5] = camPos.z;
    u.lens[0] = ci.fx;
    u.lens[1] = cameraGuess.distortion().k1;
    u.lens[2] = cameraGuess.distortion().k2;
    u.lens[3] = ci.cx;
    u.lens[4] = ci.cy;
    for (const ProjectorModel& p : projectorGuesses) {
        const glm::dvec3 pos = p.pose().position;
        u.poses.push_back({0.0, 0.0, 0.0, pos.x, pos.y, pos.z});
        const Intrinsics& in = p.intrinsics();
        u.intrinsics.push_back({in.fx, in.fy, in.cx, in.cy, p.distortion().k1, p.distortion().k2});
    }
    CameraPoseEstimate out{cameraGuess, projectorGuesses, 0.0, 0.0, 0.0, 0, 0};
    out.observations = static_cast<long>(costs.size());
    out.initialRmsPx = weightedRms(costs, costProjector, u);
    if (options.estimateIntrinsics) {
        // Start from the fitted lens where it explains the data better than the guess's.
        if (auto first = radialLensFromProjectors(dome, cameraGuess, lens, projectorGuesses, costs,
                                                  costProjector)) {
            Unknowns fitted = u;
            fitted.lens[0] = (*first)[0];
            fitted.lens[1] = (*first)[1];
            fitted.lens[2] = options.estimateK2 ? (*first)[2] : u.lens[2];
            const double rms = weightedRms(costs, costProjector, fitted);
            if (rms < out.initialRmsPx) {
                u = fitted;
                out.initialRmsPx = rms;
            }
        }
    }
    if (!std::isfinite(out.initialRmsPx)) {
        return makeError(fn + "at the camera guess some dome points fall behind their projector: "
                              "the guess is too far off (or the projector guesses are)");
    }

    ceres::Problem problem;
    for (size_t i = 0; i < costs.size(); ++i) {
        const auto j = static_cast<size_t>(costProjector[i]);
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<ReprojectionCost, 2, 6, 5, 6, 6>(
                                     new ReprojectionCost(costs[i])),
                                 new ceres::HuberLoss(options.robustScalePx), u.camera, u.lens,
                                 u.poses[j].data(), u.intrinsics[j].data());
    }
    for (int j = 0; j < n; ++j) {
        const glm::dvec3 pos = projectorGuesses[static_cast<size_t>(j)].pose().position;
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<MountPrior, 6, 6>(new MountPrior{
                                     {pos.x, pos.y, pos.z},
                                     1.0 / (options.projectorRotationSigmaDeg * kDegToRad),
                                     1.0 / options.projectorPositionSigmaM}),
                                 nullptr, u.poses[static_cast<size_t>(j)].data());
    }
    // Fiducials: known points through the camera. Checked at the guess so a wrong one is named.
    constexpr double kMinFiducialSigmaPx = 0.01;
    const double invSigma = 1.0 / std::max(options.fiducialSigmaPx, kMinFiducialSigmaPx);
    std::vector<FiducialCost> fiducials;
    for (size_t k = 0; k < options.fiducials.size(); ++k) {
        const DomeFiducial& f = options.fiducials[k];
        // 5 % of the radius: a units or frame mistake, as fitProjectorModel's test.
        constexpr double kOffSphere = 0.05;
        if (std::abs(glm::length(f.domePoint - dome.center) - dome.radius) >
            kOffSphere * dome.radius) {
            return makeError(fn + "fiducial " + std::to_string(k) + " is not on the dome");
        }
        if (!cameraGuess.project(f.domePoint)) {
            return makeError(fn + "fiducial " + std::to_string(k) +
                             " is behind the camera guess (the guess is too far off)");
        }
        fiducials.push_back(FiducialCost{{f.domePoint.x, f.domePoint.y, f.domePoint.z},
                                         cameraR0,
                                         lens,
                                         {f.cameraPixel.x, f.cameraPixel.y},
                                         invSigma});
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<FiducialCost, 2, 6, 5>(
                                     new FiducialCost(fiducials.back())),
                                 nullptr, u.camera, u.lens);
    }
    if (!options.estimateIntrinsics) {
        problem.SetParameterBlockConstant(u.lens);
    } else {
        std::vector<int> fixed;
        if (!options.estimateK2) {
            fixed.push_back(2);
        }
        if (!options.estimatePrincipalPoint) {
            fixed.push_back(3);
            fixed.push_back(4);
        }
        if (!fixed.empty()) {
            problem.SetManifold(u.lens, new ceres::SubsetManifold(5, fixed));
        }
    }
    ceres::Solver::Options so =
        poseSolverOptions(ceres::DENSE_NORMAL_CHOLESKY, options.maxIterations);
    so.num_threads = 2;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    out.iterations = static_cast<int>(summary.iterations.size());
    if (summary.termination_type != ceres::CONVERGENCE) {
        return makeError(fn + "no convergence after " + std::to_string(out.iterations) +
                         " iterations (" + summary.message + "); RMS " + str(out.initialRmsPx) +
                         " px at the guess");
    }
    out.rmsPx = weightedRms(costs, costProjector, u);
    if (!fiducials.empty()) {
        double sum = 0.0;
        for (const FiducialCost& f : fiducials) {
            double r[2] = {0.0, 0.0};
            f(u.camera, u.lens, r);
            sum += (r[0] * r[0] + r[1] * r[1]) / (invSigma * invSigma);
        }
        out.fiducialRmsPx = std::sqrt(sum / static_cast<double>(fiducials.size()));
    }
    if (!(out.rmsPx <= options.maxRmsPx)) {
        return makeError(fn + "converged to an inconsistent rig: RMS " + str(out.rmsPx) +
                         " px (at most " + str(options.maxRmsPx) + " px expected; " +
                         str(out.initialRmsPx) +
                         " px at the guess): the camera guess is too far off");
    }
    Intrinsics cameraIn = ci;
    Distortion cameraDist = cameraGuess.distortion();
    if (options.estimateIntrinsics) {
        const double ratio = std::max(1.0, options.maxFocalRatio);
        if (!(u.lens[0] >= ci.fx / ratio && u.lens[0] <= ci.fx * ratio)) {
            return makeError(fn + "adjusted camera focal length " + str(u.lens[0]) +
                             " px is outside " + str(ci.fx / ratio) + ".." + str(ci.fx * ratio) +
                             " (the guess's " + str(ci.fx) + " px / x " + str(ratio) +
                             "): the intrinsics guess is too far off");
        }
        cameraIn.fx = u.lens[0];
        cameraIn.fy = u.lens[0] * lens.aspect;
        cameraIn.cx = u.lens[3];
        cameraIn.cy = u.lens[4];
        if (!(cameraIn.cx > 0.0 && cameraIn.cx < ci.width && cameraIn.cy > 0.0 &&
              cameraIn.cy < ci.height)) {
            return makeError(fn + "adjusted camera principal point (" + str(cameraIn.cx) + ", " +
                             str(cameraIn.cy) + ") is outside the image");
        }
        cameraDist.k1 = u.lens[1];
        cameraDist.k2 = u.lens[2];
        // Every image corner must still have a ray, or the adjusted lens folds inside the
        // image: no physical lens.
        for (const glm::dvec2 c :
             {glm::dvec2(-0.5, -0.5), glm::dvec2(ci.width - 0.5, -0.5),
              glm::dvec2(-0.5, ci.height - 0.5), glm::dvec2(ci.width - 0.5, ci.height - 0.5)}) {
            const glm::dvec2 xd((c.x - cameraIn.cx) / cameraIn.fx,
                                (c.y - cameraIn.cy) / cameraIn.fy);
            if (!undistort(xd, cameraDist)) {
                return makeError(fn + "adjusted camera lens k1 " + str(cameraDist.k1) + ", k2 " +
                                 str(cameraDist.k2) +
                                 " folds inside the image: the intrinsics guess is too far off");
            }
        }
    }
    out.camera =
        ProjectorModel(cameraIn, cameraDist,
                       Pose{rotationFromVector(glm::dvec3(u.camera[0], u.camera[1], u.camera[2])) *
                                cameraGuess.pose().rotation,
                            glm::dvec3(u.camera[3], u.camera[4], u.camera[5])});
    for (int j = 0; j < n; ++j) {
        const auto k = static_cast<size_t>(j);
        const ProjectorModel& g = projectorGuesses[k];
        const auto& q = u.poses[k];
        const auto& in = u.intrinsics[k];
        Intrinsics intr = g.intrinsics();
        intr.fx = in[0];
        intr.fy = in[1];
        intr.cx = in[2];
        intr.cy = in[3];
        if (!(intr.fx > 0.0) || !(intr.fy > 0.0)) {
            return makeError(fn + "projector " + std::to_string(j) +
                             ": adjusted focal length not positive");
        }
        Distortion dist = g.distortion();
        dist.k1 = in[4];
        dist.k2 = in[5];
        out.projectors[k] = ProjectorModel(
            intr, dist,
            Pose{rotationFromVector(glm::dvec3(q[0], q[1], q[2])) * g.pose().rotation,
                 glm::dvec3(q[3], q[4], q[5])});
    }
    return out;
}

Expected<CameraPoseEstimate> estimatePlanarCameraPose(const ProjectorModel& cameraGuess,
                                                      const std::vector<DomeFiducial>& fiducials,
                                                      const CameraPoseOptions& options) {
    const std::string fn = "estimatePlanarCameraPose: ";
    if (static_cast<int>(fiducials.size()) < kMinPlanarFiducials) {
        return makeError(fn + std::to_string(fiducials.size()) +
                         " fiducial(s); a planar wall's "
                         "camera pose needs at least " +
                         std::to_string(kMinPlanarFiducials) +
                         " marked wall points seen by the camera (e.g. the screen's corners)");
    }
    for (size_t k = 0; k < fiducials.size(); ++k) {
        const DomeFiducial& f = fiducials[k];
        if (!std::isfinite(f.domePoint.x) || !std::isfinite(f.domePoint.y) ||
            !std::isfinite(f.domePoint.z) || !std::isfinite(f.cameraPixel.x) ||
            !std::isfinite(f.cameraPixel.y)) {
            return makeError(fn + "fiducial " + std::to_string(k) + " is not finite");
        }
        if (!cameraGuess.project(f.domePoint)) {
            return makeError(fn + "fiducial " + std::to_string(k) +
                             " is behind the camera guess (the guess is too far off)");
        }
    }
    // Three points (nearly) on one line leave the pose a rotation about that line short: the
    // largest triangle must span more than 1e-4 of the squared spread (a marked rectangle's is
    // ~0.5 of it; rounding of a metre-scale wall is ~1e-16).
    double spread = 0.0, largest = 0.0;
    for (size_t a = 0; a < fiducials.size(); ++a) {
        for (size_t b = a + 1; b < fiducials.size(); ++b) {
            const glm::dvec3 ab = fiducials[b].domePoint - fiducials[a].domePoint;
            spread = std::max(spread, glm::dot(ab, ab));
            for (size_t c = b + 1; c < fiducials.size(); ++c) {
                const glm::dvec3 ac = fiducials[c].domePoint - fiducials[a].domePoint;
                largest = std::max(largest, glm::length(glm::cross(ab, ac)));
            }
        }
    }
    constexpr double kMinTriangle = 1e-4;
    if (!(largest > kMinTriangle * spread)) {
        return makeError(fn + "the fiducials lie (nearly) on one line: mark points that span "
                              "the wall in both directions");
    }
    const Intrinsics& ci = cameraGuess.intrinsics();
    const Mat3 cameraR0(cameraGuess.pose().rotation);
    const CameraLens lens{ci.fy / ci.fx, ci.cx, ci.cy, cameraGuess.distortion().p1,
                          cameraGuess.distortion().p2};
    double camera[6] = {0.0,
                        0.0,
                        0.0,
                        cameraGuess.pose().position.x,
                        cameraGuess.pose().position.y,
                        cameraGuess.pose().position.z};
    double cam[5] = {ci.fx, cameraGuess.distortion().k1, cameraGuess.distortion().k2, ci.cx, ci.cy};
    // As estimateCameraPose's: a noise-free simulation would otherwise give infinite weight.
    constexpr double kMinFiducialSigmaPx = 0.01;
    const double invSigma = 1.0 / std::max(options.fiducialSigmaPx, kMinFiducialSigmaPx);
    std::vector<FiducialCost> costs;
    ceres::Problem problem;
    for (const DomeFiducial& f : fiducials) {
        costs.push_back(FiducialCost{{f.domePoint.x, f.domePoint.y, f.domePoint.z},
                                     cameraR0,
                                     lens,
                                     {f.cameraPixel.x, f.cameraPixel.y},
                                     invSigma});
        problem.AddResidualBlock(
            new ceres::AutoDiffCostFunction<FiducialCost, 2, 6, 5>(new FiducialCost(costs.back())),
            nullptr, camera, cam);
    }
    problem.SetParameterBlockConstant(cam);
    auto rms = [&] {
        double sum = 0.0;
        for (const FiducialCost& c : costs) {
            double r[2] = {0.0, 0.0};
            if (!c(camera, cam, r)) {
                return std::numeric_limits<double>::infinity();
            }
            sum += (r[0] * r[0] + r[1] * r[1]) / (invSigma * invSigma);
        }
        return std::sqrt(sum / static_cast<double>(costs.size()));
    };
    CameraPoseEstimate out{
        cameraGuess, {}, rms(), 0.0, 0.0, 0, static_cast<long>(fiducials.size())};
    const ceres::Solver::Options so = poseSolverOptions(ceres::DENSE_QR, options.maxIterations);
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    out.iterations = static_cast<int>(summary.iterations.size());
    if (summary.termination_type != ceres::CONVERGENCE) {
        return makeError(fn + "no convergence after " + std::to_string(out.iterations) +
                         " iterations (" + summary.message + "); fiducial RMS " +
                         str(out.initialRmsPx) + " px at the guess");
    }
    out.rmsPx = out.fiducialRmsPx = rms();
    if (!(out.rmsPx <= options.maxRmsPx)) {
        return makeError(fn + "converged with the fiducials " + str(out.rmsPx) +
                         " px RMS off (at most " + str(options.maxRmsPx) + " px expected; " +
                         str(out.initialRmsPx) +
                         " px at the guess): a fiducial is misplaced, or the guess too far off");
    }
    out.camera =
        ProjectorModel(ci, cameraGuess.distortion(),
                       Pose{rotationFromVector(glm::dvec3(camera[0], camera[1], camera[2])) *
                                cameraGuess.pose().rotation,
                            glm::dvec3(camera[3], camera[4], camera[5])});
    return out;
}

} // namespace speculum::calibration

#include "speculum/calibration/dome_fit.h"

#include "speculum/display/dome_projection.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <string>

namespace speculum::calibration {

namespace {

constexpr int kParams = 12; // rotation vector (3), position (3), fx, fy, cx, cy, k1, k2
using Params = std::array<double, kParams>;
using Matrix = std::array<std::array<double, kParams>, kParams>;

constexpr int kMinCorrespondences = 20;
// Iterations including rejected (re-damped) trials.
constexpr int kMaxIterations = 300;
constexpr double kRelativeStep = 1e-10;
// With decoded (noisy) correspondences the cost creeps down by ~1e-10 relative per step near
// the minimum; 1e-9 of the cost is a 5e-10 relative change of the RMS, nothing a warp shows.
constexpr double kRelativeDecrease = 1e-9;
// In a long, narrow valley (a narrow-field projector: position, focal length and rotation
// nearly trade off) LM can creep for hundreds of steps at a larger relative decrease. A step
// that moves the weighted RMS by less than 1e-7 px is converged too: 300 such steps together
// move it by 3e-5 px, far below the decoder's ~0.01 px.
constexpr double kRmsDecreasePx = 1e-7;
// Central differences on parameters of order one: truncation ~h^2 = 1e-12, rounding of
// pixel values (~1e3 px * 1e-16) / h ~ 1e-10 px per unit; both far below what moves the fit.
constexpr double kJacobianStep = 1e-6;
// A measured dome point comes from triangulation against this sphere: 5% off is no
// measurement error but a units (mm vs m) or frame mistake.
constexpr double kDomeTolerance = 0.05;
constexpr int kCell = 16; // residual cell size in projector pixels

std::string str(double v) {
    return std::to_string(v);
}

// Rotation by the axis-angle vector `w` (Rodrigues), as the matrix acting on column vectors.
glm::dmat3 rotationFromVector(const glm::dvec3& w) {
    const double angle = glm::length(w);
    if (angle == 0.0) {
        return glm::dmat3(1.0);
    }
    const glm::dvec3 k = w / angle;
    const double c = std::cos(angle);
    const double s = std::sin(angle);
    glm::dmat3 r;
    for (int i = 0; i < 3; ++i) {
        glm::dvec3 e(0.0);
        e[i] = 1.0;
        r[i] = e * c + glm::cross(k, e) * s + k * glm::dot(k, e) * (1.0 - c); // column i
    }
    return r;
}

// The optimiser works on parameters scaled to order one (radians, dome radii, nominal focal
// lengths), so one step size, one damping and one relative-step test fit all of them.
struct Parameterisation {
    glm::dmat3 rotation0;
    double lengthScale;
    double fScale;
    Intrinsics intrinsics0;
    Distortion distortion0;

    Params initial(const ProjectorModel& m) const {
        const Intrinsics& in = m.intrinsics();
        const glm::dvec3 p = m.pose().position / lengthScale;
        return {0.0,
                0.0,
                0.0,
                p.x,
                p.y,
                p.z,
                in.fx / fScale,
                in.fy / fScale,
                in.cx / fScale,
                in.cy / fScale,
                m.distortion().k1,
                m.distortion().k2};
    }
    Pose pose(const Params& q) const {
        // Relative to the initial rotation, never composed step by step: no drift away from
        // orthonormality over the iterations.
        return Pose{rotationFromVector(glm::dvec3(q[0], q[1], q[2])) * rotation0,
                    glm::dvec3(q[3], q[4], q[5]) * lengthScale};
    }
    Intrinsics intrinsics(const Params& q) const {
        Intrinsics in = intrinsics0;
        in.fx = q[6] * fScale;
        in.fy = q[7] * fScale;
        in.cx = q[8] * fScale;
        in.cy = q[9] * fScale;
        return in;
    }
    Distortion distortion(const Params& q) const {
        Distortion d = distortion0;
        d.k1 = q[10];
        d.k2 = q[11];
        return d;
    }
};

// Projection for the optimiser: like ProjectorModel::project, without the valid-radius test
// (iterates may pass through models that fold; the final one is checked) and without building
// a model per evaluation.
struct Projector {
    Pose pose;
    Intrinsics in;
    Distortion d;
    std::optional<glm::dvec2> operator()(const glm::dvec3& world) const {
        const glm::dvec3 c = pose.rotation * (world - pose.position);
        if (!(c.z > 0.0)) {
            return std::nullopt;
        }
        const glm::dvec2 xd = distort(glm::dvec2(c.x, c.y) / c.z, d);
        return glm::dvec2(in.fx * xd.x + in.cx, in.fy * xd.y + in.cy);
    }
};

// Weighted residuals, 2 per used correspondence; false when a point does not project.
bool residuals(const Parameterisation& par, const Params& q,
               const std::vector<DomeCorrespondence>& used, std::vector<double>& out) {
    const Projector project{par.pose(q), par.intrinsics(q), par.distortion(q)};
    out.resize(used.size() * 2);
    for (size_t i = 0; i < used.size(); ++i) {
        auto px = project(used[i].domePoint);
        if (!px) {
            return false;
        }
        const double s = std::sqrt(used[i].weight);
        out[2 * i] = s * (px->x - used[i].projectorPixel.x);
        out[2 * i + 1] = s * (px->y - used[i].projectorPixel.y);
    }
    return true;
}

double sumSquares(const std::vector<double>& r) {
    double s = 0.0;
    for (double v : r) {
        s += v * v;
    }
    return s;
}

// Solves a x = b by Gaussian elimination with partial pivoting; nullopt when singular.
std::optional<Params> solve(Matrix a, Params b) {
    for (int col = 0; col < kParams; ++col) {
        int pivot = col;
        for (int r = col + 1; r < kParams; ++r) {
            if (std::abs(a[r][col]) > std::abs(a[pivot][col])) {
                pivot = r;
            }
        }
        if (!(std::abs(a[pivot][col]) > 0.0)) {
            return std::nullopt;
        }
        std::swap(a[col], a[pivot]);
        std::swap(b[col], b[pivot]);
        for (int r = col + 1; r < kParams; ++r) {
            const double f = a[r][col] / a[col][col];
            for (int c = col; c < kParams; ++c) {
                a[r][c] -= f * a[col][c];
            }
            b[r] -= f * b[col];
        }
    }
    Params x{};
    for (int r = kParams - 1; r >= 0; --r) {
        double s = b[r];
        for (int c = r + 1; c < kParams; ++c) {
            s -= a[r][c] * x[c];
        }
        x[r] = s / a[r][r];
    }
    return x;
}

double norm(const Params& p) {
    double s = 0.0;
    for (double v : p) {
        s += v * v;
    }
    return std::sqrt(s);
}

bool finite(const glm::dvec2& v) {
    return std::isfinite(v.x) && std::isfinite(v.y);
}
bool finite(const glm::dvec3& v) {
    return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

} // namespace

double reprojectionRmsPx(const ProjectorModel& model,
                         const std::vector<DomeCorrespondence>& correspondences) {
    double sum = 0.0;
    double weights = 0.0;
    for (const DomeCorrespondence& c : correspondences) {
        if (!(c.weight > 0.0)) {
            continue;
        }
        auto px = model.project(c.domePoint);
        if (!px) {
            return std::numeric_limits<double>::infinity();
        }
        const glm::dvec2 d = *px - c.projectorPixel;
        sum += c.weight * glm::dot(d, d);
        weights += c.weight;
    }
    return weights > 0.0 ? std::sqrt(sum / weights) : std::numeric_limits<double>::quiet_NaN();
}

namespace {

// The correspondences with positive weight, each checked against the image and the sphere.
Expected<std::vector<DomeCorrespondence>>
usableCorrespondences(const std::vector<DomeCorrespondence>& correspondences,
                      const ProjectorModel& initial, const DomeModel& dome) {
    const Intrinsics& in0 = initial.intrinsics();
    std::vector<DomeCorrespondence> used;
    for (size_t i = 0; i < correspondences.size(); ++i) {
        const DomeCorrespondence& c = correspondences[i];
        const std::string which = "fitProjectorModel: correspondence " + std::to_string(i);
        if (!finite(c.projectorPixel) || !finite(c.domePoint) || !std::isfinite(c.weight)) {
            return makeError(which + " is not finite");
        }
        if (c.weight < 0.0) {
            return makeError(which + " has negative weight " + str(c.weight));
        }
        if (c.weight == 0.0) {
            continue;
        }
        if (!initial.contains(c.projectorPixel)) {
            return makeError(which + " has projector pixel (" + str(c.projectorPixel.x) + ", " +
                             str(c.projectorPixel.y) + ") outside the " +
                             std::to_string(in0.width) + "x" + std::to_string(in0.height) +
                             " image");
        }
        const double r = glm::length(c.domePoint - dome.center);
        if (std::abs(r - dome.radius) > kDomeTolerance * dome.radius) {
            return makeError(which + " is " + str(r) + " m from the dome centre, radius " +
                             str(dome.radius) + " m (units or frame mistake?)");
        }
        used.push_back(c);
    }
    if (used.size() < static_cast<size_t>(kMinCorrespondences)) {
        return makeError("fitProjectorModel: " + std::to_string(used.size()) +
                         " correspondences with positive weight, need at least " +
                         std::to_string(kMinCorrespondences));
    }
    return used;
}

using Jacobian = std::vector<std::array<double, kParams>>;

// Central differences of the residuals at q, one row per residual.
Status residualJacobian(const Parameterisation& par, const Params& q,
                        const std::vector<DomeCorrespondence>& used, Jacobian& jac) {
    std::vector<double> rPlus;
    std::vector<double> rMinus;
    for (int k = 0; k < kParams; ++k) {
        Params qp = q;
        Params qm = q;
        qp[k] += kJacobianStep;
        qm[k] -= kJacobianStep;
        if (!residuals(par, qp, used, rPlus) || !residuals(par, qm, used, rMinus)) {
            return makeError("fitProjectorModel: a dome point crosses behind the projector "
                             "during the fit (initial model too far off?)");
        }
        for (size_t i = 0; i < jac.size(); ++i) {
            jac[i][k] = (rPlus[i] - rMinus[i]) / (2.0 * kJacobianStep);
        }
    }
    return {};
}

// Gauss-Newton normal equations J^T J and J^T r.
void normalEquations(const Jacobian& jac, const std::vector<double>& r, Matrix& jtj, Params& jtr) {
    jtj = Matrix{};
    jtr = Params{};
    for (size_t i = 0; i < jac.size(); ++i) {
        for (int a = 0; a < kParams; ++a) {
            jtr[a] += jac[i][a] * r[i];
            for (int b = 0; b < kParams; ++b) {
                jtj[a][b] += jac[i][a] * jac[i][b];
            }
        }
    }
}

// Where Levenberg-Marquardt stands: the parameters, their residuals and cost, the damping.
struct LmState {
    Params q;
    std::vector<double> r;
    double cost = 0.0;
    double lambda = 1e-3;
};

// Damps the normal equations until a step lowers the cost and takes it; each trial counts
// towards the iteration cap (`iteration` is advanced per rejected trial). Returns whether the
// fit has converged: the accepted step or decrease was tiny, or not even a vanishing step lowers
// the cost. False with `iteration` at the cap when no step was found.
Expected<bool> dampedStep(const Parameterisation& par, const std::vector<DomeCorrespondence>& used,
                          double totalWeight, const Matrix& jtj, const Params& jtr, LmState& s,
                          int& iteration) {
    for (; iteration < kMaxIterations; ++iteration) {
        Matrix damped = jtj;
        for (int a = 0; a < kParams; ++a) {
            damped[a][a] += s.lambda * jtj[a][a];
        }
        Params rhs;
        for (int a = 0; a < kParams; ++a) {
            rhs[a] = -jtr[a];
        }
        auto step = solve(damped, rhs);
        if (!step) {
            return makeError("fitProjectorModel: normal equations are singular (the "
                             "correspondences do not constrain the model)");
        }
        Params next = s.q;
        for (int a = 0; a < kParams; ++a) {
            next[a] += (*step)[a];
        }
        // The parameters are of order one (focal lengths are), so the relative test is well
        // defined even where the rotation vector is still zero.
        const bool tinyStep = norm(*step) < kRelativeStep * norm(s.q);
        std::vector<double> rNext;
        const bool projects = residuals(par, next, used, rNext);
        const double nextCost = projects ? sumSquares(rNext) : HUGE_VAL;
        if (nextCost < s.cost) {
            // rms^2 = cost / W, so d rms = d cost / (2 rms W) = d cost / (2 sqrt(cost W)).
            const bool tinyDecrease =
                s.cost - nextCost < kRelativeDecrease * s.cost ||
                (s.cost - nextCost) / (2.0 * std::sqrt(s.cost * totalWeight)) < kRmsDecreasePx;
            s.q = next;
            s.r = std::move(rNext);
            s.cost = nextCost;
            s.lambda = std::max(s.lambda * 0.1, 1e-12);
            return tinyStep || tinyDecrease || s.cost == 0.0;
        }
        if (tinyStep) {
            // Even a vanishing step cannot lower the cost: the minimum, to rounding.
            return true;
        }
        s.lambda *= 10.0;
    }
    return false;
}

// Levenberg-Marquardt from the initial parameters to convergence (see kRelativeStep,
// kRelativeDecrease, kRmsDecreasePx), or an error after kMaxIterations trials.
Expected<Params> minimiseReprojection(const Parameterisation& par, const ProjectorModel& initial,
                                      const std::vector<DomeCorrespondence>& used) {
    double totalWeight = 0.0;
    for (const DomeCorrespondence& c : used) {
        totalWeight += c.weight;
    }
    LmState s;
    s.q = par.initial(initial);
    if (!residuals(par, s.q, used, s.r)) {
        return makeError("fitProjectorModel: a dome point is behind the initial projector");
    }
    s.cost = sumSquares(s.r);

    Jacobian jac(s.r.size());
    Matrix jtj{};
    Params jtr{};
    bool converged = s.cost == 0.0;
    for (int iteration = 0; iteration < kMaxIterations && !converged; ++iteration) {
        if (Status st = residualJacobian(par, s.q, used, jac); !st) {
            return st.error();
        }
        normalEquations(jac, s.r, jtj, jtr);
        auto stepped = dampedStep(par, used, totalWeight, jtj, jtr, s, iteration);
        if (!stepped) {
            return stepped.error();
        }
        converged = stepped.value();
    }
    if (!converged) {
        return makeError("fitProjectorModel: no convergence in " + std::to_string(kMaxIterations) +
                         " iterations (rms " + str(std::sqrt(s.cost / totalWeight)) +
                         " px weighted)");
    }
    return s.q;
}

} // namespace

Expected<ProjectorModel> fitProjectorModel(const std::vector<DomeCorrespondence>& correspondences,
                                           const ProjectorModel& initial, const DomeModel& dome) {
    auto used = usableCorrespondences(correspondences, initial, dome);
    if (!used) {
        return used.error();
    }
    const Intrinsics& in0 = initial.intrinsics();
    const Parameterisation par{initial.pose().rotation, dome.radius, 0.5 * (in0.fx + in0.fy), in0,
                               initial.distortion()};
    auto q = minimiseReprojection(par, initial, used.value());
    if (!q) {
        return q.error();
    }
    const Intrinsics in = par.intrinsics(q.value());
    if (!(in.fx > 0.0) || !(in.fy > 0.0)) {
        return makeError("fitProjectorModel: fitted focal length not positive");
    }
    ProjectorModel fitted(in, par.distortion(q.value()), par.pose(q.value()));
    for (const DomeCorrespondence& c : used.value()) {
        if (!fitted.project(c.domePoint)) {
            return makeError("fitProjectorModel: fitted distortion (k1 " +
                             str(fitted.distortion().k1) + ", k2 " + str(fitted.distortion().k2) +
                             ") folds back inside the data");
        }
    }
    return fitted;
}

namespace {

// The fit's residual (measured dome point minus the model's), weighted-averaged over
// kCell x kCell projector pixels.
struct ResidualCells {
    int cellsX = 0;
    int cellsY = 0;
    std::vector<glm::dvec3> offset;
    // Distance (in cells, Chebyshev) to the nearest cell with data; -1 = not reached (yet).
    std::vector<int> distance;

    size_t index(int x, int y) const { return static_cast<size_t>(y) * cellsX + x; }

    // Bilinear between cell centres, clamped at the outer half cells.
    glm::dvec3 offsetAt(int px, int py) const {
        const double fx = std::clamp((px + 0.5) / kCell - 0.5, 0.0, double(cellsX - 1));
        const double fy = std::clamp((py + 0.5) / kCell - 0.5, 0.0, double(cellsY - 1));
        const int x0 = std::min(int(fx), cellsX - 1);
        const int y0 = std::min(int(fy), cellsY - 1);
        const int x1 = std::min(x0 + 1, cellsX - 1);
        const int y1 = std::min(y0 + 1, cellsY - 1);
        const double tx = fx - x0;
        const double ty = fy - y0;
        auto cell = [&](int x, int y) { return offset[index(x, y)]; };
        return (1.0 - ty) * ((1.0 - tx) * cell(x0, y0) + tx * cell(x1, y0)) +
               ty * ((1.0 - tx) * cell(x0, y1) + tx * cell(x1, y1));
    }

    // Whether the cell of projector pixel (px, py) has data or a neighbour with data.
    bool supported(int px, int py) const {
        const int d =
            distance[index(std::min(px / kCell, cellsX - 1), std::min(py / kCell, cellsY - 1))];
        return d >= 0 && d <= 1;
    }
};

ResidualCells averageResiduals(const ProjectorModel& model, const DomeModel& dome, int w, int h,
                               const std::vector<DomeCorrespondence>& correspondences) {
    ResidualCells cells;
    cells.cellsX = (w + kCell - 1) / kCell;
    cells.cellsY = (h + kCell - 1) / kCell;
    const size_t cellCount = static_cast<size_t>(cells.cellsX) * cells.cellsY;
    cells.offset.assign(cellCount, glm::dvec3(0.0));
    cells.distance.assign(cellCount, -1);
    std::vector<double> weight(cellCount, 0.0);
    for (const DomeCorrespondence& c : correspondences) {
        if (!(c.weight > 0.0)) {
            continue;
        }
        // The whole sphere, not just the screen: a correspondence right at the rim still gets
        // a residual even if the model puts it a hair below.
        auto p = model.spherePoint(dome, c.projectorPixel);
        if (!p) {
            continue; // the model cannot say where this pixel lands: no residual to learn
        }
        // contains() held (fitProjectorModel checked), so the cell is in range after clamping
        // the -0.5 border into the first cell.
        const int cx =
            std::clamp(int(std::floor((c.projectorPixel.x + 0.5) / kCell)), 0, cells.cellsX - 1);
        const int cy =
            std::clamp(int(std::floor((c.projectorPixel.y + 0.5) / kCell)), 0, cells.cellsY - 1);
        const size_t k = cells.index(cx, cy);
        cells.offset[k] += c.weight * (c.domePoint - *p);
        weight[k] += c.weight;
    }
    for (size_t k = 0; k < cellCount; ++k) {
        if (weight[k] > 0.0) {
            cells.offset[k] /= weight[k];
            cells.distance[k] = 0;
        }
    }
    return cells;
}

// Fills the cells without data outwards ring by ring with the mean of the already-filled
// neighbours, so the bilinear upsampling has a value everywhere and the confidence test a
// distance. Without any data the offsets stay zero.
void fillEmptyCells(ResidualCells& cells) {
    for (int ring = 1;; ++ring) {
        std::vector<size_t> filled;
        std::vector<glm::dvec3> values;
        for (int y = 0; y < cells.cellsY; ++y) {
            for (int x = 0; x < cells.cellsX; ++x) {
                if (cells.distance[cells.index(x, y)] >= 0) {
                    continue;
                }
                glm::dvec3 sum(0.0);
                int n = 0;
                for (int dy = -1; dy <= 1; ++dy) {
                    for (int dx = -1; dx <= 1; ++dx) {
                        const int nx = x + dx;
                        const int ny = y + dy;
                        if (nx < 0 || ny < 0 || nx >= cells.cellsX || ny >= cells.cellsY) {
                            continue;
                        }
                        const size_t nk = cells.index(nx, ny);
                        if (cells.distance[nk] >= 0 && cells.distance[nk] < ring) {
                            sum += cells.offset[nk];
                            ++n;
                        }
                    }
                }
                if (n > 0) {
                    filled.push_back(cells.index(x, y));
                    values.push_back(sum / double(n));
                }
            }
        }
        if (filled.empty()) {
            return; // everything reached
        }
        for (size_t i = 0; i < filled.size(); ++i) {
            cells.offset[filled[i]] = values[i];
            cells.distance[filled[i]] = ring;
        }
    }
}

// Every projector pixel of `out.warp`: the model's dome point plus the residual, through the
// eye into out.rigFrustum's tile; counts confident and extrapolated pixels into `out`.
void fillWarpTable(const ProjectorModel& model, const DomeModel& dome, const ResidualCells& cells,
                   DomeFit& out) {
    const glm::dmat4 clipFromRig = out.rigFrustum.projection * out.rigFrustum.view;
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int y = 0; y < out.warp.height; ++y) {
        for (int x = 0; x < out.warp.width; ++x) {
            float* t = out.warp.at(x, y);
            t[0] = t[1] = nan;
            t[2] = 0.0f;
            auto p = model.screenPoint(dome, glm::dvec2(x, y));
            if (!p) {
                continue; // off the dome: black, as display::domeProjection
            }
            // Back onto the sphere: the offsets are chords between nearby dome points, their
            // average is a hair inside it.
            const glm::dvec3 q =
                dome.center + dome.radius * glm::normalize(*p + cells.offsetAt(x, y) - dome.center);
            if (!dome.onScreen(q)) {
                continue;
            }
            const glm::dvec4 clip = clipFromRig * glm::dvec4(q, 1.0);
            if (!(clip.w > 0.0)) {
                continue;
            }
            const double u = 0.5 * (clip.x / clip.w + 1.0);
            const double v = 0.5 * (1.0 - clip.y / clip.w);
            t[0] = static_cast<float>(u);
            t[1] = static_cast<float>(v);
            // The same edge allowance as display::domeProjection: the frustum bounds a sampled
            // patch.
            constexpr double kEdge = 1e-3;
            const bool inside = u > -kEdge && u < 1.0 + kEdge && v > -kEdge && v < 1.0 + kEdge;
            // Pixels the camera never saw still show content: the fitted model is physical
            // (pose, lens) and holds across the whole image, while black there would leave a
            // dark patch on the screen. They are counted apart, so reports can say how much
            // of the table is extrapolated.
            t[2] = inside ? 1.0f : 0.0f;
            out.confidentPixels += inside;
            out.extrapolatedPixels += inside && !cells.supported(x, y);
        }
    }
}

} // namespace

Expected<DomeFit> fitDomeWarp(const WallConfig& wall, int tileId,
                              const std::vector<DomeCorrespondence>& correspondences,
                              const ProjectorModel& initial) {
    SPECULUM_CHECK(wall.screenType == ScreenType::Dome) << "fitDomeWarp: not a dome wall";
    const DomeModel dome = makeDomeModel(wall);
    auto fitted = fitProjectorModel(correspondences, initial, dome);
    if (!fitted) {
        return makeError("fitDomeWarp: tile " + std::to_string(tileId) + ": " +
                         fitted.error().message);
    }
    const ProjectorModel& model = *fitted;
    auto projection = display::domeProjection(wall, tileId, model);
    if (!projection) {
        return makeError("fitDomeWarp: " + projection.error().message);
    }
    ResidualCells cells =
        averageResiduals(model, dome, wall.tileWidth, wall.tileHeight, correspondences);
    fillEmptyCells(cells);
    DomeFit out{model,
                reprojectionRmsPx(model, correspondences),
                std::move(projection->warp),
                projection->rigFrustum,
                0,
                0};
    fillWarpTable(model, dome, cells, out);
    return out;
}

} // namespace speculum::calibration

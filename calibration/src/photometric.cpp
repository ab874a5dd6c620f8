#include "speculum/calibration/photometric.h"

#include "speculum/calibration/eye_view.h"
#include "speculum/common/check.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <limits>
#include <optional>
#include <sstream>

namespace speculum::calibration {

namespace {

double smoothstep01(double t) {
    t = std::clamp(t, 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

// Whether projector k lights screen point x.
bool lights(const ScreenImage& k, const glm::dvec3& x) {
    const auto p = k.pixelOf(x);
    return p && k.contains(*p);
}

// Which sides of projector k's image (left, right, top, bottom) hand its light over to
// another projector: just beyond that side, on x's row or column, another projector lights the
// screen. A side beyond which nothing lights the screen (the lit area's outer edge: a planar
// wall's top and bottom, where every overlap ends) needs no ramp, and counting it made every
// overlap's weights go to 0 together there, a 0/0 whose ratio turned within a projector pixel
// (seam steps of 15 % at the planar wall's edges with a 1024² camera).
struct HandOver {
    bool side[4] = {true, true, true, true};
};

HandOver handOver(const ScreenImages& projectors, size_t k, const glm::dvec2& p) {
    const ScreenImage& img = *projectors[k];
    const double w = img.width(), h = img.height();
    // Half a pixel beyond the image's edge (its edge is at -0.5 and size - 0.5).
    const glm::dvec2 beyond[4] = {{-1.0, p.y}, {w, p.y}, {p.x, -1.0}, {p.x, h}};
    HandOver out;
    for (int s = 0; s < 4; ++s) {
        const auto q = img.screenPoint(beyond[s]);
        bool lit = false;
        for (size_t j = 0; q && j < projectors.size() && !lit; ++j) {
            if (j != k) {
                const auto pj = projectors[j]->pixelOf(*q);
                lit = pj && projectors[j]->contains(*pj);
            }
        }
        out.side[s] = lit;
    }
    return out;
}

// Distance on the screen from `x` (projector pixel `p` of k) to the nearest side of k's image
// that hands over (`sides`), less `insetPx` pixels, metres, to first order: the pixel distance
// times the pixel's footprint along that axis; infinite when no side hands over.
double edgeDistanceM(const ScreenImage& k, const glm::dvec2& p, const HandOver& sides,
                     double insetPx = 0.0) {
    const double w = k.width(), h = k.height();
    constexpr double kNone = std::numeric_limits<double>::infinity();
    auto axis = [&](bool lo, bool hi, double c, double size) {
        const double d = std::min(lo ? c + 0.5 : kNone, hi ? size - 0.5 - c : kNone);
        return d == kNone ? kNone : std::max(0.0, d - insetPx);
    };
    const double ex = axis(sides.side[0], sides.side[1], p.x, w);
    const double ey = axis(sides.side[2], sides.side[3], p.y, h);
    // Footprint by a one-pixel step towards the image's interior, where the lens has rays.
    auto footprint = [&](const glm::dvec2& step) {
        const auto a = k.screenPoint(p);
        const auto b = k.screenPoint(p + step);
        return a && b ? glm::length(*b - *a) : 0.0;
    };
    const double dx =
        ex == kNone ? kNone : ex * footprint(glm::dvec2(p.x < 0.5 * w ? 1.0 : -1.0, 0.0));
    const double dy =
        ey == kNone ? kNone : ey * footprint(glm::dvec2(0.0, p.y < 0.5 * h ? 1.0 : -1.0));
    return std::min(dx, dy);
}

glm::dvec3 pixelOf(const ImageRGBF& img, size_t i) {
    return glm::dvec3(img.pixels[i * 3], img.pixels[i * 3 + 1], img.pixels[i * 3 + 2]);
}

} // namespace

std::vector<double> blendWeights(const ScreenImages& projectors, const glm::dvec3& x,
                                 const BlendOptions& options) {
    SPECULUM_CHECK(options.rampWidthM > 0.0) << "blendWeights: ramp width " << options.rampWidthM;
    std::vector<double> w(projectors.size(), 0.0);
    std::vector<double> dist(projectors.size(), 0.0);
    std::vector<char> covers(projectors.size(), 0);
    std::vector<glm::dvec2> pixel(projectors.size());
    std::vector<HandOver> sides(projectors.size());
    int covering = 0;
    for (size_t k = 0; k < projectors.size(); ++k) {
        const auto p = projectors[k]->pixelOf(x);
        if (p && projectors[k]->contains(*p)) {
            covers[k] = 1;
            ++covering;
            pixel[k] = *p;
        }
    }
    for (size_t k = 0; k < projectors.size(); ++k) {
        if (covers[k]) {
            // Alone, k takes all the light whatever its distances.
            sides[k] = covering > 1 ? handOver(projectors, k, pixel[k]) : HandOver{};
            dist[k] = edgeDistanceM(*projectors[k], pixel[k], sides[k]);
        }
    }
    // A projector's light fades to black over its outermost half pixel (the image reconstructs
    // bilinearly between pixel centres, black beyond), so where another projector covers, k's
    // ramp ends at its outermost pixel centres: its last pixels then carry no share they cannot
    // show. Near a notch tip the other projector is near its own border too, and insetting both
    // would leave a dark 0/0 patch; the inset fades in with the others' distance over a quarter
    // of a ramp. Over half a ramp (the first version) the edge pixels kept up to 0.17 of their
    // share 2-4 px from the tips, and half of that is a step where the image ends inside the
    // other's (at the rig's 1024^2 camera, 3 camera px per projector px, seam p99 1.12 %; now
    // 0.72 %). Shorter fades leave more of the tip itself to the 0/0 (max at a 384^2 camera:
    // half a ramp 3.09 %, a quarter 3.33 %, an eighth 3.75 %).
    constexpr double kInsetPx = 0.5;
    constexpr double kInsetFade = 0.25;
    double sum = 0.0;
    for (size_t k = 0; k < projectors.size(); ++k) {
        if (!covers[k]) {
            continue;
        }
        double d = dist[k];
        if (covering > 1 && std::isfinite(d)) {
            double other = 0.0;
            for (size_t j = 0; j < projectors.size(); ++j) {
                if (j != k && covers[j]) {
                    other = std::max(other, dist[j]);
                }
            }
            const double g = smoothstep01(other / (kInsetFade * options.rampWidthM));
            const double inset = edgeDistanceM(*projectors[k], pixel[k], sides[k], kInsetPx);
            d -= g * (d - inset);
        }
        w[k] = smoothstep01(d / options.rampWidthM);
        sum += w[k];
    }
    // Below this every covering projector is within rounding of its border: the 0/0 of a
    // coverage edge, where the covering projectors share equally (the limit along the edge
    // itself when they meet it alike).
    constexpr double kZeroSum = 1e-12;
    for (size_t k = 0; k < w.size(); ++k) {
        if (sum > kZeroSum) {
            w[k] /= sum;
        } else {
            w[k] = covers[k] ? 1.0 / covering : 0.0;
        }
    }
    return w;
}

std::vector<double> blendWeights(const std::vector<ProjectorModel>& projectors,
                                 const DomeModel& dome, const glm::dvec3& x,
                                 const BlendOptions& options) {
    return blendWeights(domeScreenImages(projectors, dome), x, options);
}

std::vector<float> alphaMap(const ScreenImages& projectors, int j, const BlendOptions& options) {
    SPECULUM_CHECK(j >= 0 && j < static_cast<int>(projectors.size()))
        << "alphaMap: projector " << j;
    const ScreenImage& p = *projectors[static_cast<size_t>(j)];
    const int width = p.width(), height = p.height();
    std::vector<float> alpha(static_cast<size_t>(width) * static_cast<size_t>(height), 0.0f);
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            if (auto pt = p.screenPoint(glm::dvec2(x, y))) {
                alpha[static_cast<size_t>(y) * width + x] = static_cast<float>(
                    blendWeights(projectors, *pt, options)[static_cast<size_t>(j)]);
            }
        }
    }
    return alpha;
}

std::vector<float> alphaMap(const std::vector<ProjectorModel>& projectors, const DomeModel& dome,
                            int j, const BlendOptions& options) {
    return alphaMap(domeScreenImages(projectors, dome), j, options);
}

Expected<GammaFit> fitGamma(const std::vector<double>& drive, const std::vector<double>& response) {
    SPECULUM_CHECK(drive.size() == response.size())
        << "fitGamma: " << drive.size() << " drives, " << response.size() << " responses";
    std::vector<std::pair<double, double>> s;
    for (size_t i = 0; i < drive.size(); ++i) {
        if (drive[i] > 0.0 && std::isfinite(response[i])) {
            s.emplace_back(drive[i], response[i]);
        }
    }
    if (s.size() < 3) {
        return makeError("fitGamma: " + std::to_string(s.size()) +
                         " usable samples (drive > 0), need 3");
    }
    // Start from the log-log slope of the mid-grey samples, which is close for any power law.
    double num = 0.0, den = 0.0;
    for (const auto& [d, t] : s) {
        if (d < 1.0 && t > 1e-3) {
            num += std::log(d) * std::log(t);
            den += std::log(d) * std::log(d);
        }
    }
    GammaFit fit;
    fit.gamma = den > 0.0 ? std::clamp(num / den, 0.3, 5.0) : 2.2;
    // Gauss-Newton on r_i = d_i^g - t_i; the step is exact to 1e-10 long before 100 steps on
    // any monotone ramp.
    constexpr double kStepTolerance = 1e-10;
    constexpr int kMaxIterations = 100;
    for (fit.iterations = 1; fit.iterations <= kMaxIterations; ++fit.iterations) {
        double jtj = 0.0, jtr = 0.0;
        for (const auto& [d, t] : s) {
            const double v = std::pow(d, fit.gamma);
            const double jac = v * std::log(d);
            jtj += jac * jac;
            jtr += jac * (v - t);
        }
        if (!(jtj > 0.0)) {
            return makeError("fitGamma: the ramp has no slope information (all drives 1)");
        }
        const double step = jtr / jtj;
        fit.gamma = std::clamp(fit.gamma - step, 0.1, 10.0);
        if (std::abs(step) < kStepTolerance) {
            double ss = 0.0;
            for (const auto& [d, t] : s) {
                ss += (std::pow(d, fit.gamma) - t) * (std::pow(d, fit.gamma) - t);
            }
            fit.rmsResidual = std::sqrt(ss / static_cast<double>(s.size()));
            return fit;
        }
    }
    return makeError("fitGamma: no convergence in " + std::to_string(kMaxIterations) +
                     " Gauss-Newton steps (gamma " + std::to_string(fit.gamma) + ")");
}

std::vector<float> inverseGammaLut(double gamma) {
    SPECULUM_CHECK(gamma > 0.0 && std::isfinite(gamma)) << "inverseGammaLut: gamma " << gamma;
    const int n = display::ColourCorrection::kTransferSize;
    std::vector<float> lut(static_cast<size_t>(n));
    for (int i = 0; i < n; ++i) {
        const double t = static_cast<double>(i) / (n - 1);
        // Both terms rise with t, so their minimum does: monotone, and bounded in slope.
        lut[static_cast<size_t>(i)] = static_cast<float>(
            std::clamp(std::min(std::pow(t, 1.0 / gamma), kMaxInverseSlope * t), 0.0, 1.0));
    }
    return lut;
}

std::vector<float> inverseTransferLut(double gamma, const std::vector<double>& drive,
                                      const std::vector<double>& response) {
    SPECULUM_CHECK(gamma > 0.0 && drive.size() == response.size())
        << "inverseTransferLut: gamma " << gamma << ", " << drive.size() << " drives";
    std::vector<std::pair<double, double>> ratio; // (d, t / d^gamma), d ascending
    for (size_t i = 0; i < drive.size(); ++i) {
        if (drive[i] > 0.0 && response[i] > 0.0) {
            ratio.emplace_back(drive[i], response[i] / std::pow(drive[i], gamma));
        }
    }
    std::sort(ratio.begin(), ratio.end());
    auto ratioAt = [&](double d) {
        if (ratio.empty()) {
            return 1.0;
        }
        if (d <= ratio.front().first) {
            return ratio.front().second;
        }
        for (size_t i = 1; i < ratio.size(); ++i) {
            if (d <= ratio[i].first) {
                const double f = (d - ratio[i - 1].first) / (ratio[i].first - ratio[i - 1].first);
                return (1.0 - f) * ratio[i - 1].second + f * ratio[i].second;
            }
        }
        return ratio.back().second;
    };
    // The forward curve on a grid four times finer than the LUT, made monotone by a running
    // maximum (noise can dent it) and normalised to end at 1.
    constexpr int kForward = 4 * display::ColourCorrection::kTransferSize;
    std::vector<double> f(kForward + 1);
    for (int i = 0; i <= kForward; ++i) {
        const double d = static_cast<double>(i) / kForward;
        f[static_cast<size_t>(i)] = std::pow(d, gamma) * ratioAt(d);
        if (i > 0) {
            f[static_cast<size_t>(i)] =
                std::max(f[static_cast<size_t>(i)], f[static_cast<size_t>(i - 1)]);
        }
    }
    for (double& v : f) {
        v /= f.back();
    }
    const int n = display::ColourCorrection::kTransferSize;
    std::vector<float> lut(static_cast<size_t>(n));
    size_t j = 0;
    for (int i = 0; i < n; ++i) {
        const double t = static_cast<double>(i) / (n - 1);
        while (j + 1 < f.size() && f[j + 1] < t) {
            ++j;
        }
        // Linear between the forward samples j and j + 1 that bracket t.
        double d = static_cast<double>(j) / kForward;
        if (j + 1 < f.size() && f[j + 1] > f[j]) {
            d += std::clamp((t - f[j]) / (f[j + 1] - f[j]), 0.0, 1.0) / kForward;
        }
        lut[static_cast<size_t>(i)] =
            static_cast<float>(std::clamp(std::min(d, kMaxInverseSlope * t), 0.0, 1.0));
        if (i > 0) {
            lut[static_cast<size_t>(i)] =
                std::max(lut[static_cast<size_t>(i)], lut[static_cast<size_t>(i - 1)]);
        }
    }
    return lut;
}

Expected<double> fitCameraResponse(const ImageRGBF& full, const ImageRGBF& half, double floorDn) {
    SPECULUM_CHECK(full.pixels.size() == half.pixels.size())
        << "fitCameraResponse: frames of different sizes";
    // Below saturation by a margin of noise and rounding.
    constexpr double kSaturatedDn = 250.0;
    std::vector<double> logs;
    for (size_t i = 0; i < full.pixels.size(); ++i) {
        const double a = full.pixels[i], b = half.pixels[i];
        if (a < kSaturatedDn && b > floorDn && a > b) {
            logs.push_back(std::log(a / b));
        }
    }
    if (logs.size() < 100) {
        return makeError("fitCameraResponse: " + std::to_string(logs.size()) +
                         " usable pixel values (unsaturated at full exposure, above " +
                         std::to_string(floorDn) + " DN at half), need 100");
    }
    // The median is robust to the noise of dark pixels, where log ratios scatter most.
    std::nth_element(logs.begin(), logs.begin() + static_cast<std::ptrdiff_t>(logs.size() / 2),
                     logs.end());
    return std::log(2.0) / logs[logs.size() / 2];
}

Expected<double> measureCameraResponse(PhotometricRig& rig, int projectorCount) {
    SPECULUM_CHECK(projectorCount > 0) << "measureCameraResponse: " << projectorCount;
    SPECULUM_TRY(rig.showFlat(
        std::vector<glm::dvec3>(static_cast<size_t>(projectorCount), glm::dvec3(0.6))));
    auto full = rig.capture(1.0);
    SPECULUM_TRY(full);
    auto half = rig.capture(0.5);
    SPECULUM_TRY(half);
    auto g = fitCameraResponse(*full, *half);
    if (!g) {
        return makeError("measureCameraResponse: " + g.error().message);
    }
    return g;
}

LinearisedCameraSource::LinearisedCameraSource(CameraSource& inner, double gamma)
    : mInner(inner), mGamma(gamma) {
    SPECULUM_CHECK(gamma > 0.0 && std::isfinite(gamma))
        << "LinearisedCameraSource: gamma " << gamma;
}

Expected<GreyImage> LinearisedCameraSource::capture() {
    auto img = mInner.capture();
    SPECULUM_TRY(img);
    for (float& v : img->pixels) {
        v = static_cast<float>(255.0 * std::pow(std::clamp(v / 255.0f, 0.0f, 1.0f), mGamma));
    }
    return img;
}

std::string LinearisedCameraSource::describe() const {
    return mInner.describe() + ", linearised (response gamma " + std::to_string(mGamma) + ")";
}

SimulatedPhotometricRig::SimulatedPhotometricRig(const SimRig& rig, const SimMapping& mapping)
    : mRig(rig), mMapping(mapping) {}

Status SimulatedPhotometricRig::showFlat(const std::vector<glm::dvec3>& drives) {
    SPECULUM_CHECK(drives.size() == mRig.trueProjectors.size())
        << "SimulatedPhotometricRig::showFlat: " << drives.size() << " drives";
    mImages.clear();
    for (size_t j = 0; j < drives.size(); ++j) {
        const Intrinsics& in = mRig.trueProjectors[j].intrinsics();
        // The simulator's images are the light an ideal sRGB projector would emit: a drive
        // d is that light's sRGB encode, so decode it.
        glm::dvec3 v;
        for (int c = 0; c < 3; ++c) {
            const double d = std::clamp(drives[j][c], 0.0, 1.0);
            v[c] = 255.0 * (d <= 0.04045 ? d / 12.92 : std::pow((d + 0.055) / 1.055, 2.4));
        }
        ImageRGBF img{in.width, in.height,
                      std::vector<float>(static_cast<size_t>(in.width) * in.height * 3)};
        for (size_t k = 0; k < img.pixels.size(); ++k) {
            img.pixels[k] = static_cast<float>(v[static_cast<int>(k % 3)]);
        }
        mImages.push_back(std::move(img));
    }
    return {};
}

Expected<ImageRGBF> SimulatedPhotometricRig::capture(double exposure) {
    if (mImages.empty()) {
        return makeError("SimulatedPhotometricRig::capture: nothing shown yet");
    }
    return renderCameraViewRgb(mRig, mMapping, mImages, mFrame++, exposure);
}

std::string luminanceGradientProblem(double gradientPerM) {
    if (std::isfinite(gradientPerM) && gradientPerM >= 0.0 &&
        gradientPerM <= kMaxLuminanceGradientPerM) {
        return {};
    }
    std::ostringstream why;
    why << "not a number in [0, " << kMaxLuminanceGradientPerM << "]";
    return why.str();
}

std::string PhotometricResult::summary() const {
    std::ostringstream s;
    s << std::fixed << std::setprecision(4) << "camera response gamma " << cameraGamma
      << "; target black " << targetBlack << " DN (linearised)\n";
    s << "luminance target: falls by at most " << std::setprecision(3) << gradientPerM
      << " per metre; it keeps " << std::setprecision(1) << 100.0 * targetOverReachable
      << " % of the reachable white (mean over the lit cells); "
      << (targetConverged ? "converged in " : "NOT converged (the bound holds only in part) after ")
      << targetSweeps << (targetSweeps == 1 ? " sweep\n" : " sweeps\n") << std::setprecision(4);
    s << "projector | gamma R G B | fit rms | primaries (columns R G B, green row sums to 1)\n";
    for (size_t j = 0; j < projectors.size(); ++j) {
        const auto& p = projectors[j];
        s << j << " | " << p.gamma.r << " " << p.gamma.g << " " << p.gamma.b << " | "
          << std::max({p.gammaRms.r, p.gammaRms.g, p.gammaRms.b}) << " |";
        for (int r = 0; r < 3; ++r) {
            s << " [" << p.primaries[0][r] << " " << p.primaries[1][r] << " " << p.primaries[2][r]
              << "]";
        }
        s << "\n";
    }
    return s.str();
}

namespace {

struct Grid {
    int stride = 1, width = 0, height = 0; // camera pixels per cell, cells
    std::vector<size_t> cameraIndex;       // per cell: its camera pixel
    std::vector<glm::dvec3> points;        // dome point, NaN where none
};

// Linearised colour frame: captured at `exposure`, and where a channel saturates, again at a
// quarter of it (an HDR merge of two exposures).
Expected<ImageRGBF> captureLinear(PhotometricRig& rig, double cameraGamma, double exposure = 1.0) {
    auto a = rig.capture(exposure);
    SPECULUM_TRY(a);
    constexpr double kSaturatedDn = 250.0; // as fitCameraResponse
    auto lin = [&](double dn) { return 255.0 * std::pow(std::max(dn, 0.0) / 255.0, cameraGamma); };
    bool saturated = false;
    for (float v : a->pixels) {
        saturated = saturated || v >= kSaturatedDn;
    }
    ImageRGBF out = a.value();
    std::optional<ImageRGBF> low;
    if (saturated) {
        auto b = rig.capture(exposure / 4.0);
        SPECULUM_TRY(b);
        low = std::move(b.value());
    }
    for (size_t i = 0; i < out.pixels.size(); ++i) {
        out.pixels[i] = static_cast<float>(
            (low && a->pixels[i] >= kSaturatedDn ? 4.0 * lin(low->pixels[i]) : lin(a->pixels[i])) /
            exposure);
    }
    return out;
}

// Mean over the valid cells of a (2r+1)^2 box around each valid cell: the camera's noise
// (1 DN a frame is ~0.5 % of a ramp's top) would otherwise become pixel-scale blotches in the
// attenuation, and the luminance target's minimum would follow the noise down. Separable, so
// two passes of running sums.
void boxSmooth(std::vector<double>& f, const std::vector<char>& valid, int w, int h, int r) {
    std::vector<double> sum(f.size(), 0.0), count(f.size(), 0.0);
    std::vector<double> tmpSum(f.size(), 0.0), tmpCount(f.size(), 0.0);
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            double s = 0.0, n = 0.0;
            for (int k = std::max(0, x - r); k <= std::min(w - 1, x + r); ++k) {
                const size_t i = static_cast<size_t>(y) * w + k;
                if (valid[i]) {
                    s += f[i];
                    n += 1.0;
                }
            }
            tmpSum[static_cast<size_t>(y) * w + x] = s;
            tmpCount[static_cast<size_t>(y) * w + x] = n;
        }
    }
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            double s = 0.0, n = 0.0;
            for (int k = std::max(0, y - r); k <= std::min(h - 1, y + r); ++k) {
                s += tmpSum[static_cast<size_t>(k) * w + x];
                n += tmpCount[static_cast<size_t>(k) * w + x];
            }
            const size_t i = static_cast<size_t>(y) * w + x;
            if (valid[i] && n > 0.0) {
                f[i] = s / n;
            }
        }
    }
}

// The cells of `mask` whose whole (2r+1)^2 box is in it (cells beyond the grid are not).
std::vector<char> erode(const std::vector<char>& mask, int w, int h, int r) {
    std::vector<char> out(mask.size(), 0);
    for (int y = r; y < h - r; ++y) {
        for (int x = r; x < w - r; ++x) {
            bool all = true;
            for (int v = y - r; v <= y + r && all; ++v) {
                for (int u = x - r; u <= x + r && all; ++u) {
                    all = mask[static_cast<size_t>(v) * w + u] != 0;
                }
            }
            out[static_cast<size_t>(y) * w + x] = all;
        }
    }
    return out;
}

// Extends f beyond `mask` by `passes` rings: each cell next to the mask takes the mean of its
// masked 8-neighbours and joins the mask.
void extend(std::vector<double>& f, std::vector<char>& mask, int w, int h, int passes) {
    for (int pass = 0; pass < passes; ++pass) {
        std::vector<char> next = mask;
        for (int y = 0; y < h; ++y) {
            for (int x = 0; x < w; ++x) {
                const size_t i = static_cast<size_t>(y) * w + x;
                if (mask[i]) {
                    continue;
                }
                double s = 0.0;
                int count = 0;
                for (int v = std::max(0, y - 1); v <= std::min(h - 1, y + 1); ++v) {
                    for (int u = std::max(0, x - 1); u <= std::min(w - 1, x + 1); ++u) {
                        const size_t o = static_cast<size_t>(v) * w + u;
                        if (mask[o]) {
                            s += f[o];
                            ++count;
                        }
                    }
                }
                if (count > 0) {
                    f[i] = s / count;
                    next[i] = 1;
                }
            }
        }
        mask.swap(next);
    }
}

// Solves a x = b (a row-major, square) by Gaussian elimination with partial pivoting; empty
// when a is singular to working precision.
std::optional<std::vector<double>> solveLinear(std::vector<double> a, std::vector<double> b) {
    const size_t n = b.size();
    for (size_t col = 0; col < n; ++col) {
        size_t pivot = col;
        for (size_t r = col + 1; r < n; ++r) {
            if (std::abs(a[r * n + col]) > std::abs(a[pivot * n + col])) {
                pivot = r;
            }
        }
        // Relative to the diagonal's scale: below it the column is a combination of others.
        if (!(std::abs(a[pivot * n + col]) > 1e-12 * std::abs(a[col * n + col]) + 1e-300)) {
            return std::nullopt;
        }
        for (size_t k = 0; k < n; ++k) {
            std::swap(a[col * n + k], a[pivot * n + k]);
        }
        std::swap(b[col], b[pivot]);
        for (size_t r = col + 1; r < n; ++r) {
            const double f = a[r * n + col] / a[col * n + col];
            for (size_t k = col; k < n; ++k) {
                a[r * n + k] -= f * a[col * n + k];
            }
            b[r] -= f * b[col];
        }
    }
    std::vector<double> x(n);
    for (size_t r = n; r-- > 0;) {
        double s = b[r];
        for (size_t k = r + 1; k < n; ++k) {
            s -= a[r * n + k] * x[k];
        }
        x[r] = s / a[r * n + r];
    }
    return x;
}

double luminance(const glm::dvec3& c) {
    return c.r + c.g + c.b; // camera RGB sum: the matrix makes the projectors' colours agree
}

} // namespace

Expected<PhotometricResult> calibratePhotometry(const std::vector<ProjectorModel>& projectors,
                                                const DomeModel& dome, const ProjectorModel& camera,
                                                const std::vector<glm::dvec3>& cameraDomePoints,
                                                PhotometricRig& rig,
                                                const PhotometricOptions& options) {
    return calibratePhotometry(domeScreenImages(projectors, dome), camera, cameraDomePoints, rig,
                               options);
}

Expected<PhotometricResult> calibratePhotometry(const ScreenImages& projectors,
                                                const ProjectorModel& camera,
                                                const std::vector<glm::dvec3>& cameraDomePoints,
                                                PhotometricRig& rig,
                                                const PhotometricOptions& options) {
    SPECULUM_CHECK(options.cameraFlatField.empty() ||
                   options.cameraFlatField.size() == cameraDomePoints.size())
        << "calibratePhotometry: flat field of " << options.cameraFlatField.size() << " pixels";
    auto say = [&](const std::string& s) {
        if (options.progress) {
            options.progress(s);
        }
    };
    const size_t n = projectors.size();
    const Intrinsics& ci = camera.intrinsics();
    SPECULUM_CHECK(cameraDomePoints.size() == static_cast<size_t>(ci.width) * ci.height)
        << "calibratePhotometry: " << cameraDomePoints.size() << " dome points for a " << ci.width
        << "x" << ci.height << " camera";
    SPECULUM_CHECK(options.rampLevels >= 4)
        << "calibratePhotometry: " << options.rampLevels << " levels";
    if (const std::string why = luminanceGradientProblem(options.gradientPerM); !why.empty()) {
        std::ostringstream message;
        message << "calibratePhotometry: luminance gradient " << options.gradientPerM
                << " per metre is " << why;
        return makeError(message.str());
    }
    PhotometricResult result;
    result.gradientPerM = options.gradientPerM;

    // 1. The camera's response from two exposures of a mid-grey wall.
    if (options.cameraGamma > 0.0) {
        result.cameraGamma = options.cameraGamma;
    } else {
        say("photometry: camera response (two exposures)");
        auto g = measureCameraResponse(rig, static_cast<int>(n));
        if (!g) {
            return makeError("calibratePhotometry: " + g.error().message);
        }
        result.cameraGamma = *g;
    }

    // The grid the luminance target and the beta maps are computed on: at most ~256 cells a
    // side, each one camera pixel (the maps are smooth at that scale).
    Grid grid;
    grid.stride = std::max(1, std::max(ci.width, ci.height) / 256);
    grid.width = (ci.width + grid.stride - 1) / grid.stride;
    grid.height = (ci.height + grid.stride - 1) / grid.stride;
    const size_t cells = static_cast<size_t>(grid.width) * grid.height;
    grid.cameraIndex.resize(cells);
    grid.points.resize(cells);
    // A cell's linear value with the camera's own fall-off divided out.
    auto cell = [&](const ImageRGBF& img, size_t c) {
        const size_t i = grid.cameraIndex[c];
        const double gain = options.cameraFlatField.empty() ? 1.0 : options.cameraFlatField[i];
        return pixelOf(img, i) / std::max(gain, 1e-6);
    };
    std::vector<std::vector<double>> weight(n, std::vector<double>(cells, 0.0));
    for (int gy = 0; gy < grid.height; ++gy) {
        for (int gx = 0; gx < grid.width; ++gx) {
            const size_t c = static_cast<size_t>(gy) * grid.width + gx;
            grid.cameraIndex[c] =
                static_cast<size_t>(gy * grid.stride) * ci.width + gx * grid.stride;
            grid.points[c] = cameraDomePoints[grid.cameraIndex[c]];
            if (!std::isnan(grid.points[c].x)) {
                const auto w = blendWeights(projectors, grid.points[c], options.blend);
                for (size_t k = 0; k < n; ++k) {
                    weight[k][c] = w[k];
                }
            }
        }
    }

    // 2. Black: every projector at drive 0 (four frames averaged against noise).
    say("photometry: black level");
    SPECULUM_TRY(rig.showFlat(std::vector<glm::dvec3>(n, glm::dvec3(0.0))));
    constexpr int kBlackFrames = 4;
    // At 16x the base exposure: black is well under 1 % of white, so nothing saturates, and
    // the black sits well above the sensor's noise, which at the base exposure is of the
    // black's own size and, clipped at 0, lifts a dark pixel more than a less dark one (the
    // overlaps' extra black came out at half its size).
    constexpr double kBlackExposure = 16.0;
    std::vector<glm::dvec3> black(cells, glm::dvec3(0.0));
    for (int f = 0; f < kBlackFrames; ++f) {
        auto b = captureLinear(rig, result.cameraGamma, kBlackExposure);
        SPECULUM_TRY(b);
        for (size_t c = 0; c < cells; ++c) {
            black[c] += cell(*b, c) / double(kBlackFrames);
        }
    }

    // 3. Ramps per projector and channel, measured where that projector lights the dome.
    // range[k][ch][cell]: luminance of channel ch at full drive over black.
    std::vector<std::array<std::vector<double>, 3>> range(n);
    std::vector<std::array<std::vector<float>, 3>> inverse(n);
    result.projectors.resize(n);
    for (size_t k = 0; k < n; ++k) {
        std::vector<size_t> mine;
        for (size_t c = 0; c < cells; ++c) {
            if (weight[k][c] > 0.0 ||
                (!std::isnan(grid.points[c].x) && lights(*projectors[k], grid.points[c]))) {
                mine.push_back(c);
            }
        }
        if (mine.size() < 16) {
            return makeError("calibratePhotometry: projector " + std::to_string(k) +
                             ": the camera sees only " + std::to_string(mine.size()) +
                             " grid cells it lights");
        }
        ProjectorPhotometryMeasured& pm = result.projectors[k];
        for (int ch = 0; ch < 3; ++ch) {
            std::vector<double> drives, means;
            glm::dvec3 top(0.0);
            for (int level = 1; level < options.rampLevels; ++level) {
                const double d = static_cast<double>(level) / (options.rampLevels - 1);
                std::vector<glm::dvec3> show(n, glm::dvec3(0.0));
                show[k][ch] = d;
                SPECULUM_TRY(rig.showFlat(show));
                // Longer exposures for the dark levels, for the reason the black has one: at
                // the base exposure the lowest level's few DN carry the noise floor's lift,
                // which the inverse transfer would take as light (the black lift came out
                // 15 % short). 0.25 / d^2 keeps every level below saturation for gammas from
                // 1.8 (the saturated channels are taken again, see captureLinear).
                const double exposure = std::clamp(0.25 / (d * d), 1.0, kBlackExposure);
                auto img = captureLinear(rig, result.cameraGamma, exposure);
                SPECULUM_TRY(img);
                glm::dvec3 mean(0.0);
                for (size_t c : mine) {
                    mean += cell(*img, c) - black[c];
                }
                mean /= static_cast<double>(mine.size());
                drives.push_back(d);
                means.push_back(luminance(mean));
                if (level == options.rampLevels - 1) {
                    top = mean;
                    range[k][static_cast<size_t>(ch)].assign(cells, 0.0);
                    for (size_t c = 0; c < cells; ++c) {
                        range[k][static_cast<size_t>(ch)][c] =
                            std::max(0.0, luminance(cell(*img, c) - black[c]));
                    }
                }
            }
            const double topLum = means.back();
            if (!(topLum > 0.0)) {
                return makeError("calibratePhotometry: projector " + std::to_string(k) +
                                 " channel " + std::to_string(ch) + " shows no light");
            }
            for (double& m : means) {
                m /= topLum;
            }
            auto fit = fitGamma(drives, means);
            if (!fit) {
                return makeError("calibratePhotometry: projector " + std::to_string(k) +
                                 " channel " + std::to_string(ch) + ": " + fit.error().message);
            }
            pm.gamma[ch] = fit->gamma;
            pm.gammaRms[ch] = fit->rmsResidual;
            inverse[k][static_cast<size_t>(ch)] = inverseTransferLut(fit->gamma, drives, means);
            pm.primaries[ch] = top;
        }
        pm.primaries /= (pm.primaries[0][1] + pm.primaries[1][1] + pm.primaries[2][1]);
        say("photometry: projector " + std::to_string(k + 1) + "/" + std::to_string(n) +
            " ramps measured, gamma " + std::to_string(pm.gamma.r) + " " +
            std::to_string(pm.gamma.g) + " " + std::to_string(pm.gamma.b));
    }

    // 4. A common gamut: the projectors' mean primaries. Each projector's matrix is scaled so
    // that its own drive stays in [0, 1] for any input in [0, 1]: a projector dimmer than the
    // mean in a channel reaches less of the target white, which the luminance target (5) takes
    // as a lower ceiling where that projector lights the dome, instead of every projector
    // being scaled down to the dimmest one.
    glm::dmat3 target(0.0);
    for (const auto& p : result.projectors) {
        target += p.primaries / static_cast<double>(n);
    }
    std::vector<glm::dmat3> m(n);
    for (size_t k = 0; k < n; ++k) {
        m[k] = glm::inverse(result.projectors[k].primaries) * target;
        double scale = 0.0;
        for (int r = 0; r < 3; ++r) {
            double positive = 0.0;
            for (int c = 0; c < 3; ++c) {
                positive += std::max(0.0, m[k][c][r]);
            }
            scale = std::max(scale, positive);
        }
        SPECULUM_CHECK(scale > 0.0) << "calibratePhotometry: projector " << k << " matrix";
        m[k] /= scale;
    }

    // Per projector and cell: the luminance of the target white at full alpha (its reach,
    // rangeWhite) and of all channels at full drive (rangeAll, the unit of beta), smoothed
    // against the camera's noise over the cells well inside its image only, then extended
    // outwards to its border: a camera cell on the border is partly lit by it, and smoothing
    // across the border would blur its sharp edge into the neighbour's overlap.
    std::vector<std::vector<double>> rangeWhite(n), rangeAll(n);
    std::vector<std::vector<char>> reach(n); // cells where rangeWhite/rangeAll are defined
    std::vector<std::vector<char>> covers(n, std::vector<char>(cells, 0));
    constexpr int kSmoothCells = 2;
    // A margin of the smoothing box plus one cell: no cell inside it reaches a border cell.
    constexpr int kInteriorCells = kSmoothCells + 1;
    // How far the maps reach beyond the cells they were measured on: past the interior
    // margin and across the camera's undecoded holes (the unlit notches where the images of
    // two projectors part, a few cells wide), so that no projector pixel falls back to an
    // unattenuated blend there.
    constexpr int kExtendCells = 16;
    for (size_t k = 0; k < n; ++k) {
        rangeWhite[k].assign(cells, 0.0);
        rangeAll[k].assign(cells, 0.0);
        const glm::dvec3 drive = m[k] * glm::dvec3(1.0);
        for (size_t c = 0; c < cells; ++c) {
            covers[k][c] = !std::isnan(grid.points[c].x) && lights(*projectors[k], grid.points[c]);
            for (int ch = 0; ch < 3; ++ch) {
                const double r = range[k][static_cast<size_t>(ch)][c];
                rangeWhite[k][c] += drive[ch] * r;
                rangeAll[k][c] += r;
            }
        }
        std::vector<char> interior = erode(covers[k], grid.width, grid.height, kInteriorCells);
        boxSmooth(rangeWhite[k], interior, grid.width, grid.height, kSmoothCells);
        boxSmooth(rangeAll[k], interior, grid.width, grid.height, kSmoothCells);
        reach[k] = interior;
        // Extended a few cells beyond the border, so that a projector pixel whose dome point
        // the camera model puts just outside still finds its neighbours' values.
        extend(rangeWhite[k], reach[k], grid.width, grid.height, kExtendCells);
        std::vector<char> reachAll = interior; // the same cells as reach[k]
        extend(rangeAll[k], reachAll, grid.width, grid.height, kExtendCells);
    }

    // 5. The brightest white each cell can reach with the blend's shares w_k fixed: the
    // blended white W = sum w_k R_k at alphas att*w_k, each alpha at most 1, so att at most
    // 1 / max w_k: in an overlap both projectors have headroom (the blend divides their light,
    // it need not be the lesser projector's). The luminance target is the largest function
    // below that whose relative fall is at most gradientPerM per metre (forward and backward
    // chamfer sweeps over the grid, repeated until nothing changes).
    auto blendedWhite = [&](const std::vector<double>& w, auto&& rangeOf) {
        double sum = 0.0, top = 0.0;
        for (size_t k = 0; k < n; ++k) {
            if (w[k] > 0.0) {
                const auto r = rangeOf(k);
                if (!r) {
                    return std::pair<double, double>{0.0, 0.0};
                }
                sum += w[k] * *r;
                top = std::max(top, w[k]);
            }
        }
        return std::pair<double, double>{sum, top > 0.0 ? sum / top : 0.0};
    };
    std::vector<double> white(cells, 0.0), target2(cells, 0.0);
    std::vector<char> valid(cells, 0);
    for (size_t c = 0; c < cells; ++c) {
        if (std::isnan(grid.points[c].x)) {
            continue;
        }
        std::vector<double> w(n);
        for (size_t k = 0; k < n; ++k) {
            w[k] = weight[k][c];
        }
        const auto [blended, reachable] = blendedWhite(w, [&](size_t k) {
            return reach[k][c] ? std::optional<double>(rangeWhite[k][c]) : std::nullopt;
        });
        if (blended > 0.0) {
            white[c] = target2[c] = reachable;
            valid[c] = 1;
        }
    }
    std::vector<char> litCell(cells, 0); // beta lifts every lit cell
    for (size_t c = 0; c < cells; ++c) {
        for (size_t k = 0; k < n; ++k) {
            litCell[c] = litCell[c] || covers[k][c];
        }
    }
    // Cells far below the typical level are partly lit (the rim, where the light leaves the
    // dome, the camera's edge): they would pull the target of the whole wall down to them.
    // They do not constrain it; their pixels take the target of their neighbours.
    {
        std::vector<double> levels;
        for (size_t c = 0; c < cells; ++c) {
            if (valid[c]) {
                levels.push_back(white[c]);
            }
        }
        if (!levels.empty()) {
            std::nth_element(levels.begin(),
                             levels.begin() + static_cast<std::ptrdiff_t>(levels.size() / 2),
                             levels.end());
            // A third of the median: vignetting and white spread stay well above it.
            const double floor = levels[levels.size() / 2] / 3.0;
            for (size_t c = 0; c < cells; ++c) {
                if (valid[c] && white[c] < floor) {
                    valid[c] = 0;
                }
            }
        }
    }
    // Each forward + backward pair carries a bound along any path that turns at most once
    // between the sweeps' directions; a path round the unlit notches turns a few times, so a
    // handful of pairs converge (the shipped dome rig: 1-7 sweeps, by bound and camera size). The
    // cap only guards against a pathological coverage; reaching it is reported
    // (PhotometricResult::targetSweeps).
    const int maxSweeps = 4 * (grid.width + grid.height);
    result.targetConverged = false;
    for (int sweep = 0; sweep < maxSweeps; ++sweep) {
        result.targetSweeps = sweep + 1;
        bool changed = false;
        auto relax = [&](int x, int y, int nx, int ny) {
            if (nx < 0 || ny < 0 || nx >= grid.width || ny >= grid.height) {
                return;
            }
            const size_t c = static_cast<size_t>(y) * grid.width + x;
            const size_t o = static_cast<size_t>(ny) * grid.width + nx;
            if (!valid[c] || !valid[o]) {
                return;
            }
            const double bound =
                target2[o] *
                (1.0 + options.gradientPerM * glm::length(grid.points[c] - grid.points[o]));
            // A relative 1e-12: below it a change is rounding and the sweeps have converged.
            if (bound < target2[c] * (1.0 - 1e-12)) {
                target2[c] = bound;
                changed = true;
            }
        };
        for (int y = 0; y < grid.height; ++y) {
            for (int x = 0; x < grid.width; ++x) {
                relax(x, y, x - 1, y);
                relax(x, y, x, y - 1);
                relax(x, y, x - 1, y - 1);
                relax(x, y, x + 1, y - 1);
            }
        }
        for (int y = grid.height - 1; y >= 0; --y) {
            for (int x = grid.width - 1; x >= 0; --x) {
                relax(x, y, x + 1, y);
                relax(x, y, x, y + 1);
                relax(x, y, x + 1, y + 1);
                relax(x, y, x - 1, y + 1);
            }
        }
        if (!changed) {
            result.targetConverged = true;
            break;
        }
    }
    {
        // Before the target is extended past the cells that constrain it.
        double targetSum = 0.0, reachableSum = 0.0;
        for (size_t c = 0; c < cells; ++c) {
            if (valid[c]) {
                targetSum += target2[c];
                reachableSum += white[c];
            }
        }
        result.targetOverReachable = reachableSum > 0.0 ? targetSum / reachableSum : 1.0;
    }
    // 6. Black. Every projector's black is a fraction of its own range (its light at drive 0
    // over that at full drive: the same lamp through the same optics, so the same fall-off),
    // that fraction from the cells it alone lights (median, robust to noise). The black of the
    // wall is then the sum over the projectors that cover a point, with each image's border
    // exactly where the geometry puts it; the measured black, smoothed, would blur those steps
    // over the smoothing box and lift the overlaps' edges too much and their outsides too
    // little. The black target is the brightest black (where most projectors overlap), robust
    // to noise.
    std::vector<double> blackLum(cells, 0.0);
    for (size_t c = 0; c < cells; ++c) {
        blackLum[c] = luminance(black[c]);
    }
    // Least squares over the lit cells: black = c0 + sum over covering k of ratio_k * range_k.
    // c0 is the camera's own floor (its noise's offset after linearisation, its flare): a
    // ratio from cells one projector lights alone would count it once per overlapping
    // projector.
    std::vector<double> blackRatio(n, 0.0);
    double cameraBlack = 0.0;
    {
        const size_t u = n + 1;
        std::vector<double> ata(u * u, 0.0), atb(u, 0.0), row(u);
        long rows = 0;
        for (size_t c = 0; c < cells; ++c) {
            if (!valid[c]) {
                continue;
            }
            bool known = true;
            row[n] = 1.0;
            for (size_t k = 0; k < n; ++k) {
                row[k] = covers[k][c] ? rangeAll[k][c] : 0.0;
                known = known && (!covers[k][c] || reach[k][c]);
            }
            if (!known) {
                continue;
            }
            ++rows;
            for (size_t a = 0; a < u; ++a) {
                atb[a] += row[a] * blackLum[c];
                for (size_t b = 0; b < u; ++b) {
                    ata[a * u + b] += row[a] * row[b];
                }
            }
        }
        const std::optional<std::vector<double>> x = solveLinear(std::move(ata), std::move(atb));
        if (!x || rows < static_cast<long>(16 * u)) {
            return makeError("calibratePhotometry: the black levels do not separate by projector "
                             "(" +
                             std::to_string(rows) + " usable cells)");
        }
        for (size_t k = 0; k < n; ++k) {
            blackRatio[k] = std::max(0.0, (*x)[k]);
        }
        cameraBlack = (*x)[n];
    }
    // What the fit leaves (measured minus camera floor minus model), smoothed: a smooth
    // correction to the model where the projectors' blacks are not exact fractions of their
    // ranges; small, so the blur of its own steps is well below the steps the model keeps.
    std::vector<double> residual(cells, 0.0);
    std::vector<char> residualKnown(cells, 0);
    auto modelBlack = [&](const glm::dvec3& pt, auto&& rangeAllOf) -> std::optional<double> {
        double b = 0.0;
        for (size_t k = 0; k < n; ++k) {
            if (lights(*projectors[k], pt)) {
                const auto r = rangeAllOf(k);
                if (!r) {
                    return std::nullopt;
                }
                b += blackRatio[k] * *r;
            }
        }
        return b;
    };
    auto cellRangeAll = [&](size_t c) {
        return [&, c](size_t k) {
            return reach[k][c] ? std::optional<double>(rangeAll[k][c]) : std::nullopt;
        };
    };
    for (size_t c = 0; c < cells; ++c) {
        if (valid[c]) {
            if (auto b = modelBlack(grid.points[c], cellRangeAll(c))) {
                residual[c] = blackLum[c] - cameraBlack - *b;
                residualKnown[c] = 1;
            }
        }
    }
    boxSmooth(residual, residualKnown, grid.width, grid.height, kSmoothCells);
    std::vector<double> blacks;
    for (size_t c = 0; c < cells; ++c) {
        if (residualKnown[c]) {
            blacks.push_back(*modelBlack(grid.points[c], cellRangeAll(c)) + residual[c]);
        }
    }
    extend(residual, residualKnown, grid.width, grid.height, kExtendCells);
    std::sort(blacks.begin(), blacks.end());
    result.targetBlack = blacks.empty() ? 0.0 : blacks[(blacks.size() * 999) / 1000];
    extend(target2, valid, grid.width, grid.height, kExtendCells);

    // 7. Per projector pixel, at its own dome point: the blend's shares w, the reach of every
    // projector there (R_j, bilinear over its cells), the target T; alpha = w_k T / sum w_j R_j,
    // so the blended light is T wherever the models hold, with no smoothing across a border.
    // Beta: the lift from the model's black to the target, shared by w like the light.
    auto sampleCell = [&](const std::vector<double>& f, const glm::dvec3& pt,
                          const std::vector<char>& mask) -> std::optional<double> {
        const auto q = camera.project(pt);
        if (!q) {
            return std::nullopt;
        }
        const double gx = q->x / grid.stride, gy = q->y / grid.stride;
        const int x0 = static_cast<int>(std::floor(gx)), y0 = static_cast<int>(std::floor(gy));
        double sum = 0.0, wsum = 0.0;
        for (int dy = 0; dy < 2; ++dy) {
            for (int dx = 0; dx < 2; ++dx) {
                const int x = x0 + dx, y = y0 + dy;
                if (x < 0 || y < 0 || x >= grid.width || y >= grid.height) {
                    continue;
                }
                const size_t c = static_cast<size_t>(y) * grid.width + x;
                if (!mask[c]) {
                    continue;
                }
                const double w =
                    (dx ? gx - x0 : 1.0 - (gx - x0)) * (dy ? gy - y0 : 1.0 - (gy - y0));
                sum += w * f[c];
                wsum += w;
            }
        }
        // A hundredth of a cell's weight: less is a point outside what the camera saw.
        constexpr double kMinWeight = 1e-2;
        return wsum > kMinWeight ? std::optional<double>(sum / wsum) : std::nullopt;
    };
    double meanTarget = 0.0;
    long validCells = 0;
    for (size_t c = 0; c < cells; ++c) {
        if (valid[c]) {
            meanTarget += target2[c];
            ++validCells;
        }
    }
    meanTarget = validCells ? meanTarget / validCells : 0.0;
    for (size_t k = 0; k < n; ++k) {
        const int width = projectors[k]->width(), height = projectors[k]->height();
        display::ColourCorrection cc;
        cc.width = width;
        cc.height = height;
        cc.alpha.assign(static_cast<size_t>(width) * height, 0.0f);
        if (options.beta) {
            cc.beta.assign(cc.alpha.size(), 0.0f);
        }
        for (int r = 0; r < 3; ++r) {
            for (int c = 0; c < 3; ++c) {
                cc.matrix[static_cast<size_t>(r * 3 + c)] = static_cast<float>(m[k][c][r]);
            }
        }
        for (int ch = 0; ch < 3; ++ch) {
            cc.gamma[static_cast<size_t>(ch)] = static_cast<float>(result.projectors[k].gamma[ch]);
            cc.inverseTransfer[static_cast<size_t>(ch)] = inverse[k][static_cast<size_t>(ch)];
        }
        for (int y = 0; y < height; ++y) {
            for (int x = 0; x < width; ++x) {
                const auto pt = projectors[k]->screenPoint(glm::dvec2(x, y));
                if (!pt) {
                    continue;
                }
                const std::vector<double> w = blendWeights(projectors, *pt, options.blend);
                if (w[k] <= 0.0) {
                    continue;
                }
                const size_t i = static_cast<size_t>(y) * width + x;
                const auto [blended, reachable] = blendedWhite(
                    w, [&](size_t j) { return sampleCell(rangeWhite[j], *pt, reach[j]); });
                const double t = sampleCell(target2, *pt, valid).value_or(meanTarget);
                // Where a reach is unknown (a point the camera did not see) the plain blend.
                // The share over the pixel's area, not at its centre: the camera, like the eye,
                // sees a pixel's light over its footprint, and near the tip of an unlit notch,
                // where all shares go to 0 together and their ratio turns within a pixel, the
                // centres of two projectors' pixel grids sample it differently (steps of 5 %).
                // Area shares sum to 1 over any patch whatever the grids. Only in overlaps: a
                // lone projector's share is 1 over its whole pixel.
                double share = w[k];
                if (share < 1.0) {
                    constexpr int kSub = 3;
                    double sum = 0.0;
                    for (int sy = 0; sy < kSub; ++sy) {
                        for (int sx = 0; sx < kSub; ++sx) {
                            const glm::dvec2 q(x + (sx + 0.5) / kSub - 0.5,
                                               y + (sy + 0.5) / kSub - 0.5);
                            if (const auto sp = projectors[k]->screenPoint(q)) {
                                sum += blendWeights(projectors, *sp, options.blend)[k];
                            }
                        }
                    }
                    // Where the share is near linear over the pixel the centre is its
                    // mean already, and keeps the attenuation's own centre sampling; the
                    // switch moves a share by at most this much.
                    constexpr double kCurved = 3e-3;
                    if (std::abs(sum / (kSub * kSub) - share) > kCurved) {
                        share = sum / (kSub * kSub);
                    }
                }
                const double a = blended > 0.0 ? share * std::min(t, reachable) / blended : share;
                cc.alpha[i] = static_cast<float>(std::clamp(a, 0.0, 1.0));
                if (options.beta) {
                    const auto rr = sampleCell(rangeAll[k], *pt, reach[k]);
                    const auto b = modelBlack(
                        *pt, [&](size_t j) { return sampleCell(rangeAll[j], *pt, reach[j]); });
                    const auto res = sampleCell(residual, *pt, residualKnown);
                    if (b && rr && *rr > 0.0) {
                        const double lift =
                            std::max(0.0, result.targetBlack - *b - res.value_or(0.0));
                        // Half the range: more is no black level but a grey veil (a bug).
                        cc.beta[i] = static_cast<float>(std::clamp(w[k] * lift / *rr, 0.0, 0.5));
                    }
                }
            }
        }
        result.corrections.push_back(std::move(cc));
    }
    return result;
}

std::string SeamStats::describe() const {
    std::ostringstream s;
    s << std::fixed << std::setprecision(4) << "seam step across " << edgePairs
      << " pixel pairs at projector borders: max " << 100.0 * maxStep << " %, p99 "
      << 100.0 * p99Step << " % (away from borders p99 " << 100.0 * interiorP99
      << " %); mean level " << meanLevel << "; black in overlaps " << blackInOverlaps
      << ", outside " << blackOutside << " (difference " << 100.0 * blackDifference << " %)";
    return s.str();
}

SeamStats measureSeams(const SimRig& rigIn, const SimMapping& mapping,
                       const std::vector<display::ColourCorrection>& corrections, double grey) {
    SPECULUM_CHECK(corrections.empty() || corrections.size() == rigIn.trueProjectors.size())
        << "measureSeams: " << corrections.size() << " corrections";
    SimRig rig = rigIn;
    rig.effects = geometricEffects(rig.effects); // the light itself: no camera effect
    auto render = [&](double level) {
        std::vector<ImageRGBF> images;
        for (size_t j = 0; j < rig.trueProjectors.size(); ++j) {
            const Intrinsics& in = rig.trueProjectors[j].intrinsics();
            const size_t n = static_cast<size_t>(in.width) * in.height;
            ImageRGBF img{in.width, in.height, std::vector<float>(n * 3)};
            for (size_t i = 0; i < n; ++i) {
                std::array<double, 3> drive;
                if (corrections.empty()) {
                    drive.fill(display::driveOf(display::ColourCorrection{}, 0, level));
                } else {
                    drive = display::correctedDrive(corrections[j], i, {level, level, level});
                }
                for (size_t c = 0; c < 3; ++c) {
                    // The simulator's input is the light an sRGB projector would emit for it.
                    const double d = drive[c];
                    img.pixels[i * 3 + c] = static_cast<float>(
                        255.0 * (d <= 0.04045 ? d / 12.92 : std::pow((d + 0.055) / 1.055, 2.4)));
                }
            }
            images.push_back(std::move(img));
        }
        const ImageRGBF view = renderCameraViewRgb(rig, mapping, images, 0);
        std::vector<double> lum(view.pixels.size() / 3);
        for (size_t i = 0; i < lum.size(); ++i) {
            lum[i] = luminance(pixelOf(view, i)) / (3.0 * 255.0);
        }
        return lum;
    };
    const std::vector<double> lit = render(grey);
    const std::vector<double> dark = render(0.0);
    const std::vector<std::uint8_t> cover = display::coverage(mapping);
    const int w = mapping.cameraWidth, h = mapping.cameraHeight;
    // Which projectors light a pixel (a bit each): a border lies between two pixels whose sets
    // differ.
    std::vector<std::uint32_t> set(lit.size(), 0);
    for (size_t i = 0; i < set.size(); ++i) {
        for (std::uint32_t t = mapping.tapStart[i]; t < mapping.tapStart[i + 1]; ++t) {
            set[i] |= 1u << mapping.taps[t].projector;
        }
    }
    // Two pixels from the lit area's outer border: a camera pixel there is partly lit by the
    // last projector pixel row, which is the wall's edge, not a seam.
    constexpr int kBorderPx = 2;
    auto inside = [&](int x, int y) {
        for (int v = y - kBorderPx; v <= y + kBorderPx; ++v) {
            for (int u = x - kBorderPx; u <= x + kBorderPx; ++u) {
                if (u < 0 || v < 0 || u >= w || v >= h ||
                    cover[static_cast<size_t>(v) * w + u] == 0) {
                    return false;
                }
            }
        }
        return true;
    };
    SeamStats s;
    std::vector<double> edge, interior;
    double levelSum = 0.0, inSum = 0.0, outSum = 0.0;
    long levelN = 0, inN = 0, outN = 0;
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            const size_t a = static_cast<size_t>(y) * w + x;
            if (cover[a] == 0) {
                continue;
            }
            levelSum += lit[a];
            ++levelN;
            (cover[a] >= 2 ? inSum : outSum) += dark[a];
            ++(cover[a] >= 2 ? inN : outN);
            for (const auto& [dx, dy] : {std::pair{1, 0}, std::pair{0, 1}}) {
                if (x + dx >= w || y + dy >= h) {
                    continue;
                }
                const size_t b = static_cast<size_t>(y + dy) * w + x + dx;
                if (!inside(x, y) || !inside(x + dx, y + dy)) {
                    continue; // the wall's outer border: nothing to blend with
                }
                const double step = std::abs(lit[a] - lit[b]) / std::max({lit[a], lit[b], 1e-12});
                // A pixel's bilinear footprint reaches a neighbour's border pixel: a border is
                // "between" two pixels when their projector sets differ.
                (set[a] != set[b] ? edge : interior).push_back(step);
            }
        }
    }
    auto p99 = [](std::vector<double>& v) {
        if (v.empty()) {
            return 0.0;
        }
        std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() * 99 / 100),
                         v.end());
        return v[v.size() * 99 / 100];
    };
    s.edgePairs = static_cast<long>(edge.size());
    for (double e : edge) {
        s.maxStep = std::max(s.maxStep, e);
    }
    s.p99Step = p99(edge);
    s.interiorP99 = p99(interior);
    s.meanLevel = levelN ? levelSum / levelN : 0.0;
    s.blackInOverlaps = inN ? inSum / inN : 0.0;
    s.blackOutside = outN ? outSum / outN : 0.0;
    s.blackDifference =
        s.blackOutside > 0.0 ? std::abs(s.blackInOverlaps - s.blackOutside) / s.blackOutside : 0.0;
    s.width = w;
    s.height = h;
    s.luminance = lit;
    s.coverage = cover;
    return s;
}

Status writeSeamProfile(const SeamStats& before, const SeamStats& after,
                        const std::filesystem::path& file) {
    SPECULUM_CHECK(before.width == after.width && before.height == after.height &&
                   before.luminance.size() == static_cast<size_t>(before.width) * before.height &&
                   after.luminance.size() == before.luminance.size())
        << "writeSeamProfile: the two renders differ in size";
    std::ofstream out(file, std::ios::trunc);
    out << "profile,index,coverage,uncorrected,corrected\n";
    const int w = before.width, h = before.height;
    const int row = (7 * h) / 10, col = w / 2;
    for (int x = 0; x < w; ++x) {
        const size_t i = static_cast<size_t>(row) * w + x;
        out << "row," << x << "," << int(before.coverage[i]) << "," << before.luminance[i] << ","
            << after.luminance[i] << "\n";
    }
    for (int y = 0; y < h; ++y) {
        const size_t i = static_cast<size_t>(y) * w + col;
        out << "column," << y << "," << int(before.coverage[i]) << "," << before.luminance[i] << ","
            << after.luminance[i] << "\n";
    }
    if (!out) {
        return makeError("writeSeamProfile: cannot write '" + file.string() + "'");
    }
    return {};
}

} // namespace speculum::calibration

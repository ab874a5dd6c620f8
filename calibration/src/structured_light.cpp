#include "speculum/calibration/structured_light.h"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace speculum::calibration {

namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;

// A phase candidate disagreeing with a strong Gray bit is tolerated this close (projector px)
// to that bit's stripe edge: the phase is accurate to ~0.1 px at the contrast we accept, and
// the edge itself is where strong and weak meet; beyond 1 px the two really disagree.
constexpr double kTransitionTolerance = 1.0;

// The best period candidate must beat the runner-up by this many bit margins of vote: two
// adjacent candidates differ in at least two Gray planes (the half-period plane and one above
// it), so a correct decode wins by far more, and a tie means the bits cannot decide.
constexpr double kMinScoreGapInMargins = 2.0;

// Side of the window (camera px) over which the local fringe frequency is averaged: large
// enough to average the phase noise of single-pixel gradients, small against the ~24 px fringe
// so perspective changes of the scale are still followed.
constexpr int kScaleWindow = 7;

// Radius (camera px) of the box that smooths white - black before its local maximum is taken:
// 5 x 5 cuts the noise of the maximum five-fold while blurring a projector edge by only 2 px.
constexpr int kRangeSmoothRadius = 2;

struct Captures {
    const display::PatternLayout& layout;
    const std::vector<GreyImage>& images;
    float get(int frame, size_t i) const { return images[static_cast<size_t>(frame)].pixels[i]; }
};

int log2Exact(int v) {
    int b = 0;
    while ((1 << b) < v) {
        ++b;
    }
    return b;
}

double wrapToPi(double a) {
    while (a > kTwoPi / 2.0) {
        a -= kTwoPi;
    }
    while (a <= -kTwoPi / 2.0) {
        a += kTwoPi;
    }
    return a;
}

// Distance (projector px) from x to the nearest edge of Gray plane k, whose edges are the odd
// multiples of 2^k.
double distanceToTransition(double x, int k) {
    double half = std::ldexp(1.0, k);
    double period = 2.0 * half;
    double u = std::fmod(x - half, period);
    if (u < 0.0) {
        u += period;
    }
    return std::min(u, period - u);
}

// Median of chi-square(dof) / dof (Wilson-Hilferty), to turn a median of per-pixel variance
// estimates into a variance: the median is used because edges and mixed pixels have large
// residuals that would dominate a mean.
double chiSquareMedianOverDof(int dof) {
    double a = 2.0 / (9.0 * dof);
    return std::pow(1.0 - a, 3.0);
}

double median(std::vector<double> v) {
    if (v.empty()) {
        return std::numeric_limits<double>::quiet_NaN();
    }
    auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
    std::nth_element(v.begin(), mid, v.end());
    return *mid;
}

struct AxisPhase {
    std::vector<double> wrapped;   // [0, 2 pi)
    std::vector<double> amplitude; // fringe amplitude, DN
    std::vector<double> residualVariance;
};

AxisPhase fitPhase(const Captures& cap, int firstFrame, int steps, size_t count) {
    AxisPhase out;
    out.wrapped.resize(count);
    out.amplitude.resize(count);
    out.residualVariance.resize(count);
    std::vector<double> cosD(static_cast<size_t>(steps));
    std::vector<double> sinD(static_cast<size_t>(steps));
    for (int k = 0; k < steps; ++k) {
        cosD[static_cast<size_t>(k)] = std::cos(kTwoPi * k / steps);
        sinD[static_cast<size_t>(k)] = std::sin(kTwoPi * k / steps);
    }
    std::vector<double> samples(static_cast<size_t>(steps));
    for (size_t i = 0; i < count; ++i) {
        double s = 0.0;
        double c = 0.0;
        double mean = 0.0;
        for (int k = 0; k < steps; ++k) {
            double v = cap.get(firstFrame + k, i);
            samples[static_cast<size_t>(k)] = v;
            s += v * sinD[static_cast<size_t>(k)];
            c += v * cosD[static_cast<size_t>(k)];
            mean += v;
        }
        mean /= steps;
        double phase = std::atan2(s, c);
        out.wrapped[i] = phase < 0.0 ? phase + kTwoPi : phase;
        double a = 2.0 / steps;
        out.amplitude[i] = a * std::sqrt(s * s + c * c);
        double res2 = 0.0;
        for (int k = 0; k < steps; ++k) {
            size_t kk = static_cast<size_t>(k);
            double model = mean + a * (c * cosD[kk] + s * sinD[kk]);
            double r = samples[kk] - model;
            res2 += r * r;
        }
        // Offset, cosine and sine use three degrees of freedom.
        out.residualVariance[i] = res2 / (steps - 3);
    }
    return out;
}

// Projector pixels per camera pixel along the fringe's gradient, from the wrapped phase.
std::vector<double> estimateScale(const std::vector<double>& wrapped,
                                  const std::vector<std::uint8_t>& lit, int width, int height,
                                  int period) {
    size_t count = wrapped.size();
    std::vector<double> raw(count, std::numeric_limits<double>::quiet_NaN());
    auto idx = [width](int x, int y) {
        return static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x);
    };
    std::vector<double> valid;
    for (int y = 1; y + 1 < height; ++y) {
        for (int x = 1; x + 1 < width; ++x) {
            if (!lit[idx(x - 1, y)] || !lit[idx(x + 1, y)] || !lit[idx(x, y - 1)] ||
                !lit[idx(x, y + 1)]) {
                continue;
            }
            double gx = wrapToPi(wrapped[idx(x + 1, y)] - wrapped[idx(x - 1, y)]) / 2.0;
            double gy = wrapToPi(wrapped[idx(x, y + 1)] - wrapped[idx(x, y - 1)]) / 2.0;
            double s = std::sqrt(gx * gx + gy * gy) * period / kTwoPi;
            raw[idx(x, y)] = s;
            valid.push_back(s);
        }
    }
    double fallback = median(valid);
    // Box mean over the window via summed-area tables (value and count).
    std::vector<double> sum((static_cast<size_t>(width) + 1) * (static_cast<size_t>(height) + 1));
    std::vector<double> num(sum.size());
    auto sidx = [width](int x, int y) {
        return static_cast<size_t>(y) * (static_cast<size_t>(width) + 1) + static_cast<size_t>(x);
    };
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            double v = raw[idx(x, y)];
            bool ok = std::isfinite(v);
            sum[sidx(x + 1, y + 1)] =
                (ok ? v : 0.0) + sum[sidx(x, y + 1)] + sum[sidx(x + 1, y)] - sum[sidx(x, y)];
            num[sidx(x + 1, y + 1)] =
                (ok ? 1.0 : 0.0) + num[sidx(x, y + 1)] + num[sidx(x + 1, y)] - num[sidx(x, y)];
        }
    }
    std::vector<double> out(count, fallback);
    int r = kScaleWindow / 2;
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            int x0 = std::max(0, x - r);
            int y0 = std::max(0, y - r);
            int x1 = std::min(width, x + r + 1);
            int y1 = std::min(height, y + r + 1);
            double n =
                num[sidx(x1, y1)] - num[sidx(x0, y1)] - num[sidx(x1, y0)] + num[sidx(x0, y0)];
            if (n > 0.0) {
                double s =
                    sum[sidx(x1, y1)] - sum[sidx(x0, y1)] - sum[sidx(x1, y0)] + sum[sidx(x0, y0)];
                out[idx(x, y)] = s / n;
            }
        }
    }
    return out;
}

// Maximum over a (2r+1)^2 window. Replicating the border is the same as clamping the window to
// the image: the replicated values are already inside the clamped window, so the max is exact.
std::vector<double> maxFilter(const std::vector<double>& img, int width, int height, int r) {
    const cv::Mat src(height, width, CV_64F, const_cast<double*>(img.data()));
    std::vector<double> out(img.size());
    cv::Mat dst(height, width, CV_64F, out.data());
    cv::dilate(src, dst, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * r + 1, 2 * r + 1)),
               cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
    return out;
}

// Mean over the part of a (2r+1)^2 window inside the image. Not cv::blur with a replicated
// border: that would weight the edge pixels several times within r of the border, where a
// projector's edge meets the camera's and the mixed-pixel test compares against this mean.
std::vector<double> boxFilter(const std::vector<double>& img, int width, int height, int r) {
    const cv::Mat src(height, width, CV_64F, const_cast<double*>(img.data()));
    std::vector<double> out(img.size());
    cv::Mat dst(height, width, CV_64F, out.data());
    // Zero outside: the unnormalised sum is the sum of the window's pixels inside the image.
    cv::boxFilter(src, dst, CV_64F, cv::Size(2 * r + 1, 2 * r + 1), cv::Point(-1, -1), false,
                  cv::BORDER_CONSTANT);
    auto inside = [r](int c, int extent) {
        return std::min(extent - 1, c + r) - std::max(0, c - r) + 1;
    };
    for (int y = 0; y < height; ++y) {
        const int ny = inside(y, height);
        for (int x = 0; x < width; ++x) {
            out[static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)] /=
                static_cast<double>(ny * inside(x, width));
        }
    }
    return out;
}

// Camera noise from per-pixel phase-fit residual variances. A plain median fails on 8-bit
// data (with N = 4 the residual is an integer combination, and at ~1 DN of noise half of them
// are 0 or 1/4), a plain mean is pulled up by edges and specular pixels; so: the mean of those
// below a generous cutoff set from the median (25 x the variance keeps all but ~6e-7 of
// chi-square(1) noise, i.e. a 5 sigma cut, and drops the gross outliers).
double estimateNoise(const std::vector<double>& variances, int dof, double floor) {
    double med = median(variances);
    if (!std::isfinite(med)) {
        return floor;
    }
    double cutoff = 25.0 * std::max(med / chiSquareMedianOverDof(dof), floor * floor);
    double sum = 0.0;
    size_t n = 0;
    for (double v : variances) {
        if (v <= cutoff) {
            sum += v;
            ++n;
        }
    }
    return n > 0 ? std::max(floor, std::sqrt(sum / static_cast<double>(n))) : floor;
}

struct AxisDecode {
    double coord = std::numeric_limits<double>::quiet_NaN();
    double stdDev = std::numeric_limits<double>::infinity();
    double confidence = 0.0;
    CorrespondenceFlag flag = CorrespondenceFlag::LowContrast;
};

struct AxisSetup {
    int extent = 0;    // projector width or height
    int bits = 0;      // Gray planes
    int period = 0;    // phase period
    int steps = 0;     // phase steps
    int lowestBit = 0; // finer planes add nothing the phase does not give
    bool columns = true;
};

// Signed, range-relative vote of each usable Gray plane, indexed by bit k.
struct GrayVotes {
    std::vector<double> vote;
    std::vector<std::uint8_t> used;
    bool anyUsed = false;

    // Used and beyond the bit margin: a plane clearly on one side of its stripe edge.
    bool strong(int k, double bitMargin) const {
        return used[static_cast<size_t>(k)] && std::abs(vote[static_cast<size_t>(k)]) >= bitMargin;
    }
};

GrayVotes grayVotes(const Captures& cap, const AxisSetup& axis, double scale, size_t i,
                    double range, const DecodeOptions& options) {
    GrayVotes out;
    out.vote.assign(static_cast<size_t>(axis.bits), 0.0);
    out.used.assign(static_cast<size_t>(axis.bits), 0);
    for (int plane = 0; plane < axis.bits; ++plane) {
        int k = axis.bits - 1 - plane;
        if (k < std::max(axis.lowestBit, options.droppedGrayPlanes)) {
            continue;
        }
        double stripeCamera = std::ldexp(2.0, k) / scale;
        if (std::isfinite(scale) && scale > 0.0 && stripeCamera < options.minStripeWidth) {
            continue;
        }
        int fp =
            axis.columns ? cap.layout.grayColumn(plane, false) : cap.layout.grayRow(plane, false);
        int fi =
            axis.columns ? cap.layout.grayColumn(plane, true) : cap.layout.grayRow(plane, true);
        double v = (cap.get(fp, i) - cap.get(fi, i)) / range;
        out.vote[static_cast<size_t>(k)] = std::clamp(v, -1.0, 1.0);
        out.used[static_cast<size_t>(k)] = 1;
        out.anyUsed = true;
    }
    return out;
}

struct PeriodChoice {
    int periods = 0; // candidates along the axis
    double x = 0.0;  // the best candidate's coordinate
    double best = -std::numeric_limits<double>::infinity();
    double second = -std::numeric_limits<double>::infinity();
};

// Period index: the candidate whose predicted Gray bits agree best with the votes. Weak bits
// (near their edges) vote softly, so a period border, where one coarse plane is at its edge, is
// decided by the planes that are not. `xf` is the position within the period.
PeriodChoice choosePeriod(const AxisSetup& axis, const GrayVotes& votes, double xf) {
    PeriodChoice out;
    out.periods = (axis.extent + axis.period - 1) / axis.period;
    out.x = xf;
    int maxPos = (1 << axis.bits) - 1;
    for (int c = 0; c < out.periods; ++c) {
        double x = c * axis.period + xf;
        int pos = std::clamp(static_cast<int>(std::floor(x)), 0, maxPos);
        int gray = pos ^ (pos >> 1);
        double score = 0.0;
        for (int k = 0; k < axis.bits; ++k) {
            if (votes.used[static_cast<size_t>(k)]) {
                score += ((gray >> k) & 1) ? votes.vote[static_cast<size_t>(k)]
                                           : -votes.vote[static_cast<size_t>(k)];
            }
        }
        if (score > out.best) {
            out.second = out.best;
            out.best = score;
            out.x = x;
        } else if (score > out.second) {
            out.second = score;
        }
    }
    return out;
}

// Whether the strong planes agree with position x: the coarse position they give (most
// significant down to the first weak one) is within half a period of x, and every strong plane
// matches x away from its stripe edges.
bool strongPlanesAgree(const AxisSetup& axis, const GrayVotes& votes, double x,
                       const DecodeOptions& options) {
    int binary = 0;
    int prev = 0;
    int lowestStrong = axis.bits;
    for (int k = axis.bits - 1; k >= 0; --k) {
        if (!votes.strong(k, options.bitMargin)) {
            break;
        }
        int g = votes.vote[static_cast<size_t>(k)] > 0.0 ? 1 : 0;
        prev ^= g;
        binary |= prev << k;
        lowestStrong = k;
    }
    if (lowestStrong < axis.bits) {
        double lo = binary;
        double hi = binary + std::ldexp(1.0, lowestStrong);
        double outside = std::max({0.0, lo - x, x - hi});
        if (outside > 0.5 * axis.period) {
            return false;
        }
    }
    int pos = std::clamp(static_cast<int>(std::floor(x)), 0, (1 << axis.bits) - 1);
    int gray = pos ^ (pos >> 1);
    for (int k = 0; k < axis.bits; ++k) {
        if (!votes.strong(k, options.bitMargin)) {
            continue;
        }
        bool predicted = ((gray >> k) & 1) != 0;
        if (predicted != (votes.vote[static_cast<size_t>(k)] > 0.0) &&
            distanceToTransition(x, k) > kTransitionTolerance) {
            return false;
        }
    }
    return true;
}

AxisDecode decodeAxis(const Captures& cap, const AxisSetup& axis, const AxisPhase& phase,
                      double scale, size_t i, double range, double noiseSigma,
                      const DecodeOptions& options) {
    AxisDecode out;
    double amplitude = phase.amplitude[i];
    double modulation = 2.0 * amplitude / range;
    double xf = phase.wrapped[i] / kTwoPi * axis.period;
    // Phase noise of an N-step fit: sigma_phi = sigma_n * sqrt(2 / N) / amplitude.
    out.stdDev = amplitude > 0.0
                     ? axis.period / kTwoPi * noiseSigma * std::sqrt(2.0 / axis.steps) / amplitude
                     : std::numeric_limits<double>::infinity();
    const GrayVotes votes = grayVotes(cap, axis, scale, i, range, options);
    const PeriodChoice choice = choosePeriod(axis, votes, xf);
    out.coord = choice.x;

    if (modulation < options.minModulation || out.stdDev > options.maxCoordinateStdDev) {
        out.flag = CorrespondenceFlag::LowContrast;
        return out;
    }
    out.flag = CorrespondenceFlag::Inconsistent;
    if (!votes.anyUsed || (choice.periods > 1 && choice.best - choice.second <
                                                     kMinScoreGapInMargins * options.bitMargin)) {
        return out;
    }
    if (!strongPlanesAgree(axis, votes, choice.x, options)) {
        return out;
    }
    out.flag = CorrespondenceFlag::Valid;
    out.confidence =
        std::min(1.0, modulation) * std::max(0.0, 1.0 - out.stdDev / options.maxCoordinateStdDev);
    return out;
}

// White - black per pixel, whether it is lit enough to decode, and the phase-fit residual
// variances of the pixels fit to estimate the camera noise from (lit, unsaturated, modulated).
struct LitRange {
    std::vector<double> range;
    std::vector<std::uint8_t> lit;
    std::vector<double> variances;
};

LitRange litRange(const Captures& cap, const AxisPhase& phaseX, const AxisPhase& phaseY,
                  size_t count, const DecodeOptions& options) {
    LitRange out;
    out.range.resize(count);
    out.lit.resize(count);
    for (size_t i = 0; i < count; ++i) {
        out.range[i] = cap.get(cap.layout.white(), i) - cap.get(cap.layout.black(), i);
        bool ok = out.range[i] >= options.minContrast;
        out.lit[i] = ok ? 1 : 0;
        if (ok && cap.get(cap.layout.white(), i) < options.saturationLevel) {
            for (const AxisPhase* p : {&phaseX, &phaseY}) {
                if (2.0 * p->amplitude[i] / out.range[i] >= options.minModulation) {
                    out.variances.push_back(p->residualVariance[i]);
                }
            }
        }
    }
    return out;
}

// Projector pixels per camera pixel along one axis: the caller's figure, or estimated per pixel.
std::vector<double> axisScale(const AxisPhase& phase, const std::vector<std::uint8_t>& lit,
                              int width, int height, int period, const DecodeOptions& options) {
    if (options.projectorPixelsPerCameraPixel > 0.0) {
        return std::vector<double>(lit.size(), options.projectorPixelsPerCameraPixel);
    }
    return estimateScale(phase.wrapped, lit, width, height, period);
}

// A lit camera pixel's correspondence from its two axes: saturation first (the phase is biased),
// then the worse axis's flag; valid only when both are, as confident as the weaker.
Correspondence combineAxes(const AxisDecode& dx, const AxisDecode& dy, bool saturated) {
    Correspondence out;
    out.projector = glm::dvec2(dx.coord, dy.coord);
    out.stdDev = glm::dvec2(dx.stdDev, dy.stdDev);
    if (saturated) {
        out.flag = CorrespondenceFlag::Saturated;
    } else if (dx.flag == CorrespondenceFlag::LowContrast ||
               dy.flag == CorrespondenceFlag::LowContrast) {
        out.flag = CorrespondenceFlag::LowContrast;
    } else if (dx.flag == CorrespondenceFlag::Inconsistent ||
               dy.flag == CorrespondenceFlag::Inconsistent) {
        out.flag = CorrespondenceFlag::Inconsistent;
    } else {
        out.flag = CorrespondenceFlag::Valid;
        out.confidence = static_cast<float>(std::min(dx.confidence, dy.confidence));
    }
    return out;
}

Status validateCaptures(const display::PatternLayout& layout,
                        const std::vector<GreyImage>& captures, const char* who) {
    if (static_cast<int>(captures.size()) != layout.count()) {
        std::ostringstream msg;
        msg << who << ": expected " << layout.count()
            << " captures (display::PatternLayout order), got " << captures.size();
        return makeError(msg.str());
    }
    const GreyImage& first = captures.front();
    for (size_t f = 0; f < captures.size(); ++f) {
        const GreyImage& img = captures[f];
        if (img.width <= 0 || img.height <= 0 || img.width != first.width ||
            img.height != first.height ||
            img.pixels.size() != static_cast<size_t>(img.width) * static_cast<size_t>(img.height)) {
            std::ostringstream msg;
            msg << who << ": capture " << f << " is " << img.width << "x" << img.height << " with "
                << img.pixels.size() << " pixels; expected all " << first.width << "x"
                << first.height;
            return makeError(msg.str());
        }
        for (size_t i = 0; i < img.pixels.size(); ++i) {
            if (!std::isfinite(img.pixels[i])) {
                std::ostringstream msg;
                msg << who << ": capture " << f << " pixel " << i << " is not finite";
                return makeError(msg.str());
            }
        }
    }
    return {};
}

} // namespace

const char* toString(CorrespondenceFlag flag) {
    switch (flag) {
    case CorrespondenceFlag::Valid:
        return "valid";
    case CorrespondenceFlag::LowContrast:
        return "low contrast";
    case CorrespondenceFlag::Saturated:
        return "saturated";
    case CorrespondenceFlag::Inconsistent:
        return "inconsistent";
    }
    return "?";
}

Expected<CorrespondenceMap> decodeStructuredLight(const display::PatternConfig& config,
                                                  const std::vector<GreyImage>& captures,
                                                  const DecodeOptions& options) {
    auto layout = display::patternLayout(config);
    if (!layout) {
        return Error{"decodeStructuredLight: " + layout.error().message};
    }
    if (Status s = validateCaptures(*layout, captures, "decodeStructuredLight"); !s) {
        return s.error();
    }
    if (options.droppedGrayPlanes < 0 ||
        options.droppedGrayPlanes > log2Exact(config.phasePeriod)) {
        return Error{"decodeStructuredLight: " + std::to_string(options.droppedGrayPlanes) +
                     " dropped Gray planes outside 0.." +
                     std::to_string(log2Exact(config.phasePeriod)) +
                     " (log2 of the phase period: the coarser planes number the periods)"};
    }
    Captures cap{*layout, captures};
    int width = captures.front().width;
    int height = captures.front().height;
    size_t count = static_cast<size_t>(width) * static_cast<size_t>(height);
    int steps = config.phaseSteps;

    AxisPhase phaseX = fitPhase(cap, layout->phaseColumn(0), steps, count);
    AxisPhase phaseY = fitPhase(cap, layout->phaseRow(0), steps, count);

    const LitRange lr = litRange(cap, phaseX, phaseY, count, options);
    const std::vector<double>& range = lr.range;
    const std::vector<std::uint8_t>& lit = lr.lit;
    double noiseSigma = estimateNoise(lr.variances, steps - 3, options.noiseFloor);

    // Mixed pixels: compare with the brightest nearby range, smoothed first so that the
    // maximum of a noisy neighbourhood is not itself noise, and allow 3 sigma of the
    // white - black difference's noise.
    std::vector<double> localMax = maxFilter(boxFilter(range, width, height, kRangeSmoothRadius),
                                             width, height, options.partialLitRadius);
    double rangeNoise = 3.0 * std::sqrt(2.0) * noiseSigma;

    const std::vector<double> scaleX =
        axisScale(phaseX, lit, width, height, config.phasePeriod, options);
    const std::vector<double> scaleY =
        axisScale(phaseY, lit, width, height, config.phasePeriod, options);

    int periodBits = log2Exact(config.phasePeriod);
    // Planes below period / 4 carry nothing the phase lacks; period / 4 and period / 2 stay as
    // they resolve which side of a period border the phase is on.
    int lowestBit = std::max(0, periodBits - 2);
    AxisSetup axisX{
        config.projectorWidth, layout->columnBits, config.phasePeriod, steps, lowestBit, true};
    AxisSetup axisY{
        config.projectorHeight, layout->rowBits, config.phasePeriod, steps, lowestBit, false};

    CorrespondenceMap map;
    map.width = width;
    map.height = height;
    map.noiseSigma = noiseSigma;
    map.pixels.resize(count);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (size_t i = 0; i < count; ++i) {
        Correspondence& out = map.pixels[i];
        if (!lit[i] || range[i] < options.partialLitFraction * localMax[i] - rangeNoise) {
            out.projector = glm::dvec2(nan);
            out.flag = CorrespondenceFlag::LowContrast;
            continue;
        }
        AxisDecode dx = decodeAxis(cap, axisX, phaseX, scaleX[i], i, range[i], noiseSigma, options);
        AxisDecode dy = decodeAxis(cap, axisY, phaseY, scaleY[i], i, range[i], noiseSigma, options);
        out = combineAxes(dx, dy, cap.get(layout->white(), i) >= options.saturationLevel);
    }
    return map;
}

} // namespace speculum::calibration

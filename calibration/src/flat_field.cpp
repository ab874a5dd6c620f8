#include "speculum/calibration/flat_field.h"

#include "speculum/calibration/wall_sim.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <string>

namespace speculum::calibration {

namespace {

// A pixel at or above this DN may have clipped (the simulated and most real sensors saturate
// at 255; one DN below leaves room for a response that rounds up).
constexpr double kSaturatedDn = 254.0;
// Blocks darker than this share of the brightest are outside what the target lit (a fisheye's
// image circle, the diffuser's rim) and left out of the fit.
constexpr double kDarkShare = 0.1;
// The fit needs the target over most of the view: at least this share of the blocks usable.
constexpr double kMinUsedShare = 0.25;

} // namespace

Expected<FlatFieldFit> fitCameraFlatField(const std::vector<GreyImage>& images, double cameraGamma,
                                          const FlatFieldOptions& options) {
    const std::string who = "fitCameraFlatField: ";
    if (images.empty()) {
        return makeError(who + "no image of the uniformly lit target");
    }
    if (!(cameraGamma > 0.0) || !std::isfinite(cameraGamma)) {
        return makeError(who + "camera response exponent " + std::to_string(cameraGamma) +
                         " (must be > 0)");
    }
    if (options.blockPx < 1 || !(options.smoothBlocks >= 0.0)) {
        return makeError(who + "block " + std::to_string(options.blockPx) + " px, smoothing " +
                         std::to_string(options.smoothBlocks) +
                         " blocks (block >= 1, smoothing >= 0)");
    }
    const int w = images.front().width, h = images.front().height;
    for (size_t k = 0; k < images.size(); ++k) {
        const GreyImage& img = images[k];
        if (img.width != w || img.height != h ||
            img.pixels.size() != static_cast<size_t>(w) * static_cast<size_t>(h) || w <= 0) {
            return makeError(who + "image " + std::to_string(k) + " is " +
                             std::to_string(img.width) + "x" + std::to_string(img.height) +
                             ", image 0 " + std::to_string(w) + "x" + std::to_string(h));
        }
    }

    // Blocks: the mean linear value of the pixels that did not saturate in any image.
    const int b = options.blockPx;
    const int bw = (w + b - 1) / b, bh = (h + b - 1) / b;
    std::vector<double> value(static_cast<size_t>(bw) * bh, 0.0);
    std::vector<double> cx(value.size(), 0.0), cy(value.size(), 0.0);
    std::vector<int> count(value.size(), 0);
    long saturated = 0;
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            const size_t i = static_cast<size_t>(y) * w + x;
            double sum = 0.0;
            bool clipped = false;
            for (const GreyImage& img : images) {
                const double dn = img.pixels[i];
                if (!std::isfinite(dn)) {
                    return makeError(who + "pixel (" + std::to_string(x) + ", " +
                                     std::to_string(y) + ") is not finite");
                }
                clipped = clipped || dn >= kSaturatedDn;
                sum += 255.0 * std::pow(std::clamp(dn / 255.0, 0.0, 1.0), cameraGamma);
            }
            if (clipped) {
                ++saturated;
                continue;
            }
            const size_t c = static_cast<size_t>(y / b) * bw + x / b;
            value[c] += sum / static_cast<double>(images.size());
            cx[c] += x;
            cy[c] += y;
            ++count[c];
        }
    }
    double brightest = 0.0;
    for (size_t c = 0; c < value.size(); ++c) {
        if (count[c] > 0) {
            value[c] /= count[c];
            cx[c] /= count[c];
            cy[c] /= count[c];
            brightest = std::max(brightest, value[c]);
        }
    }
    if (static_cast<double>(saturated) > 0.5 * w * h) {
        return makeError(who + std::to_string(100 * saturated / (static_cast<long>(w) * h)) +
                         " % of the pixels are saturated: take the target at a shorter exposure");
    }
    // A target this dark holds the fall-off in a few DN, under the sensor's noise.
    if (!(brightest >= 16.0)) {
        return makeError(who + "the target is too dark (brightest block " +
                         std::to_string(brightest) + " DN linear): take it at a longer exposure");
    }
    std::vector<size_t> used;
    for (size_t c = 0; c < value.size(); ++c) {
        if (count[c] > 0 && value[c] >= kDarkShare * brightest) {
            used.push_back(c);
        }
    }
    if (static_cast<double>(used.size()) < kMinUsedShare * static_cast<double>(value.size())) {
        return makeError(who + "only " + std::to_string(used.size()) + " of " +
                         std::to_string(value.size()) +
                         " blocks are lit and unsaturated: the target must fill the view");
    }

    // Blocks left out take their nearest used neighbour's value (grown ring by ring), so the
    // smoothing below sees no hole; the blocks, smoothed by a Gaussian of `smoothBlocks`,
    // are interpolated bilinearly between block centres.
    std::vector<double> v(value.size(), 0.0);
    std::vector<char> have(value.size(), 0);
    for (size_t c : used) {
        v[c] = value[c] / brightest;
        have[c] = 1;
    }
    for (bool grew = true; grew;) {
        grew = false;
        std::vector<char> next = have;
        for (int by = 0; by < bh; ++by) {
            for (int bx = 0; bx < bw; ++bx) {
                const size_t c = static_cast<size_t>(by) * bw + bx;
                if (have[c]) {
                    continue;
                }
                double sum = 0.0;
                int n = 0;
                for (int dy = -1; dy <= 1; ++dy) {
                    for (int dx = -1; dx <= 1; ++dx) {
                        const int x = bx + dx, y = by + dy;
                        if (x >= 0 && y >= 0 && x < bw && y < bh &&
                            have[static_cast<size_t>(y) * bw + x]) {
                            sum += v[static_cast<size_t>(y) * bw + x];
                            ++n;
                        }
                    }
                }
                if (n > 0) {
                    v[c] = sum / n;
                    next[c] = 1;
                    grew = true;
                }
            }
        }
        have = std::move(next);
    }
    std::vector<double> smooth = v;
    if (options.smoothBlocks > 0.0) {
        gaussianBlur(smooth, bw, bh, options.smoothBlocks);
    }

    FlatFieldFit fit;
    fit.width = w;
    fit.height = h;
    double sq = 0.0, weight = 0.0, top = 0.0, lowest = 1e300;
    for (size_t c : used) {
        const double rel = v[c] / smooth[c] - 1.0;
        sq += count[c] * rel * rel;
        weight += count[c];
        top = std::max(top, smooth[c]);
        lowest = std::min(lowest, smooth[c]);
        fit.usedPixels += count[c];
    }
    fit.rmsResidual = std::sqrt(sq / weight);
    auto at = [&](int x, int y) {
        return smooth[static_cast<size_t>(std::clamp(y, 0, bh - 1)) * bw +
                      std::clamp(x, 0, bw - 1)];
    };
    fit.gain.resize(static_cast<size_t>(w) * h);
    for (int y = 0; y < h; ++y) {
        // Block k's centre is at pixel k b + (b - 1) / 2.
        const double fy = (y - (b - 1) / 2.0) / b;
        const int y0 = static_cast<int>(std::floor(fy));
        const double ty = fy - y0;
        for (int x = 0; x < w; ++x) {
            const double fx = (x - (b - 1) / 2.0) / b;
            const int x0 = static_cast<int>(std::floor(fx));
            const double tx = fx - x0;
            const double g = (1 - ty) * ((1 - tx) * at(x0, y0) + tx * at(x0 + 1, y0)) +
                             ty * ((1 - tx) * at(x0, y0 + 1) + tx * at(x0 + 1, y0 + 1));
            fit.gain[static_cast<size_t>(y) * w + x] = std::clamp(g, lowest, top) / top;
        }
    }
    fit.minGain = lowest / top;
    return fit;
}

Expected<FlatFieldFit> loadCameraFlatField(const std::filesystem::path& file, int width, int height,
                                           double cameraGamma, const FlatFieldOptions& options) {
    const std::string who = "loadCameraFlatField: '" + file.string() + "': ";
    std::error_code ec;
    if (!std::filesystem::is_regular_file(file, ec)) {
        return makeError(who + "no such file");
    }
    cv::Mat m;
    try {
        m = cv::imread(file.string(), cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception& e) {
        return makeError(who + "OpenCV: " + e.what());
    }
    if (m.empty()) {
        return makeError(who + "not an image OpenCV can read (8- or 16-bit PNG or TIFF)");
    }
    if (m.depth() != CV_8U && m.depth() != CV_16U) {
        return makeError(who + "pixels are neither 8- nor 16-bit integers");
    }
    if (m.cols != width || m.rows != height) {
        return makeError(who + std::to_string(m.cols) + "x" + std::to_string(m.rows) +
                         ", the camera is " + std::to_string(width) + "x" + std::to_string(height));
    }
    const double toDn = m.depth() == CV_16U ? 1.0 / 257.0 : 1.0;
    const int channels = std::min(m.channels(), 3); // an alpha channel is not light
    GreyImage img{width, height, std::vector<float>(static_cast<size_t>(width) * height)};
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            double sum = 0.0;
            for (int c = 0; c < channels; ++c) {
                sum += m.depth() == CV_16U
                           ? static_cast<double>(m.ptr<std::uint16_t>(y)[x * m.channels() + c])
                           : static_cast<double>(m.ptr<std::uint8_t>(y)[x * m.channels() + c]);
            }
            img.pixels[static_cast<size_t>(y) * width + x] =
                static_cast<float>(toDn * sum / channels);
        }
    }
    auto fit = fitCameraFlatField({img}, cameraGamma, options);
    if (!fit) {
        return makeError(who + fit.error().message);
    }
    return fit;
}

} // namespace speculum::calibration

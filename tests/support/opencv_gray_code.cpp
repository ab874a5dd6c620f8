#include "opencv_gray_code.h"

#include <opencv2/core.hpp>
#include <opencv2/structured_light/graycodepattern.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>

namespace speculum::test {

using display::PatternConfig;

namespace {

GreyImage fromMat(const cv::Mat& m) {
    GreyImage img;
    img.width = m.cols;
    img.height = m.rows;
    img.pixels.resize(static_cast<size_t>(m.cols) * static_cast<size_t>(m.rows));
    for (int y = 0; y < m.rows; ++y) {
        const auto* row = m.ptr<std::uint8_t>(y);
        for (int x = 0; x < m.cols; ++x) {
            img.pixels[static_cast<size_t>(y) * static_cast<size_t>(m.cols) +
                       static_cast<size_t>(x)] = row[x];
        }
    }
    return img;
}

cv::Mat toMat(const GreyImage& img) {
    cv::Mat m(img.height, img.width, CV_8U);
    for (int y = 0; y < img.height; ++y) {
        auto* row = m.ptr<std::uint8_t>(y);
        for (int x = 0; x < img.width; ++x) {
            row[x] = static_cast<std::uint8_t>(std::clamp(std::lround(img.at(x, y)), 0L, 255L));
        }
    }
    return m;
}

cv::Ptr<cv::structured_light::GrayCodePattern> makeGrayCode(const PatternConfig& config) {
    cv::structured_light::GrayCodePattern::Params params;
    params.width = config.projectorWidth;
    params.height = config.projectorHeight;
    return cv::structured_light::GrayCodePattern::create(params);
}

} // namespace

Expected<std::vector<GreyImage>> generatePatterns(const PatternConfig& config) {
    auto layout = display::patternLayout(config);
    if (!layout) {
        return layout.error();
    }
    auto gray = makeGrayCode(config);
    std::vector<cv::Mat> planes;
    gray->generate(planes);
    cv::Mat black;
    cv::Mat white;
    gray->getImagesForShadowMasks(black, white);
    if (static_cast<int>(planes.size()) != 2 * (layout->columnBits + layout->rowBits)) {
        std::ostringstream msg;
        msg << "generatePatterns: OpenCV generated " << planes.size()
            << " Gray-code planes, expected " << 2 * (layout->columnBits + layout->rowBits);
        return makeError(msg.str());
    }
    std::vector<GreyImage> out;
    out.reserve(static_cast<size_t>(layout->count()));
    out.push_back(fromMat(white));
    out.push_back(fromMat(black));
    for (const auto& p : planes) {
        out.push_back(fromMat(p));
    }
    for (int k = layout->phaseColumn(0); k < layout->count(); ++k) {
        auto phase = display::generatePattern(config, k);
        if (!phase) {
            return phase.error();
        }
        out.push_back(std::move(phase).value());
    }
    return out;
}

Expected<OpenCvGrayCodeResult> decodeGrayCodeWithOpenCv(const PatternConfig& config,
                                                        const std::vector<GreyImage>& captures,
                                                        double minContrast, int whiteThreshold) {
    auto layout = display::patternLayout(config);
    if (!layout) {
        return makeError("decodeGrayCodeWithOpenCv: " + layout.error().message);
    }
    if (static_cast<int>(captures.size()) != layout->count()) {
        std::ostringstream msg;
        msg << "decodeGrayCodeWithOpenCv: expected " << layout->count()
            << " captures (PatternLayout order), got " << captures.size();
        return makeError(msg.str());
    }
    const int width = captures.front().width;
    const int height = captures.front().height;
    for (size_t f = 0; f < captures.size(); ++f) {
        const GreyImage& img = captures[f];
        if (width <= 0 || height <= 0 || img.width != width || img.height != height ||
            img.pixels.size() != static_cast<size_t>(width) * static_cast<size_t>(height)) {
            std::ostringstream msg;
            msg << "decodeGrayCodeWithOpenCv: capture " << f << " is " << img.width << "x"
                << img.height << " with " << img.pixels.size() << " pixels; expected all " << width
                << "x" << height;
            return makeError(msg.str());
        }
        if (!std::all_of(img.pixels.begin(), img.pixels.end(),
                         [](float v) { return std::isfinite(v); })) {
            std::ostringstream msg;
            msg << "decodeGrayCodeWithOpenCv: capture " << f << " has a non-finite pixel";
            return makeError(msg.str());
        }
    }
    std::vector<cv::Mat> planes;
    for (int f = layout->grayColumn(0, false); f < layout->phaseColumn(0); ++f) {
        planes.push_back(toMat(captures[static_cast<size_t>(f)]));
    }
    auto gray = makeGrayCode(config);
    gray->setWhiteThreshold(static_cast<size_t>(whiteThreshold));
    OpenCvGrayCodeResult out;
    out.width = width;
    out.height = height;
    out.projector.assign(static_cast<size_t>(width) * static_cast<size_t>(height), glm::ivec2(-1));
    out.decoded.assign(out.projector.size(), 0);
    const GreyImage& white = captures[static_cast<size_t>(layout->white())];
    const GreyImage& black = captures[static_cast<size_t>(layout->black())];
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            if (white.at(x, y) - black.at(x, y) < minContrast) {
                continue;
            }
            ++out.triedPixels;
            cv::Point p;
            // getProjPixel returns true on error.
            if (!gray->getProjPixel(planes, x, y, p)) {
                const size_t i =
                    static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x);
                out.projector[i] = glm::ivec2(p.x, p.y);
                out.decoded[i] = 1;
                ++out.decodedPixels;
            }
        }
    }
    return out;
}

} // namespace speculum::test

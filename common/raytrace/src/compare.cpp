#include "speculum/raytrace/compare.h"

#include "speculum/common/check.h"
#include "speculum/common/color.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>

namespace speculum::raytrace {

PixelMask mirrorMask(const ReferenceImage& ref) {
    return ref.mirror;
}

PixelMask silhouetteMask(const ReferenceImage& ref) {
    const int w = ref.image.width, h = ref.image.height;
    PixelMask m(static_cast<std::size_t>(w) * h, 0);
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            const std::int32_t o = ref.objectAt(x, y);
            for (int dy = -1; dy <= 1 && !m[static_cast<std::size_t>(y) * w + x]; ++dy) {
                for (int dx = -1; dx <= 1; ++dx) {
                    const int nx = std::clamp(x + dx, 0, w - 1), ny = std::clamp(y + dy, 0, h - 1);
                    if (ref.objectAt(nx, ny) != o) {
                        m[static_cast<std::size_t>(y) * w + x] = 1;
                        break;
                    }
                }
            }
        }
    }
    return m;
}

PixelMask maskMinus(const PixelMask& a, const PixelMask& b) {
    SPECULUM_CHECK(a.size() == b.size()) << "maskMinus: sizes " << a.size() << ", " << b.size();
    PixelMask m(a.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
        m[i] = a[i] && !b[i];
    }
    return m;
}

PixelMask interiorNonMirrorMask(const ReferenceImage& ref) {
    PixelMask all(ref.mirror.size());
    for (std::size_t i = 0; i < all.size(); ++i) {
        all[i] = ref.mirror[i] ? 0 : 1;
    }
    return maskMinus(all, silhouetteMask(ref));
}

namespace {

glm::dvec3 lab(const std::uint8_t* p) {
    // sRGB -> linear -> XYZ (D65) -> CIELAB.
    const double r = linearFromSrgb8(p[0]), g = linearFromSrgb8(p[1]), b = linearFromSrgb8(p[2]);
    const double X = (0.4124564 * r + 0.3575761 * g + 0.1804375 * b) / 0.95047;
    const double Y = 0.2126729 * r + 0.7151522 * g + 0.0721750 * b;
    const double Z = (0.0193339 * r + 0.1191920 * g + 0.9503041 * b) / 1.08883;
    auto f = [](double t) {
        constexpr double d = 6.0 / 29.0;
        return t > d * d * d ? std::cbrt(t) : t / (3.0 * d * d) + 4.0 / 29.0;
    };
    const double fx = f(X), fy = f(Y), fz = f(Z);
    return {116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)};
}

} // namespace

double deltaE76(const std::uint8_t* a, const std::uint8_t* b) {
    return glm::length(lab(a) - lab(b));
}

MaskedDiff compareMasked(const ImageRGBA8& actual, const ImageRGBA8& expected,
                         const PixelMask& mask, int threshold) {
    SPECULUM_CHECK(actual.width == expected.width && actual.height == expected.height &&
                   mask.size() == static_cast<std::size_t>(actual.width) * actual.height)
        << "compareMasked: " << actual.width << "x" << actual.height << " against "
        << expected.width << "x" << expected.height << " with a mask of " << mask.size();
    MaskedDiff d;
    double sumAbs = 0.0, sumSq = 0.0;
    std::vector<double> de;
    for (std::size_t i = 0; i < mask.size(); ++i) {
        if (!mask[i]) {
            continue;
        }
        const std::uint8_t* a = &actual.pixels[i * 4];
        const std::uint8_t* b = &expected.pixels[i * 4];
        int worst = 0;
        for (int c = 0; c < 3; ++c) {
            const int diff = std::abs(int(a[c]) - int(b[c]));
            worst = std::max(worst, diff);
            sumAbs += diff;
            sumSq += double(diff) * diff;
        }
        ++d.pixels;
        d.overThreshold += worst > threshold ? 1 : 0;
        d.maxChannelDiff = std::max(d.maxChannelDiff, worst);
        de.push_back(deltaE76(a, b));
    }
    if (d.pixels == 0) {
        return d;
    }
    const double n = 3.0 * static_cast<double>(d.pixels);
    d.meanAbsDiff = sumAbs / n;
    d.psnr = sumSq == 0.0 ? std::numeric_limits<double>::infinity()
                          : 10.0 * std::log10(255.0 * 255.0 / (sumSq / n));
    double sum = 0.0;
    for (double e : de) {
        sum += e;
    }
    d.deltaEMean = sum / static_cast<double>(de.size());
    std::sort(de.begin(), de.end());
    d.deltaEMax = de.back();
    d.deltaEP99 =
        de[static_cast<std::size_t>(std::floor(0.99 * static_cast<double>(de.size() - 1)))];
    return d;
}

ImageRGBA8 diffImage(const ImageRGBA8& actual, const ImageRGBA8& expected, int gain) {
    ImageRGBA8 d = actual;
    for (std::size_t i = 0; i + 3 < d.pixels.size(); i += 4) {
        for (int c = 0; c < 3; ++c) {
            d.pixels[i + c] = static_cast<std::uint8_t>(std::min(
                255, gain * std::abs(int(actual.pixels[i + c]) - int(expected.pixels[i + c]))));
        }
        d.pixels[i + 3] = 255;
    }
    return d;
}

} // namespace speculum::raytrace

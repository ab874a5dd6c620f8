#include "speculum/common/image.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>

namespace speculum {

Status writeImage(const ImageRGBA8& image, const std::filesystem::path& file) {
    SPECULUM_CHECK(image.pixels.size() == static_cast<size_t>(image.width) * image.height * 4)
        << "writeImage: pixel buffer does not match " << image.width << "x" << image.height;
    std::error_code ec;
    if (file.has_parent_path()) {
        std::filesystem::create_directories(file.parent_path(), ec);
    }
    auto out = OIIO::ImageOutput::create(file.string());
    if (!out) {
        return makeError("writeImage: no image writer for '" + file.string() +
                         "': " + OIIO::geterror());
    }
    OIIO::ImageSpec spec(image.width, image.height, 4, OIIO::TypeDesc::UINT8);
    if (!out->open(file.string(), spec)) {
        return makeError("writeImage: cannot open '" + file.string() + "': " + out->geterror());
    }
    if (!out->write_image(OIIO::TypeDesc::UINT8, image.pixels.data())) {
        return makeError("writeImage: cannot write '" + file.string() + "': " + out->geterror());
    }
    out->close();
    return {};
}

namespace {
template <typename T>
Expected<std::vector<T>> readPixels(const std::filesystem::path& file, OIIO::TypeDesc type,
                                    int channels, int& width, int& height, const char* what) {
    if (!std::filesystem::exists(file)) {
        return makeError(std::string(what) + ": image file '" + file.string() + "' does not exist");
    }
    auto in = OIIO::ImageInput::open(file.string());
    if (!in) {
        return makeError(std::string(what) + ": cannot open '" + file.string() +
                         "': " + OIIO::geterror());
    }
    const OIIO::ImageSpec& spec = in->spec();
    width = spec.width;
    height = spec.height;
    // 16k x 16k is far beyond any probe or texture we use; larger means a corrupt header.
    constexpr int kMaxSide = 16384;
    if (width <= 0 || height <= 0 || width > kMaxSide || height > kMaxSide || spec.nchannels < 1) {
        return makeError(std::string(what) + ": '" + file.string() + "' has unusable size " +
                         std::to_string(width) + "x" + std::to_string(height));
    }
    std::vector<T> src(static_cast<size_t>(width) * height * spec.nchannels);
    if (!in->read_image(0, 0, 0, spec.nchannels, type, src.data())) {
        return makeError(std::string(what) + ": cannot read '" + file.string() +
                         "': " + in->geterror());
    }
    std::vector<T> dst(static_cast<size_t>(width) * height * channels);
    const T opaque = std::is_same_v<T, float> ? T(1) : T(255);
    for (size_t i = 0; i < static_cast<size_t>(width) * height; ++i) {
        for (int c = 0; c < channels; ++c) {
            T v;
            if (c < spec.nchannels) {
                v = src[i * spec.nchannels + c];
            } else if (c < 3) {
                v = src[i * spec.nchannels]; // grey -> RGB
            } else {
                v = opaque;
            }
            dst[i * channels + c] = v;
        }
    }
    return dst;
}
} // namespace

Expected<ImageRGBA8> readImageRGBA8(const std::filesystem::path& file) {
    ImageRGBA8 img;
    auto px = readPixels<std::uint8_t>(file, OIIO::TypeDesc::UINT8, 4, img.width, img.height,
                                       "readImageRGBA8");
    if (!px) {
        return px.error();
    }
    img.pixels = std::move(px.value());
    return img;
}

Expected<ImageRGBF> readImageRGBF(const std::filesystem::path& file) {
    ImageRGBF img;
    auto px =
        readPixels<float>(file, OIIO::TypeDesc::FLOAT, 3, img.width, img.height, "readImageRGBF");
    if (!px) {
        return px.error();
    }
    for (float v : px.value()) {
        if (!std::isfinite(v)) {
            return makeError("readImageRGBF: '" + file.string() + "' contains non-finite texels");
        }
    }
    img.pixels = std::move(px.value());
    return img;
}

ImageDiff compareImages(const ImageRGBA8& a, const ImageRGBA8& b, int threshold) {
    SPECULUM_CHECK(a.width == b.width && a.height == b.height)
        << "compareImages: sizes " << a.width << "x" << a.height << " and " << b.width << "x"
        << b.height;
    ImageDiff d;
    d.width = a.width;
    d.height = a.height;
    d.diffImage.width = a.width;
    d.diffImage.height = a.height;
    d.diffImage.pixels.assign(a.pixels.size(), 0);
    double sum = 0.0;
    for (size_t i = 0; i < a.pixels.size(); i += 4) {
        int pixelMax = 0;
        for (size_t c = 0; c < 3; ++c) {
            int diff = std::abs(int(a.pixels[i + c]) - int(b.pixels[i + c]));
            pixelMax = std::max(pixelMax, diff);
            sum += diff;
            d.diffImage.pixels[i + c] = static_cast<std::uint8_t>(std::min(255, diff * 8));
        }
        d.diffImage.pixels[i + 3] = 255;
        d.maxChannelDiff = std::max(d.maxChannelDiff, pixelMax);
        if (pixelMax > threshold) {
            ++d.pixelsOverThreshold;
        }
    }
    size_t n = a.pixels.size() / 4 * 3;
    d.meanAbsDiff = n ? sum / static_cast<double>(n) : 0.0;
    return d;
}

double nonUniformFraction(const ImageRGBA8& image) {
    if (image.pixels.empty()) {
        return 0.0;
    }
    std::map<std::uint32_t, long> counts;
    for (size_t i = 0; i < image.pixels.size(); i += 4) {
        std::uint32_t key =
            image.pixels[i] | (image.pixels[i + 1] << 8) | (image.pixels[i + 2] << 16);
        ++counts[key];
    }
    auto mode = std::max_element(counts.begin(), counts.end(), [](auto& x, auto& y) {
                    return x.second < y.second;
                })->first;
    int mr = mode & 0xff, mg = (mode >> 8) & 0xff, mb = (mode >> 16) & 0xff;
    long different = 0;
    for (size_t i = 0; i < image.pixels.size(); i += 4) {
        int diff = std::max({std::abs(image.pixels[i] - mr), std::abs(image.pixels[i + 1] - mg),
                             std::abs(image.pixels[i + 2] - mb)});
        if (diff > 8) {
            ++different;
        }
    }
    return static_cast<double>(different) / static_cast<double>(image.pixels.size() / 4);
}

} // namespace speculum

namespace speculum {

double bilinearBlackOutside(const std::vector<float>& pixels, int width, int height,
                            int channels, int c, double x, double y) {
    const int x0 = static_cast<int>(std::floor(x));
    const int y0 = static_cast<int>(std::floor(y));
    const double tx = x - x0;
    const double ty = y - y0;
    auto at = [&](int px, int py) -> double {
        if (px < 0 || py < 0 || px >= width || py >= height) {
            return 0.0;
        }
        return pixels[(static_cast<size_t>(py) * static_cast<size_t>(width) +
                       static_cast<size_t>(px)) *
                          static_cast<size_t>(channels) +
                      static_cast<size_t>(c)];
    };
    return (1.0 - ty) * ((1.0 - tx) * at(x0, y0) + tx * at(x0 + 1, y0)) +
           ty * ((1.0 - tx) * at(x0, y0 + 1) + tx * at(x0 + 1, y0 + 1));
}

} // namespace speculum

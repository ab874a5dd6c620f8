#include "speculum/common/image.h"

#include "image_codecs.h"
#include "speculum/common/pfm.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>

namespace speculum {

namespace {

enum class Format { Png, Jpeg, Hdr, Pfm, Exr, Unknown };

constexpr const char* kReadableFormats =
    "PNG, JPEG, Radiance HDR (RGBE), PFM and OpenEXR are supported";

// By content, not by name: a texture saved as .png by a JPEG encoder still reads, and a file
// that is neither is named as such instead of failing inside the wrong decoder.
Format sniff(const std::filesystem::path& file) {
    std::array<unsigned char, 8> m{};
    std::ifstream in(file, std::ios::binary);
    in.read(reinterpret_cast<char*>(m.data()), m.size());
    const auto n = static_cast<std::size_t>(in.gcount());
    constexpr std::array<unsigned char, 8> kPng = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    if (n >= 8 && m == kPng) {
        return Format::Png;
    }
    if (n >= 3 && m[0] == 0xff && m[1] == 0xd8 && m[2] == 0xff) {
        return Format::Jpeg;
    }
    if (n >= 2 && m[0] == '#' && m[1] == '?') {
        return Format::Hdr;
    }
    if (n >= 3 && m[0] == 'P' && (m[1] == 'F' || m[1] == 'f') &&
        (m[2] == '\n' || m[2] == '\r' || m[2] == ' ' || m[2] == '\t')) {
        return Format::Pfm;
    }
    if (n >= 4 && m[0] == 0x76 && m[1] == 0x2f && m[2] == 0x31 && m[3] == 0x01) {
        return Format::Exr;
    }
    return Format::Unknown;
}

std::string lowerExtension(const std::filesystem::path& file) {
    std::string ext = file.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return ext;
}

// The checks every reader shares: the file is there, is a file, and is a format we decode.
Expected<Format> openable(const std::filesystem::path& file, const char* function) {
    std::error_code ec;
    if (!std::filesystem::exists(file, ec)) {
        return makeError(std::string(function) + ": image file '" + file.string() +
                         "' does not exist");
    }
    if (!std::filesystem::is_regular_file(file, ec)) {
        return codec::fileError(function, file, "is not a regular file");
    }
    const Format format = sniff(file);
    if (format == Format::Unknown) {
        return codec::fileError(
            function, file, std::string("is in an unsupported format (") + kReadableFormats + ")");
    }
    return format;
}

Expected<ImageRGBF> decodePfmRgb(const std::filesystem::path& file, const char* function) {
    PfmRead r = readPfmFile(file);
    if (r.failure != PfmFailure::None) {
        return codec::fileError(
            function, file,
            (r.failure == PfmFailure::Truncated ? "is truncated: " : "is not a readable PFM: ") +
                r.reason);
    }
    ImageRGBF image{r.image.width, r.image.height, {}};
    if (r.image.channels == 3) {
        image.pixels = std::move(r.image.data);
    } else {
        image.pixels.resize(r.image.data.size() * 3);
        for (std::size_t i = 0; i < r.image.data.size(); ++i) {
            image.pixels[i * 3] = image.pixels[i * 3 + 1] = image.pixels[i * 3 + 2] =
                r.image.data[i];
        }
    }
    return image;
}

// Float to byte as OpenImageIO converted: clamped to [0, 1], rounded. NaN becomes 0.
std::uint8_t toByte(float v) {
    if (!(v > 0.0f)) {
        return 0;
    }
    return v >= 1.0f ? 255 : static_cast<std::uint8_t>(std::lround(v * 255.0f));
}

ImageRGBA8 toRGBA8(const ImageRGBF& f) {
    ImageRGBA8 image{f.width, f.height, std::vector<std::uint8_t>(f.pixels.size() / 3 * 4)};
    for (std::size_t i = 0; i < f.pixels.size() / 3; ++i) {
        for (int c = 0; c < 3; ++c) {
            image.pixels[i * 4 + c] = toByte(f.pixels[i * 3 + c]);
        }
        image.pixels[i * 4 + 3] = 255;
    }
    return image;
}

ImageRGBF toRGBF(const ImageRGBA8& b) {
    ImageRGBF image{b.width, b.height, std::vector<float>(b.pixels.size() / 4 * 3)};
    for (std::size_t i = 0; i < b.pixels.size() / 4; ++i) {
        for (int c = 0; c < 3; ++c) {
            image.pixels[i * 3 + c] = static_cast<float>(b.pixels[i * 4 + c]) / 255.0f;
        }
    }
    return image;
}

} // namespace

Status writeImage(const ImageRGBA8& image, const std::filesystem::path& file) {
    SPECULUM_CHECK(image.pixels.size() == static_cast<size_t>(image.width) * image.height * 4)
        << "writeImage: pixel buffer does not match " << image.width << "x" << image.height;
    const std::string ext = lowerExtension(file);
    if (ext != ".png" && ext != ".exr") {
        return makeError("writeImage: no image writer for '" + file.string() +
                         "': writeImage writes .png and .exr");
    }
    if (image.width < 1 || image.height < 1) {
        return makeError("writeImage: cannot write '" + file.string() + "': the image is " +
                         std::to_string(image.width) + "x" + std::to_string(image.height));
    }
    std::error_code ec;
    if (file.has_parent_path()) {
        std::filesystem::create_directories(file.parent_path(), ec);
    }
    return ext == ".png" ? codec::encodePng(image, file, "writeImage")
                         : codec::encodeExr(image, file, "writeImage");
}

Expected<ImageRGBA8> readImageRGBA8(const std::filesystem::path& file) {
    constexpr const char* kFunction = "readImageRGBA8";
    auto format = openable(file, kFunction);
    if (!format) {
        return format.error();
    }
    switch (*format) {
    case Format::Png:
        return codec::decodePng(file, kFunction);
    case Format::Jpeg:
        return codec::decodeJpeg(file, kFunction);
    case Format::Hdr: {
        auto f = codec::decodeHdr(file, kFunction);
        return f ? Expected<ImageRGBA8>(toRGBA8(*f)) : f.error();
    }
    case Format::Pfm: {
        auto f = decodePfmRgb(file, kFunction);
        return f ? Expected<ImageRGBA8>(toRGBA8(*f)) : f.error();
    }
    case Format::Exr: {
        auto f = codec::decodeExr(file, kFunction);
        if (!f) {
            return f.error();
        }
        ImageRGBA8 image{f->width, f->height, std::vector<std::uint8_t>(f->pixels.size())};
        std::transform(f->pixels.begin(), f->pixels.end(), image.pixels.begin(), toByte);
        return image;
    }
    case Format::Unknown:
        break;
    }
    return codec::fileError(kFunction, file, "is in an unsupported format");
}

Expected<ImageRGBF> readImageRGBF(const std::filesystem::path& file) {
    constexpr const char* kFunction = "readImageRGBF";
    auto format = openable(file, kFunction);
    if (!format) {
        return format.error();
    }
    Expected<ImageRGBF> image = codec::fileError(kFunction, file, "is in an unsupported format");
    switch (*format) {
    case Format::Png:
    case Format::Jpeg: {
        auto b = *format == Format::Png ? codec::decodePng(file, kFunction)
                                        : codec::decodeJpeg(file, kFunction);
        image = b ? Expected<ImageRGBF>(toRGBF(*b)) : b.error();
        break;
    }
    case Format::Hdr:
        image = codec::decodeHdr(file, kFunction);
        break;
    case Format::Pfm:
        image = decodePfmRgb(file, kFunction);
        break;
    case Format::Exr: {
        auto f = codec::decodeExr(file, kFunction);
        if (!f) {
            return f.error();
        }
        ImageRGBF rgb{f->width, f->height, std::vector<float>(f->pixels.size() / 4 * 3)};
        for (std::size_t i = 0; i < f->pixels.size() / 4; ++i) {
            std::copy_n(&f->pixels[i * 4], 3, &rgb.pixels[i * 3]);
        }
        image = std::move(rgb);
        break;
    }
    case Format::Unknown:
        break;
    }
    if (!image) {
        return image;
    }
    for (float v : image->pixels) {
        if (!std::isfinite(v)) {
            return makeError("readImageRGBF: '" + file.string() + "' contains non-finite texels");
        }
    }
    return image;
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

double bilinearBlackOutside(const std::vector<float>& pixels, int width, int height, int channels,
                            int c, double x, double y) {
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

// OpenEXR through Debian's libopenexr (its RGBA interface: any channel layout and compression
// comes back as half RGBA, missing channels filled in). The library reports bad files by
// throwing; every call is inside a try block, and the data window is checked before the pixel
// buffer exists.

#include "image_codecs.h"

#include <ImfArray.h>
#include <ImfRgbaFile.h>

#include <cstdint>
#include <exception>

namespace speculum::codec {

Expected<ImageRGBAF> decodeExr(const std::filesystem::path& file, const char* function) {
    try {
        Imf::RgbaInputFile in(file.c_str());
        const Imath::Box2i window = in.dataWindow();
        const std::int64_t width = std::int64_t(window.max.x) - window.min.x + 1;
        const std::int64_t height = std::int64_t(window.max.y) - window.min.y + 1;
        if (width < 1 || height < 1 || width > kMaxImageSide || height > kMaxImageSide) {
            return fileError(function, file,
                             "has unusable size " + std::to_string(width) + "x" +
                                 std::to_string(height));
        }
        std::vector<Imf::Rgba> half(static_cast<std::size_t>(width * height));
        // The library addresses pixel (x, y) of the data window as base + x + y * width.
        const std::intptr_t origin =
            -(std::intptr_t(window.min.x) + std::intptr_t(window.min.y) * std::intptr_t(width));
        in.setFrameBuffer(half.data() + origin, 1, static_cast<std::size_t>(width));
        in.readPixels(window.min.y, window.max.y);
        ImageRGBAF image;
        image.width = static_cast<int>(width);
        image.height = static_cast<int>(height);
        image.pixels.resize(half.size() * 4);
        for (std::size_t i = 0; i < half.size(); ++i) {
            image.pixels[i * 4 + 0] = half[i].r;
            image.pixels[i * 4 + 1] = half[i].g;
            image.pixels[i * 4 + 2] = half[i].b;
            image.pixels[i * 4 + 3] = half[i].a;
        }
        return image;
    } catch (const std::exception& e) {
        return fileError(function, file,
                         std::string("is not a readable OpenEXR file: ") + e.what());
    }
}

Status encodeExr(const ImageRGBA8& image, const std::filesystem::path& file, const char* function) {
    try {
        // Bytes become 0..1 without a transfer curve: the same numbers a PNG of them holds.
        std::vector<Imf::Rgba> half(static_cast<std::size_t>(image.width) * image.height);
        for (std::size_t i = 0; i < half.size(); ++i) {
            const std::uint8_t* p = &image.pixels[i * 4];
            half[i] = Imf::Rgba(p[0] / 255.0f, p[1] / 255.0f, p[2] / 255.0f, p[3] / 255.0f);
        }
        Imf::RgbaOutputFile out(file.c_str(), image.width, image.height, Imf::WRITE_RGBA);
        out.setFrameBuffer(half.data(), 1, static_cast<std::size_t>(image.width));
        out.writePixels(image.height);
        return {};
    } catch (const std::exception& e) {
        return makeError(std::string(function) + ": cannot write '" + file.string() +
                         "': " + e.what());
    }
}

} // namespace speculum::codec

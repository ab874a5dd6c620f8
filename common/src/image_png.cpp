// PNG through libpng's classic API: unlike the simplified one it leaves 16-bit samples and
// gAMA-tagged files as stored instead of converting them as linear light, which is what
// textures and goldens expect. libpng reports errors by longjmp; every libpng call sits in a
// stage function that holds only trivially destructible locals, so the jump skips no destructor,
// and the C++ objects (the pixel buffer, the owner of the structs) live outside them.

#include "image_codecs.h"

#include "speculum/common/check.h"

#include <png.h>

#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <vector>

namespace speculum::codec {

namespace {

// An ancillary chunk larger than this (text, ICC profile) is not worth decoding for a texture;
// libpng's default is unbounded on some builds, and a hostile zTXt could inflate to gigabytes.
constexpr png_alloc_size_t kMaxChunkBytes = 8u << 20;
// Ancillary chunks kept per file: bounds the work a file of a million tiny chunks can cause.
constexpr png_uint_32 kMaxCachedChunks = 1000;

struct PngErrorState {
    char message[256] = "unknown libpng error";
    // libpng often warns with the reason before it fails with a generic "Invalid IHDR data".
    char warning[256] = "";
};

[[noreturn]] void onPngError(png_structp png, png_const_charp message) {
    auto* state = static_cast<PngErrorState*>(png_get_error_ptr(png));
    std::snprintf(state->message, sizeof state->message, "%s", message ? message : "(none)");
    png_longjmp(png, 1);
}

// Warnings alone are libpng carrying on with a valid image (bad ancillary CRC, unknown chunk);
// the last one is kept to explain an error that follows it.
void onPngWarning(png_structp png, png_const_charp message) {
    auto* state = static_cast<PngErrorState*>(png_get_error_ptr(png));
    std::snprintf(state->warning, sizeof state->warning, "%s", message ? message : "(none)");
}

std::string why(const PngErrorState& state) {
    std::string text = state.message;
    if (state.warning[0] != '\0') {
        text += std::string(" (") + state.warning + ")";
    }
    return text;
}

class PngReader {
public:
    ~PngReader() {
        if (png) {
            png_destroy_read_struct(&png, info ? &info : nullptr, nullptr);
        }
        if (fp) {
            std::fclose(fp);
        }
    }
    std::FILE* fp = nullptr;
    png_structp png = nullptr;
    png_infop info = nullptr;
    PngErrorState error;
    png_uint_32 width = 0;
    png_uint_32 height = 0;
    std::size_t rowBytes = 0;
};

// Header and the transforms that turn every PNG flavour into 8-bit RGBA.
bool readPngHeader(PngReader& r) {
    if (setjmp(png_jmpbuf(r.png))) {
        return false;
    }
    png_init_io(r.png, r.fp);
    png_set_user_limits(r.png, kMaxImageSide, kMaxImageSide);
    png_set_chunk_malloc_max(r.png, kMaxChunkBytes);
    png_set_chunk_cache_max(r.png, kMaxCachedChunks);
    png_read_info(r.png, r.info);
    const int colorType = png_get_color_type(r.png, r.info);
    png_set_expand(r.png);   // palette -> RGB, grey below 8 bits -> 8, tRNS -> alpha
    png_set_scale_16(r.png); // 16 -> 8 bits, rounded
    if ((colorType & PNG_COLOR_MASK_COLOR) == 0) {
        png_set_gray_to_rgb(r.png);
    }
    if ((colorType & PNG_COLOR_MASK_ALPHA) == 0 && !png_get_valid(r.png, r.info, PNG_INFO_tRNS)) {
        png_set_add_alpha(r.png, 0xff, PNG_FILLER_AFTER);
    }
    png_set_interlace_handling(r.png);
    png_read_update_info(r.png, r.info);
    r.width = png_get_image_width(r.png, r.info);
    r.height = png_get_image_height(r.png, r.info);
    r.rowBytes = png_get_rowbytes(r.png, r.info);
    return true;
}

bool readPngRows(PngReader& r, png_bytep* rows) {
    if (setjmp(png_jmpbuf(r.png))) {
        return false;
    }
    png_read_image(r.png, rows);
    // Reads up to IEND, so a file cut after its last image row is still reported.
    png_read_end(r.png, nullptr);
    return true;
}

} // namespace

Expected<ImageRGBA8> decodePng(const std::filesystem::path& file, const char* function) {
    PngReader r;
    r.fp = std::fopen(file.c_str(), "rb");
    if (!r.fp) {
        return fileError(function, file, "cannot be opened");
    }
    r.png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &r.error, onPngError, onPngWarning);
    r.info = r.png ? png_create_info_struct(r.png) : nullptr;
    if (!r.png || !r.info) {
        return fileError(function, file, "cannot be decoded: libpng could not start");
    }
    if (!readPngHeader(r)) {
        return fileError(function, file, "is not a readable PNG: " + why(r.error));
    }
    // libpng enforces the user limits; checked again so the allocation below never depends on
    // a library setting.
    if (r.width < 1 || r.height < 1 || r.width > kMaxImageSide || r.height > kMaxImageSide ||
        r.rowBytes != static_cast<std::size_t>(r.width) * 4) {
        return fileError(function, file,
                         "has unusable size " + std::to_string(r.width) + "x" +
                             std::to_string(r.height));
    }
    ImageRGBA8 image;
    image.width = static_cast<int>(r.width);
    image.height = static_cast<int>(r.height);
    image.pixels.resize(static_cast<std::size_t>(r.width) * r.height * 4);
    std::vector<png_bytep> rows(r.height);
    for (png_uint_32 y = 0; y < r.height; ++y) {
        rows[y] = image.pixels.data() + static_cast<std::size_t>(y) * r.rowBytes;
    }
    if (!readPngRows(r, rows.data())) {
        return fileError(function, file, "is truncated or corrupt: " + why(r.error));
    }
    return image;
}

Status encodePng(const ImageRGBA8& image, const std::filesystem::path& file, const char* function) {
    // 8-bit RGBA in, 8-bit RGBA out: the simplified API writes the bytes as given.
    png_image png{};
    png.version = PNG_IMAGE_VERSION;
    png.width = static_cast<png_uint_32>(image.width);
    png.height = static_cast<png_uint_32>(image.height);
    png.format = PNG_FORMAT_RGBA;
    if (!png_image_write_to_file(&png, file.c_str(), 0, image.pixels.data(), 0, nullptr)) {
        std::string reason = png.message;
        png_image_free(&png);
        return makeError(std::string(function) + ": cannot write '" + file.string() +
                         "': " + reason);
    }
    return {};
}

} // namespace speculum::codec

namespace speculum::codec {

namespace {

struct MemoryReader {
    std::string_view bytes;
    std::size_t pos = 0;
};

void readFromMemory(png_structp png, png_bytep out, png_size_t n) {
    auto* m = static_cast<MemoryReader*>(png_get_io_ptr(png));
    if (m->bytes.size() - m->pos < n) {
        png_error(png, "data ends early");
    }
    std::memcpy(out, m->bytes.data() + m->pos, n);
    m->pos += n;
}

void writeToString(png_structp png, png_bytep data, png_size_t n) {
    auto* out = static_cast<std::string*>(png_get_io_ptr(png));
    out->append(reinterpret_cast<const char*>(data), n);
}

void flushNothing(png_structp) {}

struct GreyReader {
    ~GreyReader() {
        if (png) {
            png_destroy_read_struct(&png, info ? &info : nullptr, nullptr);
        }
    }
    png_structp png = nullptr;
    png_infop info = nullptr;
    PngErrorState error;
    MemoryReader source;
    png_uint_32 width = 0, height = 0;
    int colorType = 0;
    int bitDepth = 0;
};

bool readGreyHeader(GreyReader& r) {
    if (setjmp(png_jmpbuf(r.png))) {
        return false;
    }
    png_set_read_fn(r.png, &r.source, readFromMemory);
    png_set_user_limits(r.png, codec::kMaxImageSide, codec::kMaxImageSide);
    png_set_chunk_malloc_max(r.png, kMaxChunkBytes);
    png_read_info(r.png, r.info);
    r.colorType = png_get_color_type(r.png, r.info);
    r.bitDepth = png_get_bit_depth(r.png, r.info);
    if (r.colorType == PNG_COLOR_TYPE_GRAY) {
        png_set_expand_gray_1_2_4_to_8(r.png);
        png_set_expand_16(r.png); // 8 -> 16 bits as v * 257: the maximum stays the maximum
        png_set_swap(r.png);      // PNG stores 16-bit samples big-endian
        png_set_interlace_handling(r.png);
        png_read_update_info(r.png, r.info);
    }
    r.width = png_get_image_width(r.png, r.info);
    r.height = png_get_image_height(r.png, r.info);
    return true;
}

bool readGreyRows(GreyReader& r, png_bytep* rows) {
    if (setjmp(png_jmpbuf(r.png))) {
        return false;
    }
    png_read_image(r.png, rows);
    png_read_end(r.png, nullptr);
    return true;
}

struct GreyWriter {
    ~GreyWriter() {
        if (png) {
            png_destroy_write_struct(&png, info ? &info : nullptr);
        }
    }
    png_structp png = nullptr;
    png_infop info = nullptr;
    PngErrorState error;
};

bool writeGreyRows(GreyWriter& w, const GreyImage16& image, std::string& out, png_bytep* rows) {
    if (setjmp(png_jmpbuf(w.png))) {
        return false;
    }
    png_set_write_fn(w.png, &out, writeToString, flushNothing);
    png_set_IHDR(w.png, w.info, static_cast<png_uint_32>(image.width),
                 static_cast<png_uint_32>(image.height), 16, PNG_COLOR_TYPE_GRAY,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(w.png, w.info);
    png_set_swap(w.png);
    png_write_image(w.png, rows);
    png_write_end(w.png, nullptr);
    return true;
}

} // namespace

} // namespace speculum::codec

namespace speculum {

Expected<std::string> encodePngGrey16(const GreyImage16& image) {
    SPECULUM_CHECK(image.width > 0 && image.height > 0 &&
                   image.pixels.size() == static_cast<std::size_t>(image.width) * image.height)
        << "encodePngGrey16: " << image.width << "x" << image.height << " with "
        << image.pixels.size() << " pixels";
    codec::GreyWriter w;
    w.png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &w.error, codec::onPngError,
                                    codec::onPngWarning);
    w.info = w.png ? png_create_info_struct(w.png) : nullptr;
    if (!w.png || !w.info) {
        return makeError("encodePngGrey16: libpng could not start");
    }
    std::vector<png_bytep> rows(static_cast<std::size_t>(image.height));
    for (int y = 0; y < image.height; ++y) {
        // libpng's API takes non-const rows; writing does not modify them.
        rows[static_cast<std::size_t>(y)] =
            reinterpret_cast<png_bytep>(const_cast<std::uint16_t*>(image.pixels.data()) +
                                        static_cast<std::size_t>(y) * image.width);
    }
    std::string out;
    if (!codec::writeGreyRows(w, image, out, rows.data())) {
        return makeError("encodePngGrey16: " + codec::why(w.error));
    }
    return out;
}

Expected<GreyImage16> decodePngGrey16(std::string_view bytes, const std::string& name,
                                      const char* function) {
    codec::GreyReader r;
    r.source.bytes = bytes;
    r.png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &r.error, codec::onPngError,
                                   codec::onPngWarning);
    r.info = r.png ? png_create_info_struct(r.png) : nullptr;
    if (!r.png || !r.info) {
        return makeError(std::string(function) + ": '" + name + "': libpng could not start");
    }
    if (!codec::readGreyHeader(r)) {
        return makeError(std::string(function) + ": '" + name +
                         "' is not a readable PNG: " + codec::why(r.error));
    }
    if (r.colorType != PNG_COLOR_TYPE_GRAY) {
        return makeError(std::string(function) + ": '" + name + "' is a " +
                         (r.colorType & PNG_COLOR_MASK_PALETTE ? "palette"
                          : r.colorType & PNG_COLOR_MASK_COLOR ? "colour"
                                                               : "grey + alpha") +
                         " PNG; only single-component grey maps are read");
    }
    if (r.width < 1 || r.height < 1 || r.width > codec::kMaxImageSide ||
        r.height > codec::kMaxImageSide ||
        png_get_rowbytes(r.png, r.info) != static_cast<std::size_t>(r.width) * 2) {
        return makeError(std::string(function) + ": '" + name + "' has unusable size " +
                         std::to_string(r.width) + "x" + std::to_string(r.height));
    }
    GreyImage16 image;
    image.width = static_cast<int>(r.width);
    image.height = static_cast<int>(r.height);
    image.pixels.resize(static_cast<std::size_t>(r.width) * r.height);
    std::vector<png_bytep> rows(r.height);
    for (png_uint_32 y = 0; y < r.height; ++y) {
        rows[y] = reinterpret_cast<png_bytep>(image.pixels.data() +
                                              static_cast<std::size_t>(y) * r.width);
    }
    if (!codec::readGreyRows(r, rows.data())) {
        return makeError(std::string(function) + ": '" + name +
                         "' is truncated or corrupt: " + codec::why(r.error));
    }
    return image;
}

} // namespace speculum

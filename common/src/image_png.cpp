// PNG through libpng's classic API: unlike the simplified one it leaves 16-bit samples and
// gAMA-tagged files as stored instead of converting them as linear light, which is what
// textures and goldens expect. libpng reports errors by longjmp; every libpng call sits in a
// stage function that holds only trivially destructible locals, so the jump skips no destructor,
// and the C++ objects (the pixel buffer, the owner of the structs) live outside them.

#include "image_codecs.h"

#include <png.h>

#include <csetjmp>
#include <cstdio>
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

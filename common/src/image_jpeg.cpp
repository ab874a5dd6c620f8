// JPEG through libjpeg-turbo. libjpeg reports errors by longjmp (its error_exit must not
// return); as for PNG, every libjpeg call sits in a stage function with only trivially
// destructible locals, and the C++ objects live outside them. Corrupt-data warnings (libjpeg
// fills the damaged part grey and carries on) are errors here: a texture that silently turns
// grey is worse than one that is refused with a reason.

#include "image_codecs.h"

#include <csetjmp>
#include <cstdio>
// jpeglib.h needs FILE and size_t declared first.
#include <jpeglib.h>

#include <vector>

namespace speculum::codec {

namespace {

// A progressive JPEG can hold any number of scans, each a pass over the whole image: a tiny
// file could keep the decoder busy for minutes. Real encoders write about ten; libjpeg-turbo
// suggests a limit of a few hundred for untrusted files.
constexpr int kMaxScans = 500;
// The decoder's own allocations (a progressive file buffers all coefficients): 16k x 16k x 3
// components of 16-bit coefficients plus working space.
constexpr long kMaxDecoderMemory = 2l << 30;

struct JpegErrorState {
    jpeg_error_mgr manager; // first: libjpeg hands back a pointer to it
    std::jmp_buf jump;
    char message[JMSG_LENGTH_MAX] = "unknown libjpeg error";
    char firstWarning[JMSG_LENGTH_MAX] = "";
    int warnings = 0;
};

[[noreturn]] void onJpegError(j_common_ptr cinfo) {
    auto* state = reinterpret_cast<JpegErrorState*>(cinfo->err);
    (*cinfo->err->format_message)(cinfo, state->message);
    std::longjmp(state->jump, 1);
}

void onJpegMessage(j_common_ptr cinfo, int level) {
    if (level >= 0) {
        return; // trace output
    }
    auto* state = reinterpret_cast<JpegErrorState*>(cinfo->err);
    if (state->warnings++ == 0) {
        (*cinfo->err->format_message)(cinfo, state->firstWarning);
    }
}

void onJpegProgress(j_common_ptr cinfo) {
    auto* d = reinterpret_cast<j_decompress_ptr>(cinfo);
    if (d->input_scan_number > kMaxScans) {
        auto* state = reinterpret_cast<JpegErrorState*>(cinfo->err);
        std::snprintf(state->message, sizeof state->message, "more than %d progressive scans",
                      kMaxScans);
        std::longjmp(state->jump, 1);
    }
}

class JpegReader {
public:
    ~JpegReader() {
        if (created) {
            jpeg_destroy_decompress(&cinfo);
        }
        if (fp) {
            std::fclose(fp);
        }
    }
    std::FILE* fp = nullptr;
    jpeg_decompress_struct cinfo{};
    jpeg_progress_mgr progress{};
    JpegErrorState error{};
    bool created = false;
    bool cmyk = false;
};

bool readJpegHeader(JpegReader& r) {
    r.cinfo.err = jpeg_std_error(&r.error.manager);
    r.error.manager.error_exit = onJpegError;
    r.error.manager.emit_message = onJpegMessage;
    if (setjmp(r.error.jump)) {
        return false;
    }
    jpeg_create_decompress(&r.cinfo);
    r.created = true;
    r.cinfo.mem->max_memory_to_use = kMaxDecoderMemory;
    r.progress.progress_monitor = onJpegProgress;
    r.cinfo.progress = &r.progress;
    jpeg_stdio_src(&r.cinfo, r.fp);
    jpeg_read_header(&r.cinfo, TRUE);
    return true;
}

bool startJpeg(JpegReader& r) {
    if (setjmp(r.error.jump)) {
        return false;
    }
    // libjpeg converts YCbCr, RGB and grey to RGBA itself (alpha 255); CMYK it hands over as is.
    r.cmyk = r.cinfo.jpeg_color_space == JCS_CMYK || r.cinfo.jpeg_color_space == JCS_YCCK;
    r.cinfo.out_color_space = r.cmyk ? JCS_CMYK : JCS_EXT_RGBA;
    jpeg_start_decompress(&r.cinfo);
    return true;
}

bool readJpegRows(JpegReader& r, std::uint8_t* pixels) {
    if (setjmp(r.error.jump)) {
        return false;
    }
    const std::size_t stride = static_cast<std::size_t>(r.cinfo.output_width) * 4;
    while (r.cinfo.output_scanline < r.cinfo.output_height) {
        JSAMPROW row = pixels + static_cast<std::size_t>(r.cinfo.output_scanline) * stride;
        if (jpeg_read_scanlines(&r.cinfo, &row, 1) != 1) {
            // Only a suspending data source returns no line; stdio never suspends.
            std::snprintf(r.error.message, sizeof r.error.message, "decoder returned no line");
            return false;
        }
    }
    jpeg_finish_decompress(&r.cinfo);
    return true;
}

} // namespace

Expected<ImageRGBA8> decodeJpeg(const std::filesystem::path& file, const char* function) {
    JpegReader r;
    r.fp = std::fopen(file.c_str(), "rb");
    if (!r.fp) {
        return fileError(function, file, "cannot be opened");
    }
    if (!readJpegHeader(r)) {
        return fileError(function, file, std::string("is not a readable JPEG: ") + r.error.message);
    }
    const auto width = r.cinfo.image_width;
    const auto height = r.cinfo.image_height;
    if (width < 1 || height < 1 || width > kMaxImageSide || height > kMaxImageSide) {
        return fileError(function, file,
                         "has unusable size " + std::to_string(width) + "x" +
                             std::to_string(height));
    }
    if (!startJpeg(r)) {
        return fileError(function, file, std::string("cannot be decoded: ") + r.error.message);
    }
    if (r.cinfo.output_width != width || r.cinfo.output_height != height ||
        r.cinfo.output_components != 4) {
        return fileError(function, file, "decodes to an unexpected layout");
    }
    ImageRGBA8 image;
    image.width = static_cast<int>(width);
    image.height = static_cast<int>(height);
    image.pixels.resize(static_cast<std::size_t>(width) * height * 4);
    if (!readJpegRows(r, image.pixels.data())) {
        return fileError(function, file,
                         std::string("is truncated or corrupt: ") + r.error.message);
    }
    if (r.error.warnings > 0) {
        return fileError(function, file,
                         std::string("is truncated or corrupt: ") + r.error.firstWarning);
    }
    if (r.cmyk) {
        // Adobe's CMYK JPEGs (the only common kind) store inverted inks: the stored value is
        // already 255 - ink, so each colour is its stored value scaled by the stored K.
        const bool inverted = r.cinfo.saw_Adobe_marker;
        for (std::size_t i = 0; i < image.pixels.size(); i += 4) {
            std::uint8_t* p = &image.pixels[i];
            const int k = inverted ? p[3] : 255 - p[3];
            for (int c = 0; c < 3; ++c) {
                const int v = inverted ? p[c] : 255 - p[c];
                p[c] = static_cast<std::uint8_t>((v * k + 127) / 255);
            }
            p[3] = 255;
        }
    }
    return image;
}

} // namespace speculum::codec

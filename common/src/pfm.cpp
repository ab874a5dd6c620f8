#include "speculum/common/pfm.h"

#include "image_codecs.h"

#include "speculum/common/check.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <string>

namespace speculum {

namespace {

// 16k per side: beyond any probe or projector; a larger header is corrupt, not a big image.
constexpr int kMaxSide = codec::kMaxImageSide;
// A valid header is two letters and three short numbers; 256 bytes leave room for generous
// whitespace and comments while bounding what a hostile header can make us scan.
constexpr std::size_t kMaxHeaderBytes = 256;

bool isSpace(char c) {
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f';
}

// Tokens of the text header. Comments ('#' to end of line) between tokens are skipped, as
// netpbm does for the PNM family.
class HeaderScanner {
public:
    explicit HeaderScanner(const std::string& text) : mText(text) {}

    std::string next() {
        for (;;) {
            while (mPos < mText.size() && isSpace(mText[mPos])) {
                ++mPos;
            }
            if (mPos < mText.size() && mText[mPos] == '#') {
                while (mPos < mText.size() && mText[mPos] != '\n') {
                    ++mPos;
                }
                continue;
            }
            break;
        }
        std::size_t start = mPos;
        while (mPos < mText.size() && !isSpace(mText[mPos])) {
            ++mPos;
        }
        return mText.substr(start, mPos - start);
    }
    // The format ends the header with exactly one whitespace character after the scale.
    bool endOfHeader() {
        if (mPos < mText.size() && isSpace(mText[mPos])) {
            ++mPos;
            return true;
        }
        return false;
    }
    std::size_t pos() const { return mPos; }

private:
    const std::string& mText;
    std::size_t mPos = 0;
};

PfmRead fail(PfmFailure failure, std::string reason) {
    PfmRead r;
    r.failure = failure;
    r.reason = std::move(reason);
    return r;
}

} // namespace

namespace {

// The raster's source: a file (read after its header is checked) or bytes already in memory
// (a zip entry whose size was checked before it was extracted).
struct PfmSource {
    std::string head;             // the first kMaxHeaderBytes bytes (fewer if the data is shorter)
    std::uintmax_t totalSize = 0; // bytes in all
    // Reads `n` bytes at `offset` into `dst`; false when fewer are there.
    std::function<bool(std::uintmax_t offset, char* dst, std::size_t n)> read;
};

PfmRead parsePfm(const PfmSource& src, int requiredChannels, int requiredWidth, int requiredHeight,
                 bool headerOnly) {
    HeaderScanner scan(src.head);
    const std::string magic = scan.next();
    int channels = 0;
    if (magic == "PF") {
        channels = 3;
    } else if (magic == "Pf") {
        channels = 1;
    } else {
        return fail(PfmFailure::Header, "no 'PF' or 'Pf' signature");
    }
    const std::string widthToken = scan.next();
    const std::string heightToken = scan.next();
    int width = 0;
    int height = 0;
    if (!codec::parseImageSide(widthToken, width) || !codec::parseImageSide(heightToken, height)) {
        return fail(PfmFailure::Header, "size '" + widthToken + " " + heightToken +
                                            "' is not two whole numbers in 1.." +
                                            std::to_string(kMaxSide));
    }
    if (requiredChannels != 0 && channels != requiredChannels) {
        return fail(PfmFailure::Header, "'" + magic + "' holds " + std::to_string(channels) +
                                            " channel(s), " + std::to_string(requiredChannels) +
                                            " needed; " + std::to_string(width) + "x" +
                                            std::to_string(height));
    }
    if (static_cast<std::uint64_t>(width) * static_cast<std::uint64_t>(height) >
        codec::kMaxImagePixels) {
        return fail(PfmFailure::Header, "size " + std::to_string(width) + "x" +
                                            std::to_string(height) + " is more than " +
                                            std::to_string(codec::kMaxImagePixels) + " pixels");
    }
    if ((requiredWidth != 0 && width != requiredWidth) ||
        (requiredHeight != 0 && height != requiredHeight)) {
        return fail(PfmFailure::WrongSize, "size " + std::to_string(width) + "x" +
                                               std::to_string(height) + ", " +
                                               std::to_string(requiredWidth) + "x" +
                                               std::to_string(requiredHeight) + " needed");
    }
    const std::string scaleToken = scan.next();
    char* end = nullptr;
    const double scale = scaleToken.empty() ? 0.0 : std::strtod(scaleToken.c_str(), &end);
    if (scaleToken.empty() || end != scaleToken.c_str() + scaleToken.size() ||
        !std::isfinite(scale) || scale == 0.0) {
        return fail(PfmFailure::Header,
                    "scale '" + scaleToken +
                        "' is not a non-zero number (its sign is the byte order)");
    }
    if (!scan.endOfHeader()) {
        return fail(PfmFailure::Header, "header is not ended by a whitespace character");
    }
    const bool littleEndian = scale < 0.0;

    const std::size_t rowValues = static_cast<std::size_t>(width) * channels;
    const std::uintmax_t rasterBytes =
        static_cast<std::uintmax_t>(rowValues) * static_cast<std::uintmax_t>(height) * 4u;
    const std::uintmax_t available =
        src.totalSize - std::min<std::uintmax_t>(src.totalSize, scan.pos());
    if (available < rasterBytes) {
        return fail(PfmFailure::Truncated,
                    "raster of " + std::to_string(width) + "x" + std::to_string(height) + "x" +
                        std::to_string(channels) + " floats needs " + std::to_string(rasterBytes) +
                        " bytes, the file has " + std::to_string(available) + " after its header");
    }

    PfmRead r;
    r.image.width = width;
    r.image.height = height;
    r.image.channels = channels;
    if (headerOnly) {
        return r;
    }
    r.image.data.resize(rowValues * static_cast<std::size_t>(height));
    const bool swap = littleEndian != (std::endian::native == std::endian::little);
    // The format stores the bottom row first; memory holds rows top first.
    std::uintmax_t offset = scan.pos();
    for (int y = height - 1; y >= 0; --y) {
        float* row = r.image.data.data() + static_cast<std::size_t>(y) * rowValues;
        if (!src.read(offset, reinterpret_cast<char*>(row), rowValues * 4)) {
            // The size said it was all there; a file that shrank while being read lands here.
            return fail(PfmFailure::Truncated, "raster ends early at row " + std::to_string(y));
        }
        offset += rowValues * 4;
        if (swap) {
            for (std::size_t i = 0; i < rowValues; ++i) {
                std::uint32_t bits;
                std::memcpy(&bits, row + i, 4);
                bits = __builtin_bswap32(bits);
                std::memcpy(row + i, &bits, 4);
            }
        }
    }
    return r;
}

PfmRead readPfm(const std::filesystem::path& file, int requiredChannels, int requiredWidth,
                int requiredHeight, bool headerOnly) {
    std::ifstream in(file, std::ios::binary);
    if (!in) {
        return fail(PfmFailure::Open, "cannot be opened");
    }
    std::error_code ec;
    const std::uintmax_t fileSize = std::filesystem::file_size(file, ec);
    if (ec) {
        return fail(PfmFailure::Open, "has no readable size: " + ec.message());
    }
    PfmSource src;
    src.head.assign(kMaxHeaderBytes, '\0');
    in.read(src.head.data(), static_cast<std::streamsize>(src.head.size()));
    src.head.resize(static_cast<std::size_t>(in.gcount()));
    src.totalSize = fileSize;
    src.read = [&in](std::uintmax_t offset, char* dst, std::size_t n) {
        in.clear();
        in.seekg(static_cast<std::streamoff>(offset));
        in.read(dst, static_cast<std::streamsize>(n));
        return static_cast<std::size_t>(in.gcount()) == n;
    };
    return parsePfm(src, requiredChannels, requiredWidth, requiredHeight, headerOnly);
}

} // namespace

PfmRead readPfmFile(const std::filesystem::path& file, int requiredChannels, int requiredWidth,
                    int requiredHeight) {
    return readPfm(file, requiredChannels, requiredWidth, requiredHeight, false);
}

PfmRead readPfmHeader(const std::filesystem::path& file) {
    return readPfm(file, 0, 0, 0, true);
}

PfmRead readPfmBytes(std::string_view bytes, int requiredChannels, int requiredWidth,
                     int requiredHeight) {
    PfmSource src;
    src.head = std::string(bytes.substr(0, kMaxHeaderBytes));
    src.totalSize = bytes.size();
    src.read = [bytes](std::uintmax_t offset, char* dst, std::size_t n) {
        if (offset > bytes.size() || bytes.size() - offset < n) {
            return false;
        }
        std::memcpy(dst, bytes.data() + offset, n);
        return true;
    };
    return parsePfm(src, requiredChannels, requiredWidth, requiredHeight, false);
}

std::string encodePfm(const PfmImage& image) {
    SPECULUM_CHECK(
        (image.channels == 1 || image.channels == 3) && image.width > 0 && image.height > 0 &&
        image.data.size() == static_cast<std::size_t>(image.width) * image.height * image.channels)
        << "encodePfm: " << image.width << "x" << image.height << "x" << image.channels << " with "
        << image.data.size() << " values";
    static_assert(std::endian::native == std::endian::little,
                  "encodePfm writes the host's floats as little-endian PFM");
    std::string out = std::string(image.channels == 3 ? "PF" : "Pf") + "\n" +
                      std::to_string(image.width) + " " + std::to_string(image.height) + "\n-1.0\n";
    const std::size_t row = static_cast<std::size_t>(image.width) * image.channels;
    out.reserve(out.size() + image.data.size() * 4);
    for (int y = image.height - 1; y >= 0; --y) {
        out.append(
            reinterpret_cast<const char*>(image.data.data() + static_cast<std::size_t>(y) * row),
            row * sizeof(float));
    }
    return out;
}

} // namespace speculum

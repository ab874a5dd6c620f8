#include "speculum/common/bounded_read.h"
#include "speculum/calibration/camera_source.h"

#include "speculum/calibration/eye_view.h"
#include "speculum/common/check.h"
#include "speculum/common/toml_reader.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>

namespace speculum::calibration {

// ---- VideoCaptureSource ----

namespace {

enum class DeviceKind { Index, Url, ImageSequence, File };

const char* kindName(DeviceKind kind) {
    switch (kind) {
    case DeviceKind::Index:
        return "camera device index";
    case DeviceKind::Url:
        return "stream URL";
    case DeviceKind::ImageSequence:
        return "image sequence";
    case DeviceKind::File:
        return "video file";
    }
    return "?";
}

DeviceKind classify(const std::string& device) {
    if (!device.empty() && device.size() <= 4 &&
        std::all_of(device.begin(), device.end(),
                    [](unsigned char c) { return std::isdigit(c) != 0; })) {
        return DeviceKind::Index;
    }
    if (device.find("://") != std::string::npos) {
        return DeviceKind::Url;
    }
    if (device.find('%') != std::string::npos) {
        return DeviceKind::ImageSequence;
    }
    return DeviceKind::File;
}

// Grey float DN of an 8- or 16-bit, 1-, 3- or 4-channel frame (16-bit scaled to 0..255 so the
// decoder's DN thresholds mean the same); empty when the type is none of those.
std::optional<GreyImage> toGrey(const cv::Mat& frame) {
    cv::Mat grey;
    switch (frame.channels()) {
    case 1:
        grey = frame;
        break;
    case 3:
        cv::cvtColor(frame, grey, cv::COLOR_BGR2GRAY);
        break;
    case 4:
        cv::cvtColor(frame, grey, cv::COLOR_BGRA2GRAY);
        break;
    default:
        return std::nullopt;
    }
    double scale = 1.0;
    if (grey.depth() == CV_16U) {
        scale = 255.0 / 65535.0;
    } else if (grey.depth() != CV_8U) {
        return std::nullopt;
    }
    cv::Mat f;
    grey.convertTo(f, CV_32F, scale);
    GreyImage out;
    out.width = f.cols;
    out.height = f.rows;
    out.pixels.resize(static_cast<size_t>(f.cols) * static_cast<size_t>(f.rows));
    for (int y = 0; y < f.rows; ++y) {
        const float* row = f.ptr<float>(y);
        std::copy(row, row + f.cols, out.pixels.begin() + static_cast<std::ptrdiff_t>(y) * f.cols);
    }
    return out;
}

// RGB float DN of an 8- or 16-bit, 1-, 3- or 4-channel frame (16-bit / 257, the 0..255 scale);
// empty when the type is none of those.
std::optional<ImageRGBF> toRgb(const cv::Mat& frame) {
    cv::Mat rgb;
    switch (frame.channels()) {
    case 1:
        cv::cvtColor(frame, rgb, cv::COLOR_GRAY2RGB);
        break;
    case 3:
        cv::cvtColor(frame, rgb, cv::COLOR_BGR2RGB);
        break;
    case 4:
        cv::cvtColor(frame, rgb, cv::COLOR_BGRA2RGB);
        break;
    default:
        return std::nullopt;
    }
    double scale = 1.0;
    if (rgb.depth() == CV_16U) {
        scale = 255.0 / 65535.0;
    } else if (rgb.depth() != CV_8U) {
        return std::nullopt;
    }
    cv::Mat f;
    rgb.convertTo(f, CV_32FC3, scale);
    ImageRGBF out;
    out.width = f.cols;
    out.height = f.rows;
    out.pixels.resize(static_cast<size_t>(f.cols) * static_cast<size_t>(f.rows) * 3);
    for (int y = 0; y < f.rows; ++y) {
        const float* row = f.ptr<float>(y);
        std::copy(row, row + 3 * f.cols,
                  out.pixels.begin() + static_cast<std::ptrdiff_t>(y) * f.cols * 3);
    }
    return out;
}

// Relative difference between an exposure asked for and one set or recorded, beyond which they
// are not the same: drivers round to their own steps (V4L2: 100 us), and 1 % of an exposure is
// far below what the ramps' 2x steps resolve.
constexpr double kExposureTolerance = 0.01;

bool sameExposure(double a, double b) {
    return std::abs(a - b) <= kExposureTolerance * std::max(std::abs(a), std::abs(b));
}

} // namespace

struct VideoCaptureSource::Impl {
    VideoCaptureOptions options;
    DeviceKind kind = DeviceKind::File;
    cv::VideoCapture capture;
    long captured = 0; // frames returned so far
    int width = 0;     // size of the first capture; later ones must match
    int height = 0;
    std::optional<std::vector<CaptureRecord>> manifest; // image sequences with exposures.txt
    std::filesystem::path manifestFile;
    double multiplier = 1.0;  // live: the exposure multiplier set now
    bool exposureSet = false; // live: CAP_PROP_EXPOSURE set by us at least once

    // The next frame (live sources flushed first), its size checked against the first's.
    Expected<cv::Mat> read(const std::string& who);
    // An image sequence's manifest line for the capture about to be read, against what the
    // run asks for.
    Status checkManifest(const std::string& who, double exposure, bool colour) const;
};

Expected<cv::Mat> VideoCaptureSource::Impl::read(const std::string& who) {
    // A live camera still holds frames taken before the pattern changed: throw them away.
    if (kind != DeviceKind::ImageSequence) {
        for (int i = 0; i < options.dropFrames; ++i) {
            if (!capture.grab()) {
                return makeError(who + "no frame while flushing the buffer (capture " +
                                 std::to_string(captured) + ")");
            }
        }
    }
    cv::Mat frame;
    bool ok = false;
    try {
        ok = capture.read(frame);
    } catch (const cv::Exception& e) {
        return makeError(who + "OpenCV: " + e.what());
    }
    if (!ok || frame.empty()) {
        return makeError(who + "returned an empty frame for capture " + std::to_string(captured) +
                         (kind == DeviceKind::ImageSequence
                              ? " (the sequence has fewer files than patterns)"
                              : " (camera unplugged or stream ended)"));
    }
    if (captured == 0) {
        if ((options.width > 0 && frame.cols != options.width) ||
            (options.height > 0 && frame.rows != options.height)) {
            return makeError(who + "delivers " + std::to_string(frame.cols) + "x" +
                             std::to_string(frame.rows) + ", " + std::to_string(options.width) +
                             "x" + std::to_string(options.height) + " was requested");
        }
        width = frame.cols;
        height = frame.rows;
    } else if (frame.cols != width || frame.rows != height) {
        return makeError(who + "capture " + std::to_string(captured) + " is " +
                         std::to_string(frame.cols) + "x" + std::to_string(frame.rows) +
                         ", the first was " + std::to_string(width) + "x" + std::to_string(height));
    }
    return frame;
}

Status VideoCaptureSource::Impl::checkManifest(const std::string& who, double exposure,
                                               bool colour) const {
    if (kind != DeviceKind::ImageSequence || !manifest) {
        return {};
    }
    const auto index = static_cast<size_t>(captured);
    const char* asked = colour ? "colour" : "grey";
    std::ostringstream msg;
    msg << who << "capture " << captured << " (" << asked << " at exposure " << exposure << "): ";
    if (index >= manifest->size()) {
        msg << manifestFile.string() << " lists only " << manifest->size() << " captures";
        return makeError(msg.str());
    }
    const CaptureRecord& r = (*manifest)[index];
    if (r.colour != colour || !sameExposure(r.exposure, exposure)) {
        msg << manifestFile.string() << " says it was taken " << (r.colour ? "colour" : "grey")
            << " at exposure " << r.exposure
            << ": the sequence was captured in another order than this run's";
        return makeError(msg.str());
    }
    return {};
}

VideoCaptureSource::VideoCaptureSource() : mImpl(std::make_unique<Impl>()) {}
VideoCaptureSource::~VideoCaptureSource() = default;

Expected<std::unique_ptr<VideoCaptureSource>>
VideoCaptureSource::open(const VideoCaptureOptions& options) {
    if (options.device.empty()) {
        return makeError("VideoCaptureSource::open: no camera given (a device index such as 0, "
                         "a stream URL or an image-sequence pattern such as caps/cap_%04d.png)");
    }
    if (options.dropFrames < 0 || options.width < 0 || options.height < 0) {
        return makeError("VideoCaptureSource::open: '" + options.device +
                         "': dropFrames, width and height must be >= 0");
    }
    if (!(options.exposure >= 0.0 && std::isfinite(options.exposure))) {
        return makeError("VideoCaptureSource::open: '" + options.device + "': exposure " +
                         std::to_string(options.exposure) + " is not >= 0");
    }
    std::unique_ptr<VideoCaptureSource> source(new VideoCaptureSource());
    Impl& d = *source->mImpl;
    d.options = options;
    d.kind = classify(options.device);
    bool opened = false;
    // OpenCV prints its own warnings to stderr for a missing device; the error below is ours.
    try {
        switch (d.kind) {
        case DeviceKind::Index:
            opened = d.capture.open(std::stoi(options.device), cv::CAP_ANY);
            break;
        case DeviceKind::ImageSequence:
            opened = d.capture.open(options.device, cv::CAP_IMAGES);
            break;
        case DeviceKind::Url:
        case DeviceKind::File:
            opened = d.capture.open(options.device, cv::CAP_ANY);
            break;
        }
    } catch (const cv::Exception& e) {
        return makeError("VideoCaptureSource::open: " + std::string(kindName(d.kind)) + " '" +
                         options.device + "': OpenCV: " + e.what());
    }
    if (!opened || !d.capture.isOpened()) {
        std::string hint;
        if (d.kind == DeviceKind::Index) {
            hint = " (no such camera, or it is in use; check /dev/video" + options.device + ")";
        } else if (d.kind == DeviceKind::ImageSequence) {
            hint = " (no file matches its first frame; numbering starts at 0 or 1)";
        }
        return makeError("VideoCaptureSource::open: cannot open " + std::string(kindName(d.kind)) +
                         " '" + options.device + "'" + hint);
    }
    if (d.kind == DeviceKind::ImageSequence) {
        d.manifestFile = std::filesystem::path(options.device).parent_path() / kCaptureManifestName;
        std::error_code ec;
        if (std::filesystem::exists(d.manifestFile, ec)) {
            auto manifest = readCaptureManifest(d.manifestFile);
            if (!manifest) {
                return makeError("VideoCaptureSource::open: " + manifest.error().message);
            }
            d.manifest = std::move(manifest.value());
        }
    }
    if (d.kind != DeviceKind::ImageSequence) {
        if (options.width > 0) {
            d.capture.set(cv::CAP_PROP_FRAME_WIDTH, options.width);
        }
        if (options.height > 0) {
            d.capture.set(cv::CAP_PROP_FRAME_HEIGHT, options.height);
        }
    }
    return source;
}

bool VideoCaptureSource::isImageSequence() const {
    return mImpl->kind == DeviceKind::ImageSequence;
}

std::string VideoCaptureSource::describe() const {
    return std::string(kindName(mImpl->kind)) + " '" + mImpl->options.device + "'";
}

Expected<GreyImage> VideoCaptureSource::capture() {
    Impl& d = *mImpl;
    const std::string who = "VideoCaptureSource::capture: " + describe() + ": ";
    // The structured light is taken at the base exposure, whatever photometry set before.
    if (d.exposureSet && d.multiplier != 1.0) {
        SPECULUM_TRY(setExposure(1.0));
    }
    SPECULUM_TRY(d.checkManifest(who, 1.0, false));
    auto frame = d.read(who);
    SPECULUM_TRY(frame);
    auto grey = toGrey(*frame);
    if (!grey) {
        return makeError(who + "unsupported frame type (" + std::to_string(frame->channels()) +
                         " channels, depth " + std::to_string(frame->depth()) +
                         "); 8- or 16-bit grey, BGR or BGRA expected");
    }
    ++d.captured;
    return std::move(grey).value();
}

Expected<ImageRGBF> VideoCaptureSource::captureColour(double exposure) {
    Impl& d = *mImpl;
    const std::string who = "VideoCaptureSource::captureColour: " + describe() + ": ";
    if (!(exposure > 0.0 && std::isfinite(exposure))) {
        return makeError(who + "exposure " + std::to_string(exposure) + " is not > 0");
    }
    if (d.kind == DeviceKind::ImageSequence) {
        if (!d.manifest) {
            return makeError(who + "no " + d.manifestFile.string() +
                             ": a sequence's colour captures need their exposures listed "
                             "(INDEX EXPOSURE KIND per file, see README \"Colour and blend\")");
        }
        SPECULUM_TRY(d.checkManifest(who, exposure, true));
    } else if (!d.exposureSet || !sameExposure(d.multiplier, exposure)) {
        SPECULUM_TRY(setExposure(exposure));
    }
    auto frame = d.read(who);
    SPECULUM_TRY(frame);
    auto rgb = toRgb(*frame);
    if (!rgb) {
        return makeError(who + "unsupported frame type (" + std::to_string(frame->channels()) +
                         " channels, depth " + std::to_string(frame->depth()) +
                         "); 8- or 16-bit grey, BGR or BGRA expected");
    }
    ++d.captured;
    return std::move(rgb).value();
}

Status VideoCaptureSource::setExposure(double multiplier) {
    Impl& d = *mImpl;
    std::ostringstream who;
    who << "VideoCaptureSource::setExposure: " << describe() << ": ";
    if (d.kind == DeviceKind::ImageSequence) {
        return {}; // each file was taken at its manifest's exposure
    }
    if (d.options.exposure <= 0.0) {
        who << "no base exposure given (--camera-exposure, in the driver's CAP_PROP_EXPOSURE "
               "units): photometry needs the exposure fixed and controlled";
        return makeError(who.str());
    }
    const double value = d.options.exposure * multiplier;
    bool ok = false;
    double got = 0.0;
    try {
        // 0.25 is "manual" in OpenCV's V4L2 backend (its 0.75 is auto); other backends take 0.
        // A refusal here shows as a wrong exposure below.
        (void)d.capture.set(cv::CAP_PROP_AUTO_EXPOSURE, 0.25);
        ok = d.capture.set(cv::CAP_PROP_EXPOSURE, value);
        got = d.capture.get(cv::CAP_PROP_EXPOSURE);
    } catch (const cv::Exception& e) {
        who << "OpenCV: " << e.what();
        return makeError(who.str());
    }
    if (!ok || !sameExposure(got, value)) {
        who << "the driver " << (ok ? "reports " + std::to_string(got) : std::string("refused"))
            << " for exposure " << value << " (" << multiplier << " x base " << d.options.exposure
            << ", CAP_PROP_EXPOSURE): switch auto exposure off (v4l2-ctl -c "
               "exposure_auto=1) and give a base exposure the driver takes exactly. No fallback "
               "is run: averaging frames at one exposure reaches the long exposures the dark "
               "ramp levels need, not the short ones the response fit and the HDR merge take";
        return makeError(who.str());
    }
    d.multiplier = multiplier;
    d.exposureSet = true;
    return {};
}

bool VideoCaptureSource::hasExposureControl() const {
    return mImpl->kind == DeviceKind::ImageSequence ? mImpl->manifest.has_value()
                                                    : mImpl->options.exposure > 0.0;
}

Status writeCaptureSequence(const std::vector<GreyImage>& captures,
                            const std::filesystem::path& pattern) {
    const std::string p = pattern.string();
    if (std::count(p.begin(), p.end(), '%') != 1) {
        return makeError("writeCaptureSequence: '" + p +
                         "' needs exactly one printf-style integer field, e.g. cap_%04d.png");
    }
    if (pattern.has_parent_path()) {
        std::error_code ec;
        std::filesystem::create_directories(pattern.parent_path(), ec);
        if (ec) {
            return makeError("writeCaptureSequence: cannot create '" +
                             pattern.parent_path().string() + "': " + ec.message());
        }
    }
    for (size_t i = 0; i < captures.size(); ++i) {
        const GreyImage& g = captures[i];
        cv::Mat m(g.height, g.width, CV_8UC1);
        for (int y = 0; y < g.height; ++y) {
            auto* row = m.ptr<std::uint8_t>(y);
            for (int x = 0; x < g.width; ++x) {
                row[x] = static_cast<std::uint8_t>(
                    std::clamp(std::lround(double(g.at(x, y))), 0L, 255L));
            }
        }
        std::vector<char> name(p.size() + 32);
        std::snprintf(name.data(), name.size(), p.c_str(), static_cast<int>(i));
        bool written = false;
        try {
            written = cv::imwrite(name.data(), m);
        } catch (const cv::Exception& e) {
            return makeError("writeCaptureSequence: '" + std::string(name.data()) +
                             "': OpenCV: " + e.what());
        }
        if (!written) {
            return makeError("writeCaptureSequence: cannot write '" + std::string(name.data()) +
                             "'");
        }
    }
    return {};
}

Status writeCaptureManifest(const std::vector<CaptureRecord>& records,
                            const std::filesystem::path& file) {
    std::ofstream out(file);
    out << "# speculum capture manifest: one line per file of the sequence, in capture order\n"
           "# INDEX EXPOSURE (multiplier of the base exposure) KIND (grey | colour)\n";
    out.precision(17);
    for (size_t i = 0; i < records.size(); ++i) {
        out << i << " " << records[i].exposure << " " << (records[i].colour ? "colour" : "grey")
            << "\n";
    }
    if (!out) {
        return makeError("writeCaptureManifest: cannot write '" + file.string() + "'");
    }
    return {};
}

Expected<std::vector<CaptureRecord>> readCaptureManifest(const std::filesystem::path& file) {
    std::ifstream in(file);
    if (!in) {
        return makeError("readCaptureManifest: cannot read '" + file.string() + "'");
    }
    std::vector<CaptureRecord> records;
    std::string line;
    for (int lineNo = 1; std::getline(in, line); ++lineNo) {
        const std::string where =
            "readCaptureManifest: " + file.string() + ":" + std::to_string(lineNo) + ": ";
        if (const auto hash = line.find('#'); hash != std::string::npos) {
            line.resize(hash);
        }
        std::istringstream fields(line);
        long index = 0;
        std::string exposureText, kind, extra;
        if (!(fields >> index)) {
            if (line.find_first_not_of(" \t\r") == std::string::npos) {
                continue; // blank or comment only
            }
            return makeError(where + "'" + line + "' does not start with an index");
        }
        if (!(fields >> exposureText >> kind) || (fields >> extra)) {
            return makeError(where + "expected INDEX EXPOSURE KIND, got '" + line + "'");
        }
        if (index != static_cast<long>(records.size())) {
            return makeError(where + "index " + std::to_string(index) + ", expected " +
                             std::to_string(records.size()) + " (one line per file, in order)");
        }
        CaptureRecord r;
        char* end = nullptr;
        r.exposure = std::strtod(exposureText.c_str(), &end);
        if (end == exposureText.c_str() || *end != '\0' || !(r.exposure > 0.0) ||
            !std::isfinite(r.exposure)) {
            return makeError(where + "exposure '" + exposureText + "' is not a number > 0");
        }
        if (kind != "grey" && kind != "colour") {
            return makeError(where + "kind '" + kind + "' is neither grey nor colour");
        }
        r.colour = kind == "colour";
        records.push_back(r);
    }
    return records;
}

Status writeColourCapture(const ImageRGBF& capture, const std::filesystem::path& file) {
    SPECULUM_CHECK(capture.pixels.size() ==
                   static_cast<size_t>(capture.width) * static_cast<size_t>(capture.height) * 3)
        << "writeColourCapture: " << capture.pixels.size() << " values for " << capture.width << "x"
        << capture.height;
    cv::Mat m(capture.height, capture.width, CV_16UC3);
    for (int y = 0; y < capture.height; ++y) {
        auto* row = m.ptr<std::uint16_t>(y);
        for (int x = 0; x < capture.width; ++x) {
            const float* px = &capture.pixels[(static_cast<size_t>(y) * capture.width + x) * 3];
            for (int c = 0; c < 3; ++c) {
                // BGR in the file, as OpenCV writes and reads it.
                row[3 * x + (2 - c)] = static_cast<std::uint16_t>(
                    std::clamp(std::lround(257.0 * double(px[c])), 0L, 65535L));
            }
        }
    }
    bool written = false;
    try {
        written = cv::imwrite(file.string(), m);
    } catch (const cv::Exception& e) {
        return makeError("writeColourCapture: '" + file.string() + "': OpenCV: " + e.what());
    }
    if (!written) {
        return makeError("writeColourCapture: cannot write '" + file.string() + "'");
    }
    return {};
}

// ---- SimulatedCameraSource ----

SimulatedCameraSource::SimulatedCameraSource(const SimRig& rig, const SimMapping& mapping)
    : mRig(rig), mMapping(mapping) {
    for (const ProjectorModel& p : rig.trueProjectors) {
        const Intrinsics& in = p.intrinsics();
        mImages.push_back(GreyImage{
            in.width, in.height,
            std::vector<float>(static_cast<size_t>(in.width) * static_cast<size_t>(in.height))});
    }
}

void SimulatedCameraSource::setProjectorImage(int projector, GreyImage image) {
    SPECULUM_CHECK(projector >= 0 && projector < static_cast<int>(mImages.size()))
        << "SimulatedCameraSource::setProjectorImage: projector " << projector << " of "
        << mImages.size();
    const GreyImage& old = mImages[static_cast<size_t>(projector)];
    SPECULUM_CHECK(image.width == old.width && image.height == old.height &&
                   image.pixels.size() == old.pixels.size())
        << "SimulatedCameraSource::setProjectorImage: " << image.width << "x" << image.height
        << " image for a " << old.width << "x" << old.height << " projector";
    mImages[static_cast<size_t>(projector)] = std::move(image);
}

Expected<GreyImage> SimulatedCameraSource::capture() {
    GreyImage frame = renderCameraView(mRig, mMapping, mImages, mNoiseFrame);
    ++mNoiseFrame;
    return frame;
}

SimulatedColourCameraSource::SimulatedColourCameraSource(const SimRig& rig,
                                                         const SimMapping& mapping)
    : mRig(rig), mMapping(mapping) {
    for (const ProjectorModel& p : rig.trueProjectors) {
        const Intrinsics& in = p.intrinsics();
        mImages.push_back(ImageRGBF{in.width, in.height,
                                    std::vector<float>(static_cast<size_t>(in.width) *
                                                       static_cast<size_t>(in.height) * 3)});
    }
}

void SimulatedColourCameraSource::setProjectorImage(int projector, ImageRGBF image) {
    SPECULUM_CHECK(projector >= 0 && projector < static_cast<int>(mImages.size()))
        << "SimulatedColourCameraSource::setProjectorImage: projector " << projector << " of "
        << mImages.size();
    const ImageRGBF& old = mImages[static_cast<size_t>(projector)];
    SPECULUM_CHECK(image.width == old.width && image.height == old.height &&
                   image.pixels.size() == old.pixels.size())
        << "SimulatedColourCameraSource::setProjectorImage: " << image.width << "x" << image.height
        << " image for a " << old.width << "x" << old.height << " projector";
    mImages[static_cast<size_t>(projector)] = std::move(image);
}

Expected<ImageRGBF> SimulatedColourCameraSource::captureColour(double exposure) {
    if (!(exposure > 0.0 && std::isfinite(exposure))) {
        return makeError("SimulatedColourCameraSource::captureColour: exposure " +
                         std::to_string(exposure) + " is not > 0");
    }
    return renderCameraViewRgb(mRig, mMapping, mImages, mNoiseFrame++, exposure);
}

// ---- camera model file ----

namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
// Pixels / coefficients beyond this are a typo, not a lens.
constexpr double kBig = 1e9;
// Larger sensors are typos: the per-pixel dome points alone would take gigabytes.
constexpr int kMaxCameraSize = 16384;

// `dome`'s zenith and forward are the frame of yaw / pitch / roll; with `planar` the camera
// must be in front of that screen instead of inside the dome.
Expected<ProjectorModel> parseCamera(TomlTable& root, const DomeModel& dome,
                                     const std::optional<PlanarScreen>& planar = std::nullopt) {
    constexpr TomlNeed kNeed = TomlNeed::Required;
    SPECULUM_TRY(root.allowOnly({"camera"}));
    Expected<TomlTable> camera = root.table("camera", kNeed);
    SPECULUM_TRY(camera);
    TomlTable& t = camera.value();
    const bool angles = t.has("yaw_deg") || t.has("pitch_deg") || t.has("roll_deg");
    const bool matrix = t.has("rotation");
    if (angles && matrix) {
        return t.error(
            "give either 'camera.rotation' or 'camera.yaw_deg/pitch_deg/roll_deg', not both");
    }
    if (matrix) {
        SPECULUM_TRY(t.allowOnly({"width", "height", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2",
                                  "position", "rotation"}));
    } else {
        SPECULUM_TRY(t.allowOnly({"width", "height", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2",
                                  "position", "yaw_deg", "pitch_deg", "roll_deg"}));
    }
    const TomlRange focal = TomlRange::closed(1e-6, kBig);
    const TomlRange coefficient = TomlRange::closed(-kBig, kBig);
    Intrinsics in;
    SPECULUM_TRY(t.getInt("width", in.width, 1, kMaxCameraSize, kNeed));
    SPECULUM_TRY(t.getInt("height", in.height, 1, kMaxCameraSize, kNeed));
    SPECULUM_TRY(t.getNumber("fx", in.fx, focal, kNeed));
    SPECULUM_TRY(t.getNumber("fy", in.fy, focal, kNeed));
    SPECULUM_TRY(t.getNumber("cx", in.cx, coefficient, kNeed));
    SPECULUM_TRY(t.getNumber("cy", in.cy, coefficient, kNeed));
    Distortion d;
    SPECULUM_TRY(t.getNumber("k1", d.k1, coefficient, kNeed));
    SPECULUM_TRY(t.getNumber("k2", d.k2, coefficient, kNeed));
    SPECULUM_TRY(t.getNumber("p1", d.p1, coefficient, kNeed));
    SPECULUM_TRY(t.getNumber("p2", d.p2, coefficient, kNeed));
    Pose pose;
    SPECULUM_TRY(t.getVec3("position", pose.position, TomlRange::any(), kNeed));
    if (planar) {
        if (!(glm::dot(pose.position - planar->center, glm::normalize(planar->normal)) > 0.0)) {
            return t.error("'camera.position' is not in front of the planar screen (on the "
                           "side screen.planar.normal points to)");
        }
    } else if (glm::length(pose.position - dome.center) >= dome.radius) {
        return t.error("'camera.position' is not inside the dome (radius " +
                       std::to_string(dome.radius) + " m about its centre)");
    }
    if (matrix) {
        std::array<glm::dvec3, 3> r{};
        SPECULUM_TRY(t.getRows3("rotation", r, kNeed));
        // Hand-typed matrices carry ~6 digits; beyond this they are not a rotation at all.
        constexpr double kRotationTolerance = 1e-4;
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                const double dot = glm::dot(r[i], r[j]);
                if (std::abs(dot - (i == j ? 1.0 : 0.0)) > kRotationTolerance) {
                    return t.error("'camera.rotation' is not orthonormal (row " +
                                   std::to_string(i) + " . row " + std::to_string(j) + " = " +
                                   std::to_string(dot) + ")");
                }
            }
        }
        if (glm::dot(glm::cross(r[0], r[1]), r[2]) < 0.0) {
            return t.error("'camera.rotation' is a reflection (determinant -1), not a rotation");
        }
        // Gram-Schmidt so the model's 1e-9 contract holds for a matrix typed to 6 digits.
        const glm::dvec3 x = glm::normalize(r[0]);
        const glm::dvec3 y = glm::normalize(r[1] - glm::dot(r[1], x) * x);
        const glm::dvec3 z = glm::cross(x, y);
        pose.rotation = glm::transpose(glm::dmat3(x, y, z));
    } else {
        double yaw = 0.0;
        double pitch = 0.0;
        double roll = 0.0;
        SPECULUM_TRY(t.getNumber("yaw_deg", yaw, TomlRange::closed(-360.0, 360.0), kNeed));
        // At the zenith "image right" (the dome's right turned by roll) is undefined.
        SPECULUM_TRY(t.getNumber("pitch_deg", pitch, TomlRange::closed(-89.999, 89.999), kNeed));
        SPECULUM_TRY(t.getNumber("roll_deg", roll, TomlRange::closed(-360.0, 360.0), kNeed));
        const glm::dvec3 z = dome.domeDirection(yaw * kDegToRad, pitch * kDegToRad);
        const glm::dvec3 x0 = glm::normalize(glm::cross(z, dome.zenith));
        const glm::dvec3 y0 = glm::cross(z, x0);
        const glm::dvec3 x = std::cos(roll * kDegToRad) * x0 + std::sin(roll * kDegToRad) * y0;
        const glm::dvec3 y = glm::cross(z, x);
        pose.rotation = glm::transpose(glm::dmat3(x, y, z));
    }
    return ProjectorModel(in, d, pose);
}

} // namespace

Expected<ProjectorModel> parseCameraModel(const std::string& tomlText, const std::string& origin,
                                          const DomeModel& dome) {
    Expected<TomlTable> root =
        TomlTable::parse(tomlText, "CameraModel::parse", origin, TomlWording::Quoted);
    if (!root) {
        return root.error();
    }
    return parseCamera(root.value(), dome);
}

Expected<ProjectorModel> loadCameraModel(const std::filesystem::path& file, const DomeModel& dome) {
    // A camera model is a few lines of TOML.
    Expected<std::string> text =
        readFileBounded(file, kMiB, "CameraModel::load", "camera model file");
    SPECULUM_TRY(text);
    return parseCameraModel(*text, file.string(), dome);
}

namespace {

// A planar wall's frame for a camera's yaw / pitch / roll: forward into the screen (against its
// normal), zenith its up direction made perpendicular to the normal.
DomeModel planarCameraFrame(const PlanarScreen& screen) {
    DomeModel frame;
    frame.center = screen.center;
    const glm::dvec3 n = glm::normalize(screen.normal);
    frame.forward = -n;
    frame.zenith = glm::normalize(screen.up - glm::dot(screen.up, n) * n);
    return frame;
}

} // namespace

Expected<ProjectorModel> parseCameraModel(const std::string& tomlText, const std::string& origin,
                                          const WallConfig& wall) {
    if (wall.screenType == ScreenType::Dome) {
        return parseCameraModel(tomlText, origin, makeDomeModel(wall));
    }
    Expected<TomlTable> root =
        TomlTable::parse(tomlText, "CameraModel::parse", origin, TomlWording::Quoted);
    if (!root) {
        return root.error();
    }
    return parseCamera(root.value(), planarCameraFrame(wall.planar), wall.planar);
}

Expected<ProjectorModel> loadCameraModel(const std::filesystem::path& file,
                                         const WallConfig& wall) {
    Expected<std::string> text =
        readFileBounded(file, kMiB, "CameraModel::load", "camera model file");
    SPECULUM_TRY(text);
    return parseCameraModel(*text, file.string(), wall);
}

std::vector<glm::dvec3> cameraScreenPoints(const ProjectorModel& camera, const WallConfig& wall) {
    if (wall.screenType == ScreenType::Dome) {
        return cameraDomePoints(camera, makeDomeModel(wall));
    }
    const Intrinsics& ci = camera.intrinsics();
    std::vector<glm::dvec3> out(static_cast<size_t>(ci.width) * static_cast<size_t>(ci.height),
                                glm::dvec3(std::numeric_limits<double>::quiet_NaN()));
    for (int v = 0; v < ci.height; ++v) {
        for (int u = 0; u < ci.width; ++u) {
            Expected<Ray> ray = camera.pixelRay(glm::dvec2(u, v));
            if (!ray) {
                continue;
            }
            if (auto point = planarScreenPoint(wall.planar, *ray)) {
                out[static_cast<size_t>(v) * static_cast<size_t>(ci.width) +
                    static_cast<size_t>(u)] = *point;
            }
        }
    }
    return out;
}

std::vector<glm::dvec3> cameraDomePoints(const ProjectorModel& camera, const DomeModel& dome) {
    const Intrinsics& ci = camera.intrinsics();
    std::vector<glm::dvec3> out(static_cast<size_t>(ci.width) * static_cast<size_t>(ci.height),
                                glm::dvec3(std::numeric_limits<double>::quiet_NaN()));
    for (int v = 0; v < ci.height; ++v) {
        for (int u = 0; u < ci.width; ++u) {
            if (auto point = camera.screenPoint(dome, glm::dvec2(u, v))) {
                out[static_cast<size_t>(v) * static_cast<size_t>(ci.width) +
                    static_cast<size_t>(u)] = *point;
            }
        }
    }
    return out;
}

} // namespace speculum::calibration

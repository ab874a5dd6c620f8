#include "speculum/calibration/camera_source.h"

// toml++ is installed as a shared library; its CMake target passes these to its users, but it
// is a private dependency of speculum_common, so say the same here (it links through common).
#ifndef TOML_HEADER_ONLY
#define TOML_HEADER_ONLY 0
#endif
#ifndef TOML_SHARED_LIB
#define TOML_SHARED_LIB 1
#endif
#include <toml++/toml.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>
#include <stdexcept>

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

} // namespace

struct VideoCaptureSource::Impl {
    VideoCaptureOptions options;
    DeviceKind kind = DeviceKind::File;
    cv::VideoCapture capture;
    long captured = 0; // frames returned so far
    int width = 0;     // size of the first capture; later ones must match
    int height = 0;
};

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
    // A live camera still holds frames taken before the pattern changed: throw them away.
    if (d.kind != DeviceKind::ImageSequence) {
        for (int i = 0; i < d.options.dropFrames; ++i) {
            if (!d.capture.grab()) {
                return makeError(who + "no frame while flushing the buffer (capture " +
                                 std::to_string(d.captured) + ")");
            }
        }
    }
    cv::Mat frame;
    bool ok = false;
    try {
        ok = d.capture.read(frame);
    } catch (const cv::Exception& e) {
        return makeError(who + "OpenCV: " + e.what());
    }
    if (!ok || frame.empty()) {
        return makeError(who + "returned an empty frame for capture " + std::to_string(d.captured) +
                         (d.kind == DeviceKind::ImageSequence
                              ? " (the sequence has fewer files than patterns)"
                              : " (camera unplugged or stream ended)"));
    }
    auto grey = toGrey(frame);
    if (!grey) {
        return makeError(who + "unsupported frame type (" + std::to_string(frame.channels()) +
                         " channels, depth " + std::to_string(frame.depth()) +
                         "); 8- or 16-bit grey, BGR or BGRA expected");
    }
    if (d.captured == 0) {
        if ((d.options.width > 0 && grey->width != d.options.width) ||
            (d.options.height > 0 && grey->height != d.options.height)) {
            return makeError(who + "delivers " + std::to_string(grey->width) + "x" +
                             std::to_string(grey->height) + ", " + std::to_string(d.options.width) +
                             "x" + std::to_string(d.options.height) + " was requested");
        }
        d.width = grey->width;
        d.height = grey->height;
    } else if (grey->width != d.width || grey->height != d.height) {
        return makeError(who + "capture " + std::to_string(d.captured) + " is " +
                         std::to_string(grey->width) + "x" + std::to_string(grey->height) +
                         ", the first was " + std::to_string(d.width) + "x" +
                         std::to_string(d.height));
    }
    ++d.captured;
    return std::move(grey).value();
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

// ---- camera model file ----

namespace {

class CameraFileError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

class CameraParser {
public:
    explicit CameraParser(std::string origin) : mOrigin(std::move(origin)) {}

    [[noreturn]] void fail(const std::string& message) const {
        throw CameraFileError("CameraModel::parse (" + mOrigin + "): " + message);
    }

    void checkKeys(const toml::table& t, const std::string& prefix,
                   std::initializer_list<std::string_view> allowed) const {
        for (auto&& [key, node] : t) {
            (void)node;
            if (std::find(allowed.begin(), allowed.end(), key.str()) == allowed.end()) {
                fail("unknown key '" + prefix + std::string(key.str()) + "'");
            }
        }
    }

    const toml::node& need(const toml::table& t, const std::string& prefix,
                           const std::string& key) const {
        const toml::node* n = t.get(key);
        if (!n) {
            fail("missing key '" + prefix + key + "'");
        }
        return *n;
    }

    double number(const toml::node& n, const std::string& name, double lo, double hi) const {
        double v = 0.0;
        if (auto f = n.as_floating_point()) {
            v = f->get();
        } else if (auto i = n.as_integer()) {
            v = static_cast<double>(i->get());
        } else {
            fail("'" + name + "' must be a number");
        }
        if (!std::isfinite(v)) {
            fail("'" + name + "' is not finite");
        }
        if (v < lo || v > hi) {
            std::ostringstream msg;
            msg.precision(17);
            msg << "'" << name << "' = " << v << " outside [" << lo << ", " << hi << "]";
            fail(msg.str());
        }
        return v;
    }

    int integer(const toml::node& n, const std::string& name, int lo, int hi) const {
        auto i = n.as_integer();
        if (!i) {
            fail("'" + name + "' must be an integer");
        }
        if (i->get() < lo || i->get() > hi) {
            fail("'" + name + "' = " + std::to_string(i->get()) + " outside [" +
                 std::to_string(lo) + ", " + std::to_string(hi) + "]");
        }
        return static_cast<int>(i->get());
    }

    glm::dvec3 vec3(const toml::node& n, const std::string& name) const {
        auto a = n.as_array();
        if (!a || a->size() != 3) {
            fail("'" + name + "' must be an array of 3 numbers");
        }
        glm::dvec3 v;
        for (int i = 0; i < 3; ++i) {
            v[i] = number(*a->get(static_cast<size_t>(i)), name + "[" + std::to_string(i) + "]",
                          -std::numeric_limits<double>::max(), std::numeric_limits<double>::max());
        }
        return v;
    }

private:
    std::string mOrigin;
};

constexpr double kDegToRad = std::numbers::pi / 180.0;

ProjectorModel parseCamera(const toml::table& root, const CameraParser& p, const DomeModel& dome) {
    p.checkKeys(root, "", {"camera"});
    const toml::node& node = p.need(root, "", "camera");
    const toml::table* t = node.as_table();
    if (!t) {
        p.fail("'camera' must be a table");
    }
    const std::string pre = "camera.";
    const bool angles =
        t->contains("yaw_deg") || t->contains("pitch_deg") || t->contains("roll_deg");
    const bool matrix = t->contains("rotation");
    if (angles && matrix) {
        p.fail("give either 'camera.rotation' or 'camera.yaw_deg/pitch_deg/roll_deg', not both");
    }
    if (matrix) {
        p.checkKeys(*t, pre,
                    {"width", "height", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "position",
                     "rotation"});
    } else {
        p.checkKeys(*t, pre,
                    {"width", "height", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "position",
                     "yaw_deg", "pitch_deg", "roll_deg"});
    }
    auto num = [&](const char* key, double lo, double hi) {
        return p.number(p.need(*t, pre, key), pre + key, lo, hi);
    };
    constexpr double kBig = 1e9; // pixels / coefficients beyond this are a typo, not a lens
    Intrinsics in;
    in.width = p.integer(p.need(*t, pre, "width"), pre + "width", 1, 16384);
    in.height = p.integer(p.need(*t, pre, "height"), pre + "height", 1, 16384);
    in.fx = num("fx", 1e-6, kBig);
    in.fy = num("fy", 1e-6, kBig);
    in.cx = num("cx", -kBig, kBig);
    in.cy = num("cy", -kBig, kBig);
    Distortion d;
    d.k1 = num("k1", -kBig, kBig);
    d.k2 = num("k2", -kBig, kBig);
    d.p1 = num("p1", -kBig, kBig);
    d.p2 = num("p2", -kBig, kBig);
    Pose pose;
    pose.position = p.vec3(p.need(*t, pre, "position"), pre + "position");
    if (glm::length(pose.position - dome.center) >= dome.radius) {
        p.fail("'camera.position' is not inside the dome (radius " + std::to_string(dome.radius) +
               " m about its centre)");
    }
    if (matrix) {
        const toml::array* rows = (*t)["rotation"].as_array();
        if (!rows || rows->size() != 3) {
            p.fail("'camera.rotation' must be 3 rows of 3 numbers");
        }
        glm::dvec3 r[3];
        for (int i = 0; i < 3; ++i) {
            r[i] = p.vec3(*rows->get(static_cast<size_t>(i)),
                          "camera.rotation[" + std::to_string(i) + "]");
        }
        // Hand-typed matrices carry ~6 digits; beyond this they are not a rotation at all.
        constexpr double kRotationTolerance = 1e-4;
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) {
                const double dot = glm::dot(r[i], r[j]);
                if (std::abs(dot - (i == j ? 1.0 : 0.0)) > kRotationTolerance) {
                    p.fail("'camera.rotation' is not orthonormal (row " + std::to_string(i) +
                           " . row " + std::to_string(j) + " = " + std::to_string(dot) + ")");
                }
            }
        }
        if (glm::dot(glm::cross(r[0], r[1]), r[2]) < 0.0) {
            p.fail("'camera.rotation' is a reflection (determinant -1), not a rotation");
        }
        // Gram-Schmidt so the model's 1e-9 contract holds for a matrix typed to 6 digits.
        const glm::dvec3 x = glm::normalize(r[0]);
        const glm::dvec3 y = glm::normalize(r[1] - glm::dot(r[1], x) * x);
        const glm::dvec3 z = glm::cross(x, y);
        pose.rotation = glm::transpose(glm::dmat3(x, y, z));
    } else {
        const double yaw = num("yaw_deg", -360.0, 360.0) * kDegToRad;
        // At the zenith "image right" (the dome's right turned by roll) is undefined.
        const double pitch = num("pitch_deg", -89.999, 89.999) * kDegToRad;
        const double roll = num("roll_deg", -360.0, 360.0) * kDegToRad;
        const glm::dvec3 z = dome.domeDirection(yaw, pitch);
        const glm::dvec3 x0 = glm::normalize(glm::cross(z, dome.zenith));
        const glm::dvec3 y0 = glm::cross(z, x0);
        const glm::dvec3 x = std::cos(roll) * x0 + std::sin(roll) * y0;
        const glm::dvec3 y = glm::cross(z, x);
        pose.rotation = glm::transpose(glm::dmat3(x, y, z));
    }
    return ProjectorModel(in, d, pose);
}

} // namespace

Expected<ProjectorModel> parseCameraModel(const std::string& tomlText, const std::string& origin,
                                          const DomeModel& dome) {
    toml::table root;
#if TOML_EXCEPTIONS
    try {
        root = toml::parse(tomlText, origin);
    } catch (const toml::parse_error& e) {
        std::ostringstream msg;
        msg << "CameraModel::parse (" << origin << "): TOML syntax error at line "
            << e.source().begin.line << ", column " << e.source().begin.column << ": "
            << e.description();
        return makeError(msg.str());
    }
#else
    toml::parse_result result = toml::parse(tomlText, origin);
    if (!result) {
        const toml::parse_error& e = result.error();
        std::ostringstream msg;
        msg << "CameraModel::parse (" << origin << "): TOML syntax error at line "
            << e.source().begin.line << ", column " << e.source().begin.column << ": "
            << e.description();
        return makeError(msg.str());
    }
    root = std::move(result).table();
#endif
    try {
        return parseCamera(root, CameraParser(origin), dome);
    } catch (const CameraFileError& e) {
        return makeError(e.what());
    }
}

Expected<ProjectorModel> loadCameraModel(const std::filesystem::path& file, const DomeModel& dome) {
    std::ifstream in(file, std::ios::binary);
    if (!in) {
        return makeError("CameraModel::load: cannot open '" + file.string() + "'");
    }
    std::ostringstream text;
    text << in.rdbuf();
    return parseCameraModel(text.str(), file.string(), dome);
}

std::vector<glm::dvec3> cameraDomePoints(const ProjectorModel& camera, const DomeModel& dome) {
    const Intrinsics& ci = camera.intrinsics();
    std::vector<glm::dvec3> out(static_cast<size_t>(ci.width) * static_cast<size_t>(ci.height),
                                glm::dvec3(std::numeric_limits<double>::quiet_NaN()));
    for (int v = 0; v < ci.height; ++v) {
        for (int u = 0; u < ci.width; ++u) {
            Expected<Ray> ray = camera.pixelRay(glm::dvec2(u, v));
            if (!ray) {
                continue;
            }
            if (auto point = dome.intersectScreen(ray->origin, ray->direction)) {
                out[static_cast<size_t>(v) * static_cast<size_t>(ci.width) +
                    static_cast<size_t>(u)] = *point;
            }
        }
    }
    return out;
}

} // namespace speculum::calibration

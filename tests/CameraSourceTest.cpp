// Capture sources: captures written as a PNG sequence and read back through
// VideoCaptureSource (OpenCV's image-sequence reader, the same VideoCapture path a USB camera
// or stream takes) are the very pixels captured directly and decode identically; missing
// devices, sequences and frames give errors naming VideoCaptureSource::open / capture. And the
// camera model file (deploy/config/camera.toml): strict parsing, and the dome points it gives.
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/structured_light.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/dome.h"
#include "speculum/common/wall.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

using namespace speculum;
using namespace speculum::calibration;
using namespace speculum::display;

namespace {

SimRig rig(const WallConfig& wall, const std::string& effects) {
    auto r = parseRig("[rig]\nseed = 3\n[camera]\nwidth = 256\nheight = 256\nfov_deg = 150.0\n" +
                          effects,
                      "CameraSourceTest rig", wall);
    SPECULUM_CHECK(r.ok()) << r.error().message;
    return r.value();
}

std::string cameraToml(const ProjectorModel& c, const std::string& orientation) {
    std::ostringstream s;
    s.precision(17);
    const Intrinsics& in = c.intrinsics();
    const Distortion& d = c.distortion();
    s << "[camera]\nwidth = " << in.width << "\nheight = " << in.height << "\nfx = " << in.fx
      << "\nfy = " << in.fy << "\ncx = " << in.cx << "\ncy = " << in.cy << "\nk1 = " << d.k1
      << "\nk2 = " << d.k2 << "\np1 = " << d.p1 << "\np2 = " << d.p2 << "\nposition = ["
      << c.pose().position.x << ", " << c.pose().position.y << ", " << c.pose().position.z << "]\n"
      << orientation;
    return s.str();
}

} // namespace

TEST(CameraSourceTest, PngSequenceThroughVideoCaptureDecodesLikeDirectCaptures) {
    const WallConfig wall = test::domeWall({.fromShippedFile = true});
    // 8-bit capture (exposure) with noise, so the PNGs must carry the exact noisy values.
    const SimRig r = rig(wall, "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = 0.01\n"
                               "[effects.camera_noise]\nsigma_dn = 2.0\n"
                               "[effects.exposure]\ngain = 0.9\n");
    const SimMapping mapping = buildSimMapping(r);
    const PatternConfig patterns{wall.tileWidth, wall.tileHeight, 16, 4};
    auto layout = patternLayout(patterns);
    ASSERT_TRUE(layout);
    SimulatedCameraSource camera(r, mapping);
    auto display = SimulatedPatternDisplay::create(wall, patterns, camera);
    ASSERT_TRUE(display) << display.error().message;
    constexpr int kProjector = 4;
    std::vector<GreyImage> direct;
    for (int k = 0; k < layout->count(); ++k) {
        ASSERT_TRUE(display.value()->show(kProjector, patternSpecAt(*layout, k)));
        auto frame = camera.capture();
        ASSERT_TRUE(frame) << frame.error().message;
        direct.push_back(std::move(frame.value()));
    }
    const auto dir = test::outputDir("CameraSourceTest-sequence");
    std::filesystem::remove_all(dir / "caps");
    const auto pattern = dir / "caps" / "cap_%04d.png";
    ASSERT_TRUE(writeCaptureSequence(direct, pattern));
    EXPECT_TRUE(std::filesystem::exists(dir / "caps" / "cap_0000.png"));

    VideoCaptureOptions options;
    options.device = pattern.string();
    auto source = VideoCaptureSource::open(options);
    ASSERT_TRUE(source) << source.error().message;
    EXPECT_TRUE(source.value()->isImageSequence());
    std::vector<GreyImage> read;
    for (int k = 0; k < layout->count(); ++k) {
        auto frame = source.value()->capture();
        ASSERT_TRUE(frame) << "capture " << k << ": " << frame.error().message;
        ASSERT_EQ(frame->width, direct[static_cast<size_t>(k)].width);
        ASSERT_EQ(frame->height, direct[static_cast<size_t>(k)].height);
        // 8-bit captures survive PNG and the grey conversion exactly.
        long differ = 0;
        for (size_t i = 0; i < frame->pixels.size(); ++i) {
            differ += frame->pixels[i] != direct[static_cast<size_t>(k)].pixels[i];
        }
        EXPECT_EQ(differ, 0) << "capture " << k;
        read.push_back(std::move(frame.value()));
    }
    auto a = decodeStructuredLight(patterns, direct);
    auto b = decodeStructuredLight(patterns, read);
    ASSERT_TRUE(a && b);
    long valid = 0, mismatched = 0;
    for (size_t i = 0; i < a->pixels.size(); ++i) {
        const auto& p = a->pixels[i];
        const auto& q = b->pixels[i];
        valid += p.flag == CorrespondenceFlag::Valid;
        const bool same = p.flag == q.flag && p.confidence == q.confidence &&
                          ((std::isnan(p.projector.x) && std::isnan(q.projector.x)) ||
                           p.projector == q.projector);
        mismatched += !same;
    }
    EXPECT_GT(valid, 2000) << "projector " << kProjector << " hardly decoded";
    EXPECT_EQ(mismatched, 0);

    // One capture more than the sequence holds: a named error, not a crash or a stale frame.
    auto past = source.value()->capture();
    ASSERT_FALSE(past);
    EXPECT_ERROR_HAS(past.error().message, "VideoCaptureSource::capture");
    EXPECT_ERROR_HAS(past.error().message,
                     "empty frame for capture " + std::to_string(layout->count()));
}

TEST(CameraSourceTest, MissingCamerasAndSequencesAreNamed) {
    VideoCaptureOptions options;
    auto none = VideoCaptureSource::open(options);
    ASSERT_FALSE(none);
    EXPECT_ERROR_HAS(none.error().message, "VideoCaptureSource::open: no camera given");

    options.device =
        (test::outputDir("CameraSourceTest-missing") / "none" / "cap_%04d.png").string();
    auto sequence = VideoCaptureSource::open(options);
    ASSERT_FALSE(sequence);
    EXPECT_ERROR_HAS(sequence.error().message,
                     "VideoCaptureSource::open: cannot open image sequence");
    EXPECT_ERROR_HAS(sequence.error().message, options.device);

    options.device = "63"; // /dev/video63: not a camera on any test machine
    auto device = VideoCaptureSource::open(options);
    ASSERT_FALSE(device);
    EXPECT_ERROR_HAS(device.error().message,
                     "VideoCaptureSource::open: cannot open camera device index '63'");

    options.device = "/nonexistent/capture.avi";
    auto file = VideoCaptureSource::open(options);
    ASSERT_FALSE(file);
    EXPECT_ERROR_HAS(file.error().message, "VideoCaptureSource::open: cannot open video file");

    options.device = "0";
    options.dropFrames = -1;
    auto negative = VideoCaptureSource::open(options);
    ASSERT_FALSE(negative);
    EXPECT_ERROR_HAS(negative.error().message, "dropFrames");

    EXPECT_ERROR_HAS(writeCaptureSequence({}, "caps/plain.png").error().message,
                     "writeCaptureSequence");
}

TEST(CameraSourceTest, CameraModelFileGivesTheSimulatedCamerasDomePoints) {
    const WallConfig wall = test::domeWall({.fromShippedFile = true});
    const SimRig r = rig(wall, "");
    const SimMapping mapping = buildSimMapping(r);
    const DomeModel dome = makeDomeModel(wall);
    for (const std::string& orientation :
         {std::string("yaw_deg = 0.0\npitch_deg = 45.0\nroll_deg = 0.0\n"),
          std::string("rotation = [[1.0, 0.0, 0.0], [0.0, -0.7071068, -0.7071068], "
                      "[0.0, 0.7071068, -0.7071068]]\n")}) {
        auto camera = parseCameraModel(cameraToml(r.camera, orientation), "test camera", dome);
        ASSERT_TRUE(camera) << camera.error().message;
        const auto points = cameraDomePoints(camera.value(), dome);
        ASSERT_EQ(points.size(), mapping.domePoints.size());
        long seen = 0;
        double worst = 0.0;
        for (size_t i = 0; i < points.size(); ++i) {
            const bool a = std::isfinite(points[i].x);
            const bool b = std::isfinite(mapping.domePoints[i].x);
            ASSERT_EQ(a, b) << "pixel " << i << ", " << orientation;
            if (a) {
                ++seen;
                worst = std::max(worst, glm::length(points[i] - mapping.domePoints[i]));
            }
        }
        EXPECT_GT(seen, 256 * 256 / 2);
        // Yaw/pitch/roll reproduces makeSimCamera's frame to rounding; the typed matrix has 7
        // digits, i.e. ~1e-7 rad, ~2e-7 m on a 2 m dome (1e-6 leaves margin).
        EXPECT_LT(worst, 1e-6) << orientation;
    }

    // The shipped file describes the simulated rig's 1024x1024 camera.
    auto shipped = loadCameraModel(test::sourceDir() / "deploy" / "config" / "camera.toml", dome);
    ASSERT_TRUE(shipped) << shipped.error().message;
    const ProjectorModel sim = makeSimCamera(dome, 1024, 1024, 150.0);
    EXPECT_NEAR(shipped->intrinsics().fx, sim.intrinsics().fx, 1e-9);
    EXPECT_NEAR(shipped->distortion().k1, sim.distortion().k1, 1e-12);
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            EXPECT_NEAR(shipped->pose().rotation[i][j], sim.pose().rotation[i][j], 1e-12);
        }
    }
}

// A planar wall's camera model: yaw / pitch / roll relative to the screen, the position in front
// of it; its screen points are the simulated planar rig's camera's.
TEST(CameraSourceTest, PlanarCameraModelFileGivesTheSimulatedCamerasWallPoints) {
    auto wall = loadWallConfig(test::sourceDir() / "deploy" / "config" / "paper-wall.toml");
    ASSERT_TRUE(wall) << wall.error().message;
    auto parsed = parseRig("[rig]\nseed = 3\n[camera]\nwidth = 256\nheight = 256\nfov_deg = "
                           "64.0\n",
                           "CameraSourceTest planar rig", wall.value());
    ASSERT_TRUE(parsed) << parsed.error().message;
    const SimMapping mapping = buildSimMapping(parsed.value());
    // Square into the screen from the eye, which is what makePlanarSimCamera aims at.
    auto camera = parseCameraModel(
        cameraToml(parsed->camera, "yaw_deg = 0.0\npitch_deg = 0.0\nroll_deg = 0.0\n"),
        "test camera", wall.value());
    ASSERT_TRUE(camera) << camera.error().message;
    const auto points = cameraScreenPoints(camera.value(), wall.value());
    ASSERT_EQ(points.size(), mapping.domePoints.size());
    long seen = 0;
    double worst = 0.0;
    for (size_t i = 0; i < points.size(); ++i) {
        const bool a = std::isfinite(points[i].x);
        ASSERT_EQ(a, std::isfinite(mapping.domePoints[i].x)) << "pixel " << i;
        if (a) {
            ++seen;
            worst = std::max(worst, glm::length(points[i] - mapping.domePoints[i]));
        }
    }
    // The wall is about half as tall as wide in the square view: ~43 % of the pixels see it.
    EXPECT_GT(seen, 256 * 256 / 3);
    // The same frame to rounding (~1e-16 rad, ~1e-15 m at 2.5 m; 1e-9 leaves margin).
    EXPECT_LT(worst, 1e-9);

    // The shipped planar model is the 1024x1024 planar rig camera.
    auto shipped =
        loadCameraModel(test::sourceDir() / "deploy" / "config" / "camera-planar.toml", *wall);
    ASSERT_TRUE(shipped) << shipped.error().message;
    const ProjectorModel sim = makePlanarSimCamera(*wall, 1024, 1024, 64.0);
    EXPECT_NEAR(shipped->intrinsics().fx, sim.intrinsics().fx, 1e-9);
    for (int i = 0; i < 3; ++i) {
        EXPECT_NEAR(shipped->pose().position[i], sim.pose().position[i], 1e-12);
        for (int j = 0; j < 3; ++j) {
            EXPECT_NEAR(shipped->pose().rotation[i][j], sim.pose().rotation[i][j], 1e-12);
        }
    }

    // Behind the screen is refused, naming the key and the screen.
    std::string behind = cameraToml(parsed->camera, "yaw_deg = 0.0\npitch_deg = 0.0\n"
                                                    "roll_deg = 0.0\n");
    const std::string eye = "position = [0, 0, 2.5]";
    ASSERT_NE(behind.find(eye), std::string::npos) << behind;
    behind.replace(behind.find(eye), eye.size(), "position = [0.0, 0.0, -1.0]");
    auto refused = parseCameraModel(behind, "cam.toml", wall.value());
    ASSERT_FALSE(refused);
    EXPECT_ERROR_HAS(refused.error().message,
                     "'camera.position' is not in front of the planar screen");
}

TEST(CameraSourceTest, CameraModelFileIsStrict) {
    const WallConfig wall = test::domeWall({.fromShippedFile = true});
    const DomeModel dome = makeDomeModel(wall);
    const std::string good = cameraToml(makeSimCamera(dome, 64, 48, 90.0),
                                        "yaw_deg = 10.0\npitch_deg = 30.0\nroll_deg = 0.0\n");
    ASSERT_TRUE(parseCameraModel(good, "cam.toml", dome));
    auto without = [&](const std::string& key) {
        std::istringstream in(good);
        std::string line, out;
        while (std::getline(in, line)) {
            if (line.rfind(key + " =", 0) != 0) {
                out += line + "\n";
            }
        }
        return out;
    };
    struct Case {
        std::string text;
        std::string needle;
    };
    const std::vector<Case> cases = {
        {without("fx"), "missing key 'camera.fx'"},
        {without("p2"), "missing key 'camera.p2'"},
        {without("position"), "missing key 'camera.position'"},
        {without("roll_deg"), "missing key 'camera.roll_deg'"},
        {good + "fz = 3.0\n", "unknown key 'camera.fz'"},
        {good + "[lens]\nk3 = 0.0\n", "unknown key 'lens'"},
        {good + "rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n", "not both"},
        {without("yaw_deg") + "", "missing key 'camera.yaw_deg'"},
        {without("yaw_deg") + "", "CameraModel::parse (cam.toml)"},
        {"", "missing key 'camera'"},
        {"[camera\n", "TOML syntax error"},
    };
    for (const Case& c : cases) {
        auto parsed = parseCameraModel(c.text, "cam.toml", dome);
        ASSERT_FALSE(parsed) << c.needle;
        EXPECT_ERROR_HAS(parsed.error().message, c.needle);
    }
    auto replace = [&](const std::string& from, const std::string& to) {
        std::string s = good;
        s.replace(s.find(from), from.size(), to);
        return s;
    };
    const std::vector<Case> values = {
        {replace("width = 64", "width = 0"), "'camera.width' = 0 outside"},
        {replace("width = 64", "width = 64.5"), "'camera.width' must be an integer"},
        {replace("pitch_deg = 30.0", "pitch_deg = 90.0"), "'camera.pitch_deg' = 90 outside"},
        {replace("position = [", "position = [5.0, "), "'camera.position' must be an array of 3"},
        {replace("position = [0", "position = [3"), "'camera.position' is not inside the dome"},
        {replace("yaw_deg = 10.0\npitch_deg = 30.0\nroll_deg = 0.0\n",
                 "rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.5, 1.0]]\n"),
         "'camera.rotation' is not orthonormal"},
        {replace("yaw_deg = 10.0\npitch_deg = 30.0\nroll_deg = 0.0\n",
                 "rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]\n"),
         "reflection"},
        {replace("fx = ", "fx = -"), "'camera.fx' = -"},
        {replace("k1 = ", "k1 = nan #"), "'camera.k1' is not finite"},
    };
    for (const Case& c : values) {
        auto parsed = parseCameraModel(c.text, "cam.toml", dome);
        ASSERT_FALSE(parsed) << c.needle;
        EXPECT_ERROR_HAS(parsed.error().message, c.needle);
    }
    auto missing = loadCameraModel("/nonexistent/camera.toml", dome);
    ASSERT_FALSE(missing);
    EXPECT_ERROR_HAS(
        missing.error().message,
        "CameraModel::load: camera model file '/nonexistent/camera.toml' does not exist");
}

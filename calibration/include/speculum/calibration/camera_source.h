#pragma once
// Where calibration captures come from: a real camera through OpenCV's VideoCapture (a device,
// a stream URL, or a folder of already-taken captures), or the wall simulator. And the camera
// model a real camera needs (deploy/config/camera.toml): intrinsics, distortion and its pose in
// rig space, which turn each camera pixel into the dome point it sees.
//
// Captures are grey float DN, row-major, one value per camera pixel (GreyImage), exactly what
// decodeStructuredLight takes. A colour camera is converted to grey with OpenCV's BT.601
// weights (R = G = B stays exactly that value).
//
// Thread use: a CameraSource belongs to one thread (the one running the calibration).

#include "speculum/calibration/structured_light.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/dome.h"
#include "speculum/common/expected.h"
#include "speculum/common/projector.h"

#include <glm/glm.hpp>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace speculum::calibration {

class CameraSource {
public:
    virtual ~CameraSource() = default;
    // One frame of what the camera sees now (after the display changed). Errors name the
    // source's Class::capture and say why (no frame, empty frame, wrong size).
    virtual Expected<GreyImage> capture() = 0;
    // Human-readable, for progress lines and errors.
    virtual std::string describe() const = 0;
};

// Colour frames at a chosen exposure: what photometric calibration captures
// (PhotometricRig::capture over the nodes, calibrate/node_photometric_rig.h).
class ColourCameraSource {
public:
    virtual ~ColourCameraSource() = default;
    // One frame, width*height*3 (R G B per pixel, rows top first) in camera DN on the 0..255
    // scale (a 16-bit camera's values / 257), the camera's response not undone, taken at
    // `exposure` (> 0) times the camera's base exposure. Errors name the source's
    // Class::captureColour and say why.
    virtual Expected<ImageRGBF> captureColour(double exposure) = 0;
    virtual std::string describe() const = 0;
};

struct VideoCaptureOptions {
    // "0", "1", ...: a device index; anything with "://": a stream URL; anything with a '%'
    // (e.g. "caps/cap_%04d.png"): an image sequence, read in order; else a video file.
    std::string device;
    // Frames grabbed and thrown away before each capture, flushing what the camera buffered
    // while the previous pattern was still up (most USB cameras queue 1-4 frames). Not used for
    // an image sequence: each of its files is one capture.
    int dropFrames = 3;
    // Requested size (0 = the device's default). Checked against what the device delivers.
    int width = 0;
    int height = 0;
    // Live cameras: the base exposure in the driver's units (OpenCV CAP_PROP_EXPOSURE; V4L2
    // exposure_absolute is in 100 us steps), the one photometric calibration's multipliers
    // scale (captureColour(2) asks for 2x this). 0: no exposure control (grey structured light
    // only; photometry needs it). Not used by an image sequence (its manifest says what each
    // file was taken at).
    double exposure = 0.0;
};

// An image sequence's capture manifest: `exposures.txt` in the sequence's folder, one line per
// file in capture order, "INDEX EXPOSURE KIND" (KIND grey or colour; EXPOSURE the multiplier of
// the base exposure; '#' starts a comment). It lets captures taken with any tool, or recorded
// from an earlier run, be calibrated offline: each capture the run asks for is checked against
// its line (a run whose order or exposures differ fails naming the file instead of fitting
// wrong frames).
constexpr const char* kCaptureManifestName = "exposures.txt";
struct CaptureRecord {
    double exposure = 1.0;
    bool colour = false;
};
// Writes the manifest for `records` (index = position). Errors name writeCaptureManifest.
Status writeCaptureManifest(const std::vector<CaptureRecord>& records,
                            const std::filesystem::path& file);
// Errors name readCaptureManifest, the file and line: a missing or out-of-order index, an
// exposure that is not > 0, a kind other than grey / colour.
Expected<std::vector<CaptureRecord>> readCaptureManifest(const std::filesystem::path& file);
// A colour capture (camera DN 0..255 per channel) as a 16-bit RGB PNG (value * 257, rounded,
// clamped: the sequence reader gives it back within 1/514 DN). Errors name writeColourCapture.
Status writeColourCapture(const ImageRGBF& capture, const std::filesystem::path& file);

class VideoCaptureSource : public CameraSource, public ColourCameraSource {
public:
    ~VideoCaptureSource() override;
    // Errors (naming VideoCaptureSource::open): empty device string, negative dropFrames, a
    // device / URL / sequence OpenCV cannot open (the error names it and the kind it was
    // taken for).
    static Expected<std::unique_ptr<VideoCaptureSource>> open(const VideoCaptureOptions& options);

    // Drops options.dropFrames frames (live sources), then reads one. Errors (naming
    // VideoCaptureSource::capture): the source ended or returned an empty frame (a sequence
    // with fewer files than patterns says which frame it missed), an unsupported pixel type,
    // or a size different from the previous captures' (or the requested one).
    Expected<GreyImage> capture() override;
    // A colour frame (BGR / BGRA to RGB; 8-bit as is, 16-bit / 257; grey replicated) at
    // `exposure` times the base exposure: a live camera's exposure is set first (setExposure),
    // an image sequence's file checked against its manifest. Errors name
    // VideoCaptureSource::captureColour (or setExposure) and say why.
    Expected<ImageRGBF> captureColour(double exposure) override;
    // Live cameras: CAP_PROP_EXPOSURE = base * multiplier (auto exposure switched off first),
    // read back and checked within 1 %. Errors name VideoCaptureSource::setExposure: no base
    // exposure given, or the driver refused or changed the value (many UVC drivers ignore it
    // with auto exposure on, or round it to their steps). No fallback is run: averaging frames
    // at a fixed exposure reaches the long exposures (up to 16x) the dark ramp levels need but
    // not the short ones (1/2, 1/4) the response fit and the HDR merge of saturated channels
    // take, so the error says to fix the exposure instead.
    Status setExposure(double multiplier);
    // Live camera with a base exposure, or an image sequence with a manifest: colour frames at
    // an exposure can be taken (photometry can run).
    bool hasExposureControl() const;
    std::string describe() const override;
    bool isImageSequence() const;

private:
    VideoCaptureSource();
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

// Writes `captures` as 8-bit grey PNGs named by `pattern` (printf-style with one integer, e.g.
// "cap_%04d.png"), numbered from 0 (OpenCV's image-sequence reader starts there). Values are
// rounded and clamped to 0..255. Errors name writeCaptureSequence and the file.
Status writeCaptureSequence(const std::vector<GreyImage>& captures,
                            const std::filesystem::path& pattern);

// The simulator as a camera: renders the simulated camera's view of whatever the projectors
// show now. Projector images are set from outside (by the calibration's display, or from the
// pixels the real nodes reported they were showing).
class SimulatedCameraSource : public CameraSource {
public:
    // Contract: `rig` and `mapping` outlive the source; mapping built from rig. Starts with
    // every projector black.
    SimulatedCameraSource(const SimRig& rig, const SimMapping& mapping);

    // Contract: projector in range, image of that projector's size.
    void setProjectorImage(int projector, GreyImage image);
    // Noise stream of the next capture (renderCameraView's frameIndex); after each capture it
    // counts up by one.
    void setNoiseFrame(int frameIndex) { mNoiseFrame = frameIndex; }

    Expected<GreyImage> capture() override;
    std::string describe() const override { return "simulated camera"; }

private:
    const SimRig& mRig;
    const SimMapping& mMapping;
    std::vector<GreyImage> mImages;
    int mNoiseFrame = 0;
};

// The simulator as a colour camera (renderCameraViewRgb with the rig's effects and projector
// photometry): what the projectors show is set from outside, here from the pixels the nodes
// report with a flat (--through-nodes photometry). Each capture has its own noise frame,
// counting up from kFirstNoiseFrame as SimulatedPhotometricRig's do, so the two paths see the
// same noise for the same sequence of captures.
class SimulatedColourCameraSource : public ColourCameraSource {
public:
    static constexpr int kFirstNoiseFrame = 500000; // apart from the structured light's
    // Contract: `rig` and `mapping` outlive the source; mapping built from rig. Starts with
    // every projector black.
    SimulatedColourCameraSource(const SimRig& rig, const SimMapping& mapping);
    // The light projector `projector` emits as an ideal sRGB projector would (0..255 per
    // channel, the simulator's convention: linearImageFromSrgb8 of the drive shown); the rig's
    // own projector photometry is applied on capture. Contract: projector in range, image of
    // that projector's size.
    void setProjectorImage(int projector, ImageRGBF image);
    // Noise stream of the next capture; after each capture it counts up by one.
    void setNoiseFrame(int frameIndex) { mNoiseFrame = frameIndex; }
    Expected<ImageRGBF> captureColour(double exposure) override;
    std::string describe() const override { return "simulated colour camera"; }

private:
    const SimRig& mRig;
    const SimMapping& mMapping;
    std::vector<ImageRGBF> mImages;
    int mNoiseFrame = kFirstNoiseFrame;
};

// deploy/config/camera.toml: the real camera's model, as a ProjectorModel (OpenCV camera
// convention, see projector.h). Strict: every key is required, unknown keys are errors; each
// error names CameraModel::parse, the file and the key. The orientation is either yaw_deg /
// pitch_deg / roll_deg in the dome's frame (yaw = azimuth of the optical axis, 0 = the dome's
// forward, +90 = its right; pitch = elevation, 0 = the rim plane, below 90; roll turns the
// camera about its axis, positive from image right towards image down; yaw 0, pitch 45, roll 0 is
// makeSimCamera's aim) or `rotation`, a 3x3 matrix whose rows are the camera's x (image right),
// y (image down) and z (optical axis) in rig space; not both.
Expected<ProjectorModel> parseCameraModel(const std::string& tomlText, const std::string& origin,
                                          const DomeModel& dome);
Expected<ProjectorModel> loadCameraModel(const std::filesystem::path& file, const DomeModel& dome);

// The same for either kind of `wall`: a dome's as above (its dome's frame), a planar wall's
// with yaw / pitch / roll relative to the screen (yaw = azimuth about screen.planar.up of the
// optical axis, 0 = square into the screen, against its normal, +90 = its right; pitch =
// elevation above the plane perpendicular to up; yaw 0, pitch 0, roll 0 faces the screen
// square, image up along its up) and the position strictly in front of the screen (on its
// normal's side) instead of inside the dome.
Expected<ProjectorModel> parseCameraModel(const std::string& tomlText, const std::string& origin,
                                          const WallConfig& wall);
Expected<ProjectorModel> loadCameraModel(const std::filesystem::path& file, const WallConfig& wall);

// Dome point seen by each camera pixel (pixel centres at integers, row-major); NaN where the
// pixel's ray misses the screen or the lens model has no ray for it.
std::vector<glm::dvec3> cameraDomePoints(const ProjectorModel& camera, const DomeModel& dome);
// The screen point of each camera pixel on `wall`, dome or planar (planarScreenPoint: NaN
// beyond the screen's rectangle), as cameraDomePoints: what measureProjectors takes.
std::vector<glm::dvec3> cameraScreenPoints(const ProjectorModel& camera, const WallConfig& wall);

} // namespace speculum::calibration

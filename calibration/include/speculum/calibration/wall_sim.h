#pragma once
// Simulated projector-camera rig for a dome: what a calibration camera at the dome centre sees
// of the projectors' images, with optional, individually switched physical effects. It is the
// ground truth the structured-light decoder and the future calibrate tool are tested against.
// A planar wall gets the same simulation on a flat rectangular screen (SimRig::planar).
//
// Conventions: all pixel coordinates here are ProjectorModel's (pixel centres at integers, an
// image spans [-0.5, width - 0.5]); the structured-light decoder's continuous projector
// coordinates are these + 0.5. Projector images are linear light, 0..255 (255 = full white);
// camera images are DN. Rig space, metres, double precision throughout.
//
// Physical order of a render: direct light (overlapping projectors add), interreflection,
// camera vignetting, defocus, camera noise, exposure (gain, saturation at 255 DN, 8-bit
// quantisation). Without the exposure effect the gain is 1 and the output is unclipped float
// DN, so light adds exactly (two white projectors give 510).
//
// Determinism: a given seed gives the same rig and the same frames on every platform (own
// splitmix/Box-Muller draws, not the standard library's implementation-defined distributions).
// Thread use: all functions are pure; call them from any thread.

#include "speculum/calibration/structured_light.h"
#include "speculum/display/dome_view.h"
#include "speculum/common/dome.h"
#include "speculum/common/expected.h"
#include "speculum/common/projector.h"
#include "speculum/common/wall.h"

#include <glm/glm.hpp>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace speculum::calibration {

// Each effect is on exactly when its optional holds a value; an effect that is off runs no
// code at all. Values as in deploy/config/sim-rig.toml.
struct RigEffects {
    struct PoseError {
        double rotationDeg = 0.0;  // sigma per projector axis (pitch, yaw, roll), degrees
        double translationM = 0.0; // sigma per rig axis, metres
    };
    struct LensDistortion {
        double k1 = 0.0; // per projector: k1 * U(0.5, 1.5), seeded
        double k2 = 0.0; // per projector: k2 * U(0.5, 1.5), seeded
    };
    struct Defocus {
        double sigmaPx = 0.0; // Gaussian, camera pixels
    };
    struct Vignetting {
        double strength = 0.0; // gain 1 - strength * (1 - cos^4(angle off the camera axis))
    };
    struct CameraNoise {
        double sigmaDn = 0.0; // additive Gaussian, DN
    };
    struct Exposure {
        double gain = 1.0; // DN per (255 * linear light); then clip to 0..255 and round
    };
    struct Interreflection {
        double factor = 0.0; // albedo * bounce fraction: of the dome's mean direct irradiance
    };
    // Projector photometry (each drawn per projector from the seed; see ProjectorPhotometry).
    struct ProjectorGamma {
        double min = 2.2, max = 2.2; // per projector and channel, U(min, max)
    };
    struct ProjectorBlack {
        double min = 0.0, max = 0.0; // black level per projector, fraction of white, U(min, max)
    };
    struct ProjectorWhite {
        double spread = 0.0; // white per projector and channel: 1 + U(-spread, spread)
    };
    struct ProjectorCrosstalk {
        double amount = 0.0; // each off-diagonal entry of the primaries' matrix U(0, amount)
    };
    struct ProjectorVignetting {
        double strength = 0.0; // gain 1 - strength * (1 - cos^4(angle off the projector axis))
    };
    struct CameraResponse {
        double gamma = 1.0; // DN = 255 * (exposure)^(1 / gamma), after noise, before 8 bits
    };

    std::optional<PoseError> poseError;
    std::optional<LensDistortion> lensDistortion;
    std::optional<Interreflection> interreflection;
    std::optional<Vignetting> vignetting;
    std::optional<Defocus> defocus;
    std::optional<CameraNoise> cameraNoise;
    std::optional<Exposure> exposure;
    std::optional<ProjectorGamma> projectorGamma;
    std::optional<ProjectorBlack> projectorBlack;
    std::optional<ProjectorWhite> projectorWhite;
    std::optional<ProjectorCrosstalk> projectorCrosstalk;
    std::optional<ProjectorVignetting> projectorVignetting;
    std::optional<CameraResponse> cameraResponse;

    // Any of the projector photometry effects (gamma, black, white, crosstalk, vignetting).
    bool projectorPhotometry() const {
        return projectorGamma || projectorBlack || projectorWhite || projectorCrosstalk ||
               projectorVignetting;
    }

    // TOML names of the effects that are on, in physical order (e.g. "pose_error", "defocus").
    std::vector<std::string> enabled() const;
};

// A true projector's photometry (ground truth), drawn from the rig's seed. A projector image
// value v (0..255, the light an ideal sRGB projector would emit) is the drive d = sRGB(v / 255)
// per channel; the projector emits, per camera channel,
//   light = vignetting(pixel) * primaries * (black + (1 - black) * d^gamma)
// in units of an ideal projector's full white. Identity (gamma unused, black 0, primaries I,
// no vignetting) where the rig lists none of the projector effects.
struct ProjectorPhotometry {
    glm::dvec3 gamma{2.2};
    double black = 0.0;
    glm::dmat3 primaries{1.0}; // column c: the camera RGB of channel c at full drive
    double vignetting = 0.0;   // strength; 0 = none
    bool srgbResponse = true;  // no gamma effect: the drive is decoded by the sRGB curve
};

struct SimRig {
    DomeModel dome; // dome walls (for a planar wall the unused default of its [screen.dome])
    std::vector<ProjectorModel> trueProjectors;    // what the simulation renders with
    std::vector<ProjectorModel> nominalProjectors; // nominalDomeProjector, what a tool assumes
    // At the dome centre, aimed at azimuth 0, elevation 45 deg (the middle of the projected
    // front half). Pinhole plus a strong barrel term standing in for a fisheye (see makeCamera).
    ProjectorModel camera;
    RigEffects effects;
    std::uint64_t seed = 1;
    // One per true projector when effects.projectorPhotometry(); empty otherwise.
    std::vector<ProjectorPhotometry> photometry;
    // Planar walls: the screen the light lands on (a rectangle; light beyond it is lost), the
    // projectors nominalPlanarProjector's and the camera makePlanarSimCamera's.
    std::optional<PlanarScreen> planar;
};

// Where `ray` meets the planar screen inside its rectangle; nullopt when it misses (parallel,
// behind the origin, or beyond the edges).
std::optional<glm::dvec3> planarScreenPoint(const PlanarScreen& screen, const Ray& ray);
// Wall pixel coordinates (x right from the wall's left edge, y down from its top, continuous,
// the wall's tileRect units) of a point on the planar screen.
glm::dvec2 planarWallPixel(const WallConfig& wall, const glm::dvec3& point);
// Its inverse: the point on the planar screen at wall pixel coordinates `wallPixel`.
glm::dvec3 planarWallPoint(const WallConfig& wall, const glm::dvec2& wallPixel);

// The planar wall's projector for tile `tileId`, nominally: on the tile's axis 1.5 tile widths
// in front of it, facing it square, no lens shift or distortion, its image exactly the tile's
// rectangle on the screen. Contract: a planar wall, tileId in range.
ProjectorModel nominalPlanarProjector(const WallConfig& wall, int tileId);
// The planar rig's camera: a pinhole at the viewer's eye aimed at the screen centre, `fovDeg`
// across the width, square pixels.
ProjectorModel makePlanarSimCamera(const WallConfig& wall, int width, int height, double fovDeg);

// Camera with `fovDeg` across the image width, at the dome centre, aimed at azimuth 0,
// elevation 45 deg (see SimRig::camera): display::makeWideCamera's lens. Contract: as
// makeWideCamera.
ProjectorModel makeSimCamera(const DomeModel& dome, int width, int height, double fovDeg);

// Parse a rig file (deploy/config/sim-rig.toml documents it) against a dome or planar `wall`:
// one projector per tile (interreflection is a dome effect: an error on a planar wall). Errors
// ("SimRig::parse (origin): ...") name the offending key; unknown keys are errors; an effect whose
// table is absent is off; a present effect needs all its keys.
// `cameraScale` (> 0, contract) multiplies the camera's width and height, its field of view
// kept: speculum-bench-calibration's camera-resolution sweep.
Expected<SimRig> parseRig(const std::string& tomlText, const std::string& origin,
                          const WallConfig& wall, double cameraScale = 1.0);
Expected<SimRig> loadRig(const std::filesystem::path& file, const WallConfig& wall,
                         double cameraScale = 1.0);

// Camera-pixel -> (dome point, projector pixels) under the true models (display's geometry),
// plus what the switched-on effects need, computed once per rig: calibration renders ~100
// patterns through the same rig, each then a gather.
struct SimMapping : display::DomeViewMapping {
    // Only with vignetting on: per camera pixel gain.
    std::vector<double> vignetting;
    // Only with interreflection on: per projector, per pixel (row-major) footprint area on the
    // screen in m^2 (0 where any corner of the pixel misses the screen).
    std::vector<std::vector<double>> projectorPixelArea;
};

SimMapping buildSimMapping(const SimRig& rig);

// One camera frame. `projectorImages` holds one image per projector, each of that projector's
// size (contract). `frameIndex` selects the noise stream: the same (seed, frame) gives the
// same image. The mapping must come from this rig (contract on sizes).
GreyImage renderCameraView(const SimRig& rig, const SimMapping& mapping,
                           const std::vector<GreyImage>& projectorImages, int frameIndex = 0);
// The same with the camera's exposure scaled by `exposureScale` (> 0; 1 = the rig's) and the
// projector photometry applied or not (renderCameraViewRgb applies it in colour first).
GreyImage renderCameraView(const SimRig& rig, const SimMapping& mapping,
                           const std::vector<GreyImage>& projectorImages, int frameIndex,
                           double exposureScale, bool applyProjectorPhotometry);

// The camera's capture of a uniformly lit target filling its view (a diffuser over the lens:
// how a camera's flat field is measured, calibration/flat_field.h): `level` of one projector's
// full white at every camera pixel, through the camera's own effects only (vignetting,
// defocus, exposure, noise, response, 8 bits). Contract: level >= 0, exposureScale > 0,
// mapping from this rig.
GreyImage renderFlatFieldCapture(const SimRig& rig, const SimMapping& mapping, double level,
                                 int frameIndex, double exposureScale = 1.0);

// What projector `projector` emits for `image` (0..255 per channel, see ProjectorPhotometry),
// in the same units; the image itself where the rig has no projector photometry. Contract:
// projector in range, image of its size.
ImageRGBF projectorLight(const SimRig& rig, int projector, const ImageRGBF& image);
// The projector's true light for one drive value d (0..1) of every channel, before
// vignetting: black + (1 - black) d^gamma per channel, then the primaries.
glm::dvec3 projectorResponse(const ProjectorPhotometry& p, const glm::dvec3& drive);
// Convenience for a single frame: builds the mapping first.
GreyImage renderCameraView(const SimRig& rig, const std::vector<GreyImage>& projectorImages,
                           int frameIndex = 0);

// Image helpers the simulator and the tests' synthetic camera share. Bilinear between pixel
// centres (at integers), black outside; separable Gaussian, clamped at the borders, 4 sigma.
double bilinear(const GreyImage& img, const glm::dvec2& p);
void gaussianBlur(std::vector<double>& img, int w, int h, double sigma);

// Ground truth. Where the centre ray of `cameraPixel` meets the screen, which pixel of true
// projector `projector` lights it; nullopt when the ray misses the screen or the point is
// outside that projector's image.
std::optional<glm::dvec2> trueProjectorPixelOfCameraPixel(const SimRig& rig, int projector,
                                                          const glm::dvec2& cameraPixel);
// Screen point lit by `pixel` of projector `projector`, true or nominal model; nullopt when
// its ray leaves below the rim or the lens model has no ray for it.
std::optional<glm::dvec3> domePointOfProjectorPixel(const SimRig& rig, int projector,
                                                    const glm::dvec2& pixel, bool trueModel);

} // namespace speculum::calibration

#pragma once
// Photometric calibration of a dome or a planar wall: after the geometric one, per projector a
// colour correction (display::ColourCorrection) the warp stage applies: blend (alpha) maps that sum
// to 1 in linear light where projectors overlap, black-lift (beta) maps, a gamut matrix and inverse
// transfer curves. What it measures goes through one small interface (PhotometricRig: flat drives
// shown, colour frames captured at an exposure), so the simulator and a real wall share the
// pipeline.
//
// Blend weights are computed from the fitted projector models on the screen itself (ScreenImage:
// the dome's projector models, a planar wall's homographies plus residuals): at a screen point
// x each projector k that lights it gets w_k = smoothstep(distance on the screen from x to k's
// image border / ramp width), and alpha_k = w_k / sum w. Only sides that hand over count: a
// side beyond which no other projector lights the screen (the lit area's outer edge) has no
// ramp, so overlaps that end at a wall's edge do not turn into a 0/0 there. Where another projector
// covers x, the border is taken half a pixel inside (k's outermost pixel centres, where its
// bilinear image starts fading to black), fading back to the image's edge where the others are near
// their own borders too (the tips of unlit notches). smoothstep is C1, so is the ratio where the
// sum is positive; where every covering projector is at its border (sum 0: the 0/0 of coverage
// edges) the covering projectors share equally.
//
// Thread use: pure functions; PhotometricRig implementations belong to one thread.

#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/screen_image.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/dome.h"
#include "speculum/common/expected.h"
#include "speculum/common/image.h"
#include "speculum/common/projector.h"
#include "speculum/display/colour_correction.h"

#include <glm/glm.hpp>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace speculum::calibration {

struct BlendOptions {
    // Width of the C1 ramp on the screen, metres: 1/8 of the paper dome's radius is about half
    // a nominal seam's overlap at the rim, wide enough that a 1-pixel misregistration moves the
    // weights by well under 1 %. The planar paper wall's overlaps (0.102 and 0.076 m) are
    // narrower than it: there the weights are ratios of the ramps' low ends, C1 across the
    // whole overlap.
    double rampWidthM = 0.25;
};

// Weight of every projector at screen point `x` (one per projector, in order): each in
// [0, 1], summing to 1 where any projector lights x, all 0 where none does; never NaN.
std::vector<double> blendWeights(const ScreenImages& projectors, const glm::dvec3& x,
                                 const BlendOptions& options = {});
// Projector `j`'s alpha map (width*height of its image, rows top to bottom): blendWeights at
// the screen point each pixel lights, 0 where its light misses the screen.
std::vector<float> alphaMap(const ScreenImages& projectors, int j,
                            const BlendOptions& options = {});
// The same for projector models on a dome (domeScreenImages).
std::vector<double> blendWeights(const std::vector<ProjectorModel>& projectors,
                                 const DomeModel& dome, const glm::dvec3& x,
                                 const BlendOptions& options = {});
std::vector<float> alphaMap(const std::vector<ProjectorModel>& projectors, const DomeModel& dome,
                            int j, const BlendOptions& options = {});

// ---- transfer curves ----
struct GammaFit {
    double gamma = 0.0;
    double rmsResidual = 0.0; // of the normalised curve
    int iterations = 0;
};
// Fits t = d^gamma to normalised ramp samples (d in (0, 1], t the response over its range) by
// Gauss-Newton on gamma with a convergence check (|step| < 1e-10). Errors name fitGamma: fewer
// than 3 samples with d > 0, or no convergence.
Expected<GammaFit> fitGamma(const std::vector<double>& drive, const std::vector<double>& response);
// The inverse of t = d^gamma as a LUT of ColourCorrection::kTransferSize entries over t in
// [0, 1]: monotone, in [0, 1], and with its slope near black bounded by kMaxInverseSlope (the
// exact inverse's slope is infinite at 0, which would amplify any error near black).
constexpr double kMaxInverseSlope = 64.0;
std::vector<float> inverseGammaLut(double gamma);
// The inverse of the measured curve: d^gamma times the measured ratio t_i / d_i^gamma,
// interpolated linearly between the samples (held below the first one), which follows a
// projector whose curve is no pure power (an sRGB toe); same bounds as inverseGammaLut.
// Contract: samples as fitGamma takes them, gamma > 0.
std::vector<float> inverseTransferLut(double gamma, const std::vector<double>& drive,
                                      const std::vector<double>& response);

// Camera response from two exposures of one scene (the second at half the first's exposure):
// DN = 255 x^(1/g); returns g (1 = linear). Pixels saturated in the first or below `floorDn`
// in the second are ignored. Errors name fitCameraResponse: too few usable pixels.
Expected<double> fitCameraResponse(const ImageRGBF& full, const ImageRGBF& half,
                                   double floorDn = 8.0);

// ---- the measurement ----
// What photometric calibration needs of a wall: every projector shows a flat drive (0..1 per
// channel, the value the projector is sent), then a colour frame in camera DN (the camera's
// response not undone) at `exposure` times its base exposure.
class PhotometricRig {
public:
    virtual ~PhotometricRig() = default;
    virtual Status showFlat(const std::vector<glm::dvec3>& drives) = 0;
    virtual Expected<ImageRGBF> capture(double exposure) = 0;
};

// The simulator as a PhotometricRig (renderCameraViewRgb, the rig's effects; each capture its
// own noise frame).
class SimulatedPhotometricRig : public PhotometricRig {
public:
    // Contract: rig and mapping outlive this; mapping from rig.
    SimulatedPhotometricRig(const SimRig& rig, const SimMapping& mapping);
    Status showFlat(const std::vector<glm::dvec3>& drives) override;
    Expected<ImageRGBF> capture(double exposure) override;

private:
    const SimRig& mRig;
    const SimMapping& mMapping;
    std::vector<ImageRGBF> mImages;
    int mFrame = 500000; // noise frames apart from the structured light's
};

// The camera's response exponent (DN = 255 x^(1/g)) from two exposures of every projector at a
// flat mid grey (fitCameraResponse). Errors name measureCameraResponse.
Expected<double> measureCameraResponse(PhotometricRig& rig, int projectorCount);

// A camera source whose captures are linearised: DN -> 255 (DN / 255)^gamma, so the
// structured-light decoder (which assumes a linear camera) sees light. Saturated pixels stay
// at 255 and are flagged as before. Contract: `inner` outlives this, gamma > 0.
class LinearisedCameraSource : public CameraSource {
public:
    LinearisedCameraSource(CameraSource& inner, double gamma);
    Expected<GreyImage> capture() override;
    std::string describe() const override;

private:
    CameraSource& mInner;
    double mGamma;
};

// The luminance target's default bound on its relative fall, per metre of screen: 0.15 / m is
// ~0.5 % per degree on the paper dome, below what a viewer sees as a gradient
// (PhotometricOptions::gradientPerM, speculum-calibrate --luminance-gradient).
inline constexpr double kDefaultLuminanceGradientPerM = 0.15;
// Above this a bound no longer constrains any screen this calibrates (a fall of 1000x per
// metre): the target is the reachable white itself.
inline constexpr double kMaxLuminanceGradientPerM = 1000.0;
// What is wrong with `gradientPerM` as the luminance target's bound ("not a number in [0,
// 1000]": NaN, infinite, negative or above kMaxLuminanceGradientPerM), or empty when nothing is.
// calibratePhotometry and speculum-calibrate's --luminance-gradient both refuse by it.
std::string luminanceGradientProblem(double gradientPerM);

struct PhotometricOptions {
    // The camera response exponent if already measured (measureCameraResponse); 0: measure it.
    double cameraGamma = 0.0;
    BlendOptions blend;
    int rampLevels = 9; // per channel, 0 and 1 included
    // Luminance target: the achievable (blended) white may fall by at most this fraction per
    // metre on the screen (a constrained gradient, Majumder-Stevens style): 0 = as dim as the
    // dimmest point everywhere, large = no uniformity, each point as bright as it can be.
    // Finite, in [0, kMaxLuminanceGradientPerM] (luminanceGradientProblem; else
    // calibratePhotometry errors).
    double gradientPerM = kDefaultLuminanceGradientPerM;
    bool beta = true; // lift black outside overlaps
    // The calibration camera's flat field (per camera pixel gain, its lens fall-off), measured
    // once per camera like its geometric model; empty = flat. Without it the camera's
    // fall-off would be taken for the dome's and "corrected" into the wall.
    std::vector<double> cameraFlatField;
    std::function<void(const std::string&)> progress;
};

struct ProjectorPhotometryMeasured {
    glm::dvec3 gamma{0.0};
    glm::dvec3 gammaRms{0.0};
    glm::dmat3 primaries{1.0}; // columns: camera RGB per channel, green row summing to 1
    double black = 0.0;        // black over white range (mean over its pixels)
};

struct PhotometricResult {
    double cameraGamma = 1.0; // recovered camera response exponent
    std::vector<ProjectorPhotometryMeasured> projectors;
    std::vector<display::ColourCorrection> corrections; // one per projector
    double targetBlack = 0.0;                           // linearised camera DN
    // The luminance target's bound (PhotometricOptions::gradientPerM) and what it costs in
    // light: the target's mean over the reachable white's mean, over the cells the camera saw
    // lit (1: no light given up for uniformity).
    double gradientPerM = kDefaultLuminanceGradientPerM;
    double targetOverReachable = 1.0;
    // The target's relaxation: forward + backward sweeps run, and whether the last changed
    // nothing (else the bound holds only where the sweeps reached).
    int targetSweeps = 0;
    bool targetConverged = true;
    std::string summary() const;
};

// Measures every projector through `rig` and builds the corrections. `projectors` are the
// fitted images on the screen (geometric calibration), `camera` the calibration camera's
// model, `cameraDomePoints` its screen point per pixel (NaN: none). Errors name
// calibratePhotometry: a capture failed, a projector the camera does not see, a fit failed.
Expected<PhotometricResult> calibratePhotometry(const ScreenImages& projectors,
                                                const ProjectorModel& camera,
                                                const std::vector<glm::dvec3>& cameraDomePoints,
                                                PhotometricRig& rig,
                                                const PhotometricOptions& options);
// The same for projector models on a dome (domeScreenImages).
Expected<PhotometricResult> calibratePhotometry(const std::vector<ProjectorModel>& projectors,
                                                const DomeModel& dome, const ProjectorModel& camera,
                                                const std::vector<glm::dvec3>& cameraDomePoints,
                                                PhotometricRig& rig,
                                                const PhotometricOptions& options);

// ---- ground truth on the simulator ----
struct SeamStats {
    long edgePairs = 0;       // neighbouring camera pixels with a projector's image border between
    double maxStep = 0.0;     // max |L(a) - L(b)| / max(L(a), L(b)) over those pairs
    double p99Step = 0.0;     // 99th percentile of the same
    double interiorP99 = 0.0; // the same statistic away from any border (the natural gradient)
    double meanLevel = 0.0;   // mean luminance over lit pixels, in one projector's white
    // Black (content 0): mean luminance where two or more projectors overlap and where one
    // lights the dome, and their relative difference |in - out| / out.
    double blackInOverlaps = 0.0, blackOutside = 0.0, blackDifference = 0.0;
    // The luminance image itself (camera size, 0 where unlit) and the projectors lighting each
    // pixel, for profiles across seams.
    int width = 0, height = 0;
    std::vector<double> luminance;
    std::vector<std::uint8_t> coverage;
    std::string describe() const;
};

// The light on the dome of flat content `grey` (linear, 0..1) through `corrections` (one per
// projector; empty = none: the projectors driven with the sRGB encode of grey, as without
// calibration) and the rig's true projectors, photometry included and no camera effect, seen
// by the rig's camera; unquantised drives, so the figures are the design's, above any 8- or
// 10-bit floor. `mapping` from `rig` (contract).
SeamStats measureSeams(const SimRig& rig, const SimMapping& mapping,
                       const std::vector<display::ColourCorrection>& corrections, double grey);

// A CSV of luminance profiles through a seam, before and after correction: the camera row at
// 70 % of its height (across the vertical seams of the lower row) and the column at its centre
// (across the horizontal seam and the four-projector corner, up to the zenith). Columns:
// profile, index, coverage, uncorrected, corrected. deploy/plot-seam-profile.py plots it.
Status writeSeamProfile(const SeamStats& before, const SeamStats& after,
                        const std::filesystem::path& file);

} // namespace speculum::calibration

#pragma once
// The viewer's eye view of a dome through the wall simulator, in colour: what each projector
// shows (an RGB image per projector), composited on the dome by the simulated rig and seen by
// a camera standing at the viewer's eye. speculum-eye-view compares it with a reference render
// of the scene from the eye; the master writes the dome job's eye-view.png with it.
//
// Conventions: projector and camera images here are ImageRGBF with linear light 0..255 per
// channel (255 = one projector's full white, as the grey simulator's GreyImage), rows top to
// bottom. 8-bit files are sRGB-encoded (what the renderer writes), converted with
// linearFromSrgb8 / srgb8FromLinear. Rig space, metres, double precision.
//
// Speed: build the rig's SimMapping once (buildSimMapping: one ray per camera pixel, one
// projection per projector); each frame is then a gather per channel.
// Thread use: all functions are pure; call them from any thread.

#include "speculum/calibration/wall_sim.h"
#include "speculum/calibration/warp_lut.h"
#include "speculum/common/expected.h"
#include "speculum/common/image.h"
#include "speculum/common/wall.h"

#include <glm/glm.hpp>

#include <cstdint>
#include <vector>

namespace speculum::calibration {

// The camera that stands in for the viewer's eye: makeSimCamera's fisheye-like lens, aimed by
// default at the middle of the projected front half (azimuth 0, elevation 40 deg).
struct ViewerCamera {
    int width = 512;
    int height = 512;
    double fovDeg = 150.0;
    double azimuthDeg = 0.0;
    double elevationDeg = 40.0;
};

// `rig` with its camera replaced by the viewer camera at `eye` (normally wall.eye; not the
// dome centre the calibration camera uses). Projectors, effects and seed are kept.
// Contract: as makeSimCameraAt.
SimRig viewerRig(const SimRig& rig, const glm::dvec3& eye, const ViewerCamera& camera = {});

// The rig a perfect installation would be: true projectors = nominal (nominalDomeProjector),
// no effects, viewer camera at wall.eye. Contract: a dome wall.
SimRig idealRig(const WallConfig& wall, const ViewerCamera& camera = {});

// `effects` without the ones that belong to the calibration camera or photometry
// (interreflection, vignetting, defocus, noise, exposure): the projectors' geometry only (pose
// error, lens distortion). A geometric warp can only be judged on those.
RigEffects geometricEffects(const RigEffects& effects);

// The camera's RGB image: the grey simulator (renderCameraView) run once per channel. The
// three channels share one noise stream (the same frameIndex): camera noise, where the rig has
// it, is then grey (luminance) noise, and a frame is the same for a seed and frame index
// whatever the content. `projectorImages` holds one image per true projector, each of its
// size (contract); `mapping` must come from `rig` (contract, as renderCameraView).
ImageRGBF renderCameraViewRgb(const SimRig& rig, const SimMapping& mapping,
                              const std::vector<ImageRGBF>& projectorImages, int frameIndex = 0);

// Per camera pixel (row-major), the unit direction from `eye` through the dome point the pixel
// sees; NaN where it sees no screen. The reference view samples the scene along these. Rig
// space: a frame's camera pose rotates them into the world, as rigFrustumToWorld does frusta.
std::vector<glm::dvec3> eyeDirections(const SimMapping& mapping, const glm::dvec3& eye);

// Per camera pixel, how many true projectors light its dome point (0 = none, 2+ = overlap).
std::vector<std::uint8_t> coverage(const SimMapping& mapping);

// Divides each camera pixel lit by n >= 2 projectors by n: the ideal blend (alpha maps that
// sum to one in linear light), which measured blend maps approach. Contract: sizes match.
void averageOverlaps(ImageRGBF& view, const std::vector<std::uint8_t>& coverage);
// sRGB-encoded 8-bit (alpha ignored) <-> linear light 0..255. srgb8FromLinear clamps to
// 0..255 linear and rounds to nearest; alpha 255.
ImageRGBF linearFromSrgb8(const ImageRGBA8& image);
ImageRGBA8 srgb8FromLinear(const ImageRGBF& image);

// A projector's image from its rendered tile through a warp table on the CPU, as the node's GPU
// warp pass does it: table (u, v) in [0, 1] over the tile (v down) picks the tile point,
// bilinear between pixel centres and clamped at the edges; confidence 0 or NaN gives black.
// Contract: a finite-sized tile, a table of the projector's size.
ImageRGBF warpOnCpu(const WarpLut& table, const ImageRGBF& tile);

// The dome job's view from the viewer's eye: the nodes' rendered tiles (sRGB 8-bit, as they
// send them) through their nominal warps, thrown by the nominal projectors onto the dome and
// seen by the viewer camera at wall.eye, with overlaps averaged (the ideal blend: alpha maps
// that sum to one; there are no measured blend maps yet). What a perfectly installed
// wall would show. Errors (naming domeEyeView) where a tile is missing or of the wrong size.
struct DomeEyeView {
    ImageRGBA8 image;
    long litPixels = 0;     // camera pixels that see a lit dome point
    long overlapPixels = 0; // of those, lit by two or more projectors (averaged)
    double buildMs = 0.0;   // rig + mapping
    double compositeMs = 0.0;
};
Expected<DomeEyeView> domeEyeView(const WallConfig& wall, const std::vector<ImageRGBA8>& tiles,
                                  const ViewerCamera& camera = {});

} // namespace speculum::calibration

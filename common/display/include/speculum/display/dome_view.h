#pragma once
// The dome as the viewer sees it, on the CPU: what each projector shows (its tile through its
// warp table), thrown by the projector models onto the dome and seen by a wide camera standing
// at the viewer's eye. The master writes the dome job's eye-view.png with it; the calibration's
// wall simulator adds its physical effects on top of the same geometry.
//
// Conventions: projector and camera images are ImageRGBF in linear light 0..255 per channel
// (255 = one projector's full white), rows top to bottom; 8-bit tiles are sRGB-encoded
// (speculum/common/color.h converts). Pixel coordinates are ProjectorModel's (centres at
// integers). Rig space, metres, double precision.
// Speed: build the mapping once per camera and projector set (one ray per camera pixel, one
// projection per projector); each frame is then a gather.
// Thread use: all functions are pure; call them from any thread.

#include "speculum/common/dome.h"
#include "speculum/common/expected.h"
#include "speculum/common/image.h"
#include "speculum/common/projector.h"
#include "speculum/common/wall.h"
#include "speculum/display/warp_lut.h"

#include <glm/glm.hpp>

#include <cstdint>
#include <vector>

namespace speculum::display {

// A wide camera: pinhole plus a strong barrel term standing in for a fisheye, `fovDeg` across
// the image width, at `position`, aimed at dome direction (azimuthRad, elevationRad) with image
// "right" horizontal in the dome frame. The radial term k2 = k1^2 / 2 keeps
// r (1 + k1 r^2 + k2 r^4) monotonic for every radius, so the model never folds and every pixel
// has a ray. Contract: sizes >= 1, 0 < fovDeg < 180, finite position, an aim that is not
// straight up or down.
ProjectorModel makeWideCamera(const DomeModel& dome, const glm::dvec3& position, int width,
                              int height, double fovDeg, double azimuthRad, double elevationRad);

// The camera that stands in for the viewer's eye: aimed by default at the middle of the
// projected front half (azimuth 0, elevation 40 deg).
struct ViewerCamera {
    int width = 512;
    int height = 512;
    double fovDeg = 150.0;
    double azimuthDeg = 0.0;
    double elevationDeg = 40.0;
};
ProjectorModel makeViewerCamera(const DomeModel& dome, const glm::dvec3& eye,
                                const ViewerCamera& camera);

// Camera pixel -> (dome point, projector pixels): for every camera pixel, the dome point its
// centre ray meets and each projector pixel that lights that point.
struct DomeViewMapping {
    struct Tap {
        int projector = 0;
        glm::dvec2 pixel{0.0}; // projector pixel, inside its image
    };
    int cameraWidth = 0;
    int cameraHeight = 0;
    int projectorCount = 0;
    std::vector<glm::dvec3> domePoints;  // per camera pixel; NaN where it sees no screen
    std::vector<std::uint32_t> tapStart; // taps of camera pixel i: [tapStart[i], tapStart[i+1])
    std::vector<Tap> taps;
};
DomeViewMapping buildDomeViewMapping(const DomeModel& dome, const ProjectorModel& camera,
                                     const std::vector<ProjectorModel>& projectors);

// Light arriving at each camera pixel: the sum over its taps of the projector images sampled
// bilinearly (black outside), linear light, no camera effects. Contract: one image per
// projector of the mapping, each of its projector's size (`projectors` as for the mapping).
ImageRGBF composite(const DomeViewMapping& mapping, const std::vector<ImageRGBF>& projectorImages);

// Per camera pixel (row-major), the unit direction from `eye` through the dome point the pixel
// sees; NaN where it sees no screen. Rig space.
std::vector<glm::dvec3> eyeDirections(const DomeViewMapping& mapping, const glm::dvec3& eye);
// Per camera pixel, how many projectors light its dome point (0 = none, 2+ = overlap).
std::vector<std::uint8_t> coverage(const DomeViewMapping& mapping);
// Divides each camera pixel lit by n >= 2 projectors by n: the ideal blend (alpha maps that
// sum to one in linear light), which measured blend maps approach. Contract: sizes match.
void averageOverlaps(ImageRGBF& view, const std::vector<std::uint8_t>& coverage);

// A projector's image from its rendered tile through a warp table, as the node's GPU warp pass
// does it: table (u, v) in [0, 1] over the tile (v down) picks the tile point, bilinear between
// pixel centres in linear light and clamped at the edges, times the confidence; confidence 0
// or NaN gives black. Contract: a non-empty tile, a table of the projector's size.
ImageRGBF warpOnCpu(const WarpLut& table, const ImageRGBF& tile);

// The dome job's view from the viewer's eye: the nodes' rendered tiles (sRGB 8-bit, as they
// send them) through their nominal warps (re-expressed in the frustum a node rendered with where
// the wall stores a render_frustum: renderFrustum), thrown by the nominal projectors onto the dome
// and seen by the viewer camera at wall.eye, with overlaps averaged (the ideal blend). What a
// perfectly installed wall would show. Errors (naming domeEyeView) where the wall is not a dome
// or a tile is missing or of the wrong size.
struct DomeEyeView {
    ImageRGBA8 image;
    long litPixels = 0;     // camera pixels that see a lit dome point
    long overlapPixels = 0; // of those, lit by two or more projectors (averaged)
    double buildMs = 0.0;   // camera + mapping
    double compositeMs = 0.0;
};
Expected<DomeEyeView> domeEyeView(const WallConfig& wall, const std::vector<ImageRGBA8>& tiles,
                                  const ViewerCamera& camera = {});

} // namespace speculum::display

#pragma once
// The viewer's eye view of a dome through the wall simulator, in colour: what each projector
// shows (an RGB image per projector), composited on the dome by the simulated rig (its
// effects included) and seen by a camera standing at the viewer's eye. speculum-eye-view
// compares it with a reference render of the scene from the eye. The effect-free geometry
// (cameras, mapping, warp, ideal blend) is display's (speculum/display/dome_view.h).
//
// Conventions: projector and camera images here are ImageRGBF with linear light 0..255 per
// channel (255 = one projector's full white, as the grey simulator's GreyImage), rows top to
// bottom. 8-bit files are sRGB-encoded (what the renderer writes), converted with
// speculum/common/color.h. Rig space, metres, double precision.
//
// Speed: build the rig's SimMapping once (buildSimMapping: one ray per camera pixel, one
// projection per projector); each frame is then a gather per channel.
// Thread use: all functions are pure; call them from any thread.

#include "speculum/calibration/wall_sim.h"
#include "speculum/display/dome_view.h"
#include "speculum/common/expected.h"
#include "speculum/common/image.h"
#include "speculum/common/wall.h"

#include <glm/glm.hpp>

#include <cstdint>
#include <vector>

namespace speculum::calibration {

// `rig` with its camera replaced by the viewer camera at `wall.eye` (not the dome centre the
// calibration camera uses; the planar rig's camera is already there, aimed at the screen
// centre). Projectors, effects and seed are kept. A dome gets display::makeViewerCamera (its
// contract); a planar wall makePlanarSimCamera, `camera`'s width, height and fovDeg (azimuth
// and elevation unused: it looks at the wall's centre).
SimRig viewerRig(const SimRig& rig, const WallConfig& wall,
                 const display::ViewerCamera& camera = {});

// The rig a perfect installation would be: true projectors = nominal (nominalDomeProjector or
// nominalPlanarProjector), no effects, the viewer camera of viewerRig.
SimRig idealRig(const WallConfig& wall, const display::ViewerCamera& camera = {});

// `effects` without the ones that belong to the calibration camera (interreflection,
// vignetting, defocus, noise, exposure, camera response): the projectors' own effects only
// (pose error, lens distortion and their photometry), which a viewer sees as well.
RigEffects geometricEffects(const RigEffects& effects);

// The camera's RGB image: the grey simulator (renderCameraView) run once per channel. The
// three channels share one noise stream (the same frameIndex): camera noise, where the rig has
// it, is then grey (luminance) noise, and a frame is the same for a seed and frame index
// whatever the content. `projectorImages` holds one image per true projector, each of its
// size (contract); `mapping` must come from `rig` (contract, as renderCameraView).
ImageRGBF renderCameraViewRgb(const SimRig& rig, const SimMapping& mapping,
                              const std::vector<ImageRGBF>& projectorImages, int frameIndex = 0);
// The same at `exposureScale` times the rig's exposure (multi-exposure captures). The rig's
// projector photometry (projectorLight) is applied to each image first.
ImageRGBF renderCameraViewRgb(const SimRig& rig, const SimMapping& mapping,
                              const std::vector<ImageRGBF>& projectorImages, int frameIndex,
                              double exposureScale);

} // namespace speculum::calibration

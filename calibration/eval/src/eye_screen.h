#pragma once
// What renderEyeView needs to know about the screen, and nothing else does: where the eye camera
// stands and looks, what each node renders before calibration, and the reference view the
// composite is compared with. A dome and a planar wall implement it (makeEyeScreen); the camera
// pixel -> screen point -> projector pixel mapping is the simulator's (calibration::
// buildSimMapping, which already serves both screens), the tiles, warps, composite and figures
// are shared.
//
// Private to the eval module. Thread use: immutable; the reference renders on the caller's GL
// context.

#include "speculum/calibration/wall_sim.h"
#include "speculum/common/expected.h"
#include "speculum/common/frustum.h"
#include "speculum/common/image.h"
#include "speculum/common/wall.h"
#include "speculum/display/dome_view.h"
#include "speculum/display/warp_lut.h"
#include "speculum/eval/eye_view.h"
#include "speculum/node/renderer.h"

#include <glm/glm.hpp>

#include <memory>
#include <string>
#include <vector>

namespace speculum::eval::detail {

// What a node renders with no calibration: speculum-node's frustum (rig space, eye at
// wall.eye) and its table (tile size).
struct NominalTile {
    Frustum rigFrustum;
    display::WarpLut warp;
};

struct Reference {
    ImageRGBF image;         // linear light 0..255, eye-camera size; black where no screen is seen
    std::string description; // report()'s line: how it was rendered
};

class EyeScreen {
public:
    virtual ~EyeScreen() = default;
    // The eye camera `options` ask for, its defaults (0 sizes or field of view) resolved.
    virtual display::ViewerCamera camera(const EyeViewOptions& options) const = 0;
    // Where the camera looks, for report()'s head ("aimed at ...").
    virtual std::string aim(const display::ViewerCamera& camera) const = 0;
    // Errors name the tile (a dome patch that misses the dome).
    virtual Expected<NominalTile> nominalTile(int tileId) const = 0;
    // The scene from the eye moved by `pose`, as `rig`'s eye camera would see it with a
    // perfect screen: `dirs` are its pixels' lines of sight (display::eyeDirections).
    virtual Reference reference(node::Renderer& renderer, const CameraPose& pose,
                                const calibration::SimRig& rig, const std::vector<glm::dvec3>& dirs,
                                const std::vector<NominalTile>& nominal,
                                const EyeViewOptions& options) const = 0;
};

// The dome's or the planar wall's implementation for `wall` (copied).
std::unique_ptr<EyeScreen> makeEyeScreen(const WallConfig& wall);

} // namespace speculum::eval::detail

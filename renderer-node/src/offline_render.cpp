// Rendering without a master: one tile, or a planar wall through one frustum (the reference the
// stitched wall must equal).
#include "speculum/node/node.h"

#include "speculum/common/frustum.h"
#include "speculum/common/image.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/display/tile_projection.h"
#include "speculum/node/gl_context.h"
#include "speculum/node/renderer.h"

namespace speculum::node {

Status renderOffline(const OfflineRender& request) {
    auto wall = request.wallFile.empty() ? Expected<WallConfig>(defaultWall())
                                         : loadWallConfig(request.wallFile);
    if (!wall) {
        return wall.error();
    }
    WallConfig w = request.scaleDivisor > 1 ? wall->scaledDown(request.scaleDivisor) : *wall;
    auto scene =
        request.sceneFile.empty() ? Expected<Scene>(defaultScene()) : loadScene(request.sceneFile);
    if (!scene) {
        return scene.error();
    }
    if (request.tileId >= w.nodeCount()) {
        return makeError("renderOffline: tile " + std::to_string(request.tileId) +
                         " outside the wall's " + std::to_string(w.nodeCount()) + " tiles");
    }
    auto gl = GlContext::createHeadless();
    if (!gl) {
        return gl.error();
    }
    auto renderer = Renderer::create(*scene, request.settings);
    if (!renderer) {
        return renderer.error();
    }
    double t = request.frame / scene->fps;
    for (size_t i = 0; i < scene->objects.size(); ++i) {
        renderer.value()->setModelMatrix(i, scene->objects[i].modelAt(t));
    }
    CameraPose pose = scene->cameraAt(t);
    bool whole = request.tileId < 0;
    if (w.screenType == ScreenType::Dome) {
        if (whole) {
            return makeError("renderOffline: a dome wall has no single-frustum reference; "
                             "render a tile with --tile");
        }
        auto projection = display::TileProjection::create(w, request.tileId);
        if (!projection) {
            return projection.error();
        }
        renderer.value()->setWarp(*projection->warp());
        (void)renderer.value()->render(projection->frustum(pose), w.tileWidth, w.tileHeight);
        return writeImage(renderer.value()->readback(), request.output);
    }
    Frustum f = whole ? wallFrustum(w, pose) : tileFrustum(w, request.tileId, pose);
    int width = whole ? w.totalWidth() : w.tileWidth;
    int height = whole ? w.totalHeight() : w.tileHeight;
    (void)renderer.value()->render(f, width, height);
    return writeImage(renderer.value()->readback(), request.output);
}

} // namespace speculum::node

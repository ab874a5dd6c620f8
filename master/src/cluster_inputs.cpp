#include "cluster_inputs.h"

#include "speculum/protocol/auth.h"
#include "speculum/protocol/scene_bundle.h"

#include <spdlog/spdlog.h>

namespace speculum::master {

using namespace speculum::protocol;

Expected<ClusterInputs> loadClusterInputs(const std::filesystem::path& wallFile,
                                          const std::filesystem::path& sceneFile, int scaleDivisor,
                                          const display::RenderSettings& render) {
    auto wall = wallFile.empty() ? Expected<WallConfig>(defaultWall()) : loadWallConfig(wallFile);
    if (!wall) {
        return wall.error();
    }
    ClusterInputs in;
    in.render = render;
    in.wall = scaleDivisor > 1 ? wall->scaledDown(scaleDivisor) : *wall;
    auto secret = readSecretFile(in.wall.resolve(in.wall.cluster.secretFile));
    if (!secret) {
        return secret.error();
    }
    in.secret = std::move(secret.value());
    auto bundle = makeSceneBundle(sceneFile);
    if (!bundle) {
        return bundle.error();
    }
    auto scene = sceneFile.empty() ? Expected<Scene>(defaultScene()) : loadScene(sceneFile);
    if (!scene) {
        return scene.error();
    }
    in.scene = std::move(scene.value());
    in.bundle = encodeSceneBundle(bundle.value());
    in.sceneHash = sha256(in.bundle);
    spdlog::info("master: wall '{}' {}x{} tiles of {}x{} ({}x{}), scene '{}' ({} objects, "
                 "{} bytes, sha256 {})",
                 in.wall.name, in.wall.columns, in.wall.rows, in.wall.tileWidth, in.wall.tileHeight,
                 in.wall.totalWidth(), in.wall.totalHeight(), in.scene.name,
                 in.scene.objects.size(), in.bundle.size(), digestHex(in.sceneHash).substr(0, 12));
    return in;
}

} // namespace speculum::master

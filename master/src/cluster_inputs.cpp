#include "cluster_inputs.h"

#include "speculum/common/image.h"
#include "speculum/common/mesh.h"
#include "speculum/display/projector_calibration.h"
#include "speculum/protocol/auth.h"
#include "speculum/protocol/scene_bundle.h"

#include <spdlog/spdlog.h>

namespace speculum::master {

using namespace speculum::protocol;

Status validateNodeAssets(const Scene& scene, const WallConfig& wall,
                          const std::filesystem::path& wallDir) {
    // The same loaders, on the same files, in the same order as Renderer::create and
    // TileProjection::create on a node, and the same wording, so the master's refusal is the
    // message every node would have printed. All on the CPU: the master has no GL.
    if (scene.sky.type == SkyType::Probe) {
        if (auto probe = readImageRGBF(scene.sky.probe); !probe) {
            return makeError("Renderer::create: sky probe '" + scene.sky.probe.string() +
                             "': " + probe.error().message);
        }
    }
    for (const Material& m : scene.materials) {
        if (!m.texture.empty()) {
            if (auto image = readImageRGBA8(m.texture); !image) {
                return makeError("Renderer::create: texture of material '" + m.name + "' ('" +
                                 m.texture.string() + "'): " + image.error().message);
            }
        }
    }
    for (const SceneObject& obj : scene.objects) {
        if (obj.mesh.kind != MeshKind::File) {
            continue; // procedural: built from numbers the scene parser has checked
        }
        if (auto built = buildMesh(obj.mesh); !built) {
            return makeError("Renderer::create: object '" + obj.name +
                             "': " + built.error().message);
        }
    }
    for (const ProjectorConfig& p : wall.projectors) {
        // Tables, colour files and MPCDI regions, resampled for a --scale run as on the node.
        if (auto cal = display::loadProjectorCalibration(wall, p.id, wallDir); !cal) {
            return cal.error();
        }
    }
    return {};
}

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
    // A node started beside its wall file resolves the wall's warp paths against that folder
    // (speculum-node --wall), and without one against its working directory: as here.
    const std::filesystem::path wallDir =
        wallFile.empty() ? std::filesystem::path(".") : wallFile.parent_path();
    if (auto s = validateNodeAssets(in.scene, in.wall, wallDir); !s) {
        return s.error();
    }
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

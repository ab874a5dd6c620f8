#pragma once
// What a run or calibration session reads before any node may connect: the wall (scaled), the
// cluster secret, the scene and its bundle (the bytes the nodes get, and their hash).

#include "speculum/common/expected.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/display/render_settings.h"
#include "speculum/protocol/messages.h"

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace speculum::master {

struct ClusterInputs {
    WallConfig wall;
    Scene scene;
    std::string secret;
    std::vector<std::uint8_t> bundle; // encoded scene bundle, as uploaded
    protocol::Digest sceneHash{};     // SHA-256 of `bundle`: the nodes' cache key
    display::RenderSettings render;   // sent to every node in CONFIG
};

// `wallFile` / `sceneFile` empty: the built-in paper wall / default scene. Errors are those of
// the wall, secret, bundle or scene loader (each names its file and key).
Expected<ClusterInputs> loadClusterInputs(const std::filesystem::path& wallFile,
                                          const std::filesystem::path& sceneFile, int scaleDivisor,
                                          const display::RenderSettings& render);

} // namespace speculum::master

#pragma once
// A scene bundle: the scene's TOML text plus every file it references (meshes, textures,
// probe), so a node on another machine needs nothing but the master's bytes. Its SHA-256 is
// the content hash a node uses to skip an upload it already has cached.

#include "speculum/common/expected.h"
#include "speculum/common/scene.h"
#include "speculum/protocol/messages.h"

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

namespace speculum::protocol {

struct SceneBundle {
    std::string sceneToml;
    struct File {
        std::string raw; // the path as written in the scene file
        std::vector<std::uint8_t> bytes;
    };
    std::vector<File> files;
};

// Reads the scene file and the files it references. `sceneFile` empty = the built-in scene.
Expected<SceneBundle> makeSceneBundle(const std::filesystem::path& sceneFile);

std::vector<std::uint8_t> encodeSceneBundle(const SceneBundle& bundle);
// Untrusted bytes: every length is checked against what remains and against hard limits.
Expected<SceneBundle> decodeSceneBundle(std::span<const std::uint8_t> bytes);

// Writes the bundle's files under `dir` and parses the scene so that its paths point there.
Expected<Scene> unpackSceneBundle(const SceneBundle& bundle, const std::filesystem::path& dir);

std::string digestHex(const Digest& digest);

} // namespace speculum::protocol

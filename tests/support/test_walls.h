#pragma once
// The walls tests run on, built in one place so a test says which one it means: the paper's dome
// at a chosen scale, and a cluster folder (wall file + secret file) for tests that start real
// masters and nodes.

#include "speculum/common/wall.h"

#include <filesystem>
#include <string>

namespace speculum::test {

// deploy/config/paper-dome.toml: the shipped dome, equal to defaultWall().
std::filesystem::path paperDomeFile();

struct DomeWallOptions {
    // Every pixel size divided by this (WallConfig::scaledDown): 8 gives 128x96 projectors, a
    // fast CPU test; 1 the paper's 1024x768.
    int scaleDivisor = 8;
    // Read from paperDomeFile() instead of built in (defaultWall(), equal to it), for tests that
    // exercise the shipped file too; sourceFile is then set, so relative paths resolve beside it.
    bool fromShippedFile = false;
};

// The paper's 3x2 projectors (~10% overlap) front-projecting onto the hemispherical dome of
// radius 2 m, the viewer's eye 0.1 m above its centre.
WallConfig domeWall(const DomeWallOptions& options = {});

// A folder a cluster test's processes share: the wall file they all read and the secret file it
// names, the only files admission needs.
struct ClusterFolder {
    std::filesystem::path dir;        // outputDir(name)
    std::filesystem::path wallFile;   // dir/wall.toml
    std::filesystem::path secretFile; // dir/cluster.secret, named absolutely by the wall file
};

// Writes `secret` to the secret file and `wall`, its cluster.secretFile pointed there, to the
// wall file, replacing those two files only: the tests of one suite run as separate processes,
// possibly at once (ctest -j), and a suite that shares one folder must not lose another
// process's files. Contract: the files can be written.
ClusterFolder writeClusterFolder(const std::string& name, WallConfig wall,
                                 const std::string& secret = "speculum-test-secret-0123456789");

} // namespace speculum::test

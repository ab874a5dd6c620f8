#include "test_walls.h"

#include "speculum/common/check.h"
#include "test_support.h"

#include <fstream>

namespace speculum::test {

std::filesystem::path paperDomeFile() {
    return sourceDir() / "deploy" / "config" / "paper-dome.toml";
}

WallConfig domeWall(const DomeWallOptions& options) {
    WallConfig wall = defaultWall();
    if (options.fromShippedFile) {
        auto loaded = loadWallConfig(paperDomeFile());
        SPECULUM_CHECK(loaded.ok()) << loaded.error().message;
        wall = std::move(loaded).value();
    }
    return wall.scaledDown(options.scaleDivisor);
}

ClusterFolder writeClusterFolder(const std::string& name, WallConfig wall,
                                 const std::string& secret) {
    ClusterFolder folder;
    folder.dir = outputDir(name);
    folder.secretFile = folder.dir / "cluster.secret";
    folder.wallFile = folder.dir / "wall.toml";
    {
        std::ofstream out(folder.secretFile);
        out << secret << "\n";
        SPECULUM_CHECK(out.good()) << "writeClusterFolder: cannot write " << folder.secretFile;
    }
    wall.cluster.secretFile = folder.secretFile;
    std::ofstream out(folder.wallFile);
    out << wallConfigToToml(wall);
    SPECULUM_CHECK(out.good()) << "writeClusterFolder: cannot write " << folder.wallFile;
    return folder;
}

} // namespace speculum::test

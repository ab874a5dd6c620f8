// `cmake --install` into a fresh prefix outside the source tree: the programs, the launcher,
// configs, scenes and unit templates land where the README says, and the installed node renders
// from the prefix alone (its source tree, build tree included, hidden behind an empty tmpfs in a
// private mount namespace when we are root) the same pixels as the build tree's node.
#include "speculum/common/image.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <iostream>
#include <unistd.h>

using namespace speculum;
using namespace std::chrono_literals;
namespace fs = std::filesystem;

namespace {

// Runs `command` with /bin/sh, output into `log`; its exit status.
int shell(const std::string& command, const fs::path& log, std::chrono::seconds timeout = 120s) {
    pid_t pid = test::spawn({"/bin/sh", "-c", command}, log);
    return pid > 0 ? test::waitFor(pid, timeout) : -1;
}

std::string quoted(const fs::path& p) {
    return "'" + p.string() + "'";
}

class InstallGLTest : public ::testing::Test {
protected:
    void SetUp() override {
        mPrefix = fs::temp_directory_path() / ("speculum-install-" + std::to_string(getpid()));
        fs::remove_all(mPrefix);
        const int rc = shell(std::string(SPECULUM_CMAKE_COMMAND) + " --install " +
                                 quoted(SPECULUM_BINARY_DIR) + " --prefix " + quoted(mPrefix),
                             mDir / "install.log");
        ASSERT_EQ(rc, 0) << test::slurp(mDir / "install.log");
    }
    void TearDown() override { fs::remove_all(mPrefix); }

    fs::path mDir = test::outputDir("InstallGLTest");
    fs::path mPrefix;
};

} // namespace

TEST_F(InstallGLTest, InstalledNodeRendersFromThePrefixAlone) {
    for (const char* file :
         {"bin/speculum-master", "bin/speculum-node", "bin/speculum-calibrate",
          "bin/speculum-eye-view", "bin/speculum-wall", "share/speculum/config/paper-dome.toml",
          "share/speculum/config/paper-wall.toml", "share/speculum/scenes/assets.toml",
          "share/speculum/inventory/paper-dome.toml", "share/speculum/netns-cluster.sh",
          "share/speculum/lib/cluster.sh", "lib/systemd/user/speculum-node@.service",
          "lib/systemd/user/speculum-master.service", "share/doc/speculum/README.md",
          "lib/udev/rules.d/70-speculum-warp-board.rules"}) {
        EXPECT_TRUE(fs::exists(mPrefix / file)) << file << " not installed";
    }
    for (const char* exe : {"bin/speculum-master", "bin/speculum-node", "bin/speculum-wall"}) {
        EXPECT_EQ(access((mPrefix / exe).c_str(), X_OK), 0) << exe << " is not executable";
    }
    // The unit templates name the installed program, not the build tree's.
    const std::string unit = test::slurp(mPrefix / "lib/systemd/user/speculum-node@.service");
    EXPECT_NE(unit.find("ExecStart=" + (mPrefix / "bin/speculum-node").string() + " --id %i"),
              std::string::npos)
        << unit;

    // Same version as the build tree's node: what speculum-wall check compares.
    ASSERT_EQ(shell(quoted(mPrefix / "bin/speculum-node") + " --version", mDir / "v-installed.log"),
              0);
    ASSERT_EQ(shell(std::string(SPECULUM_NODE_EXE) + " --version", mDir / "v-build.log"), 0);
    EXPECT_EQ(test::slurp(mDir / "v-installed.log"), test::slurp(mDir / "v-build.log"));
    EXPECT_EQ(test::slurp(mDir / "v-installed.log").rfind("speculum-node ", 0), 0u);
    ASSERT_EQ(shell(quoted(mPrefix / "bin/speculum-wall") + " --help", mDir / "wall-help.log"), 0)
        << test::slurp(mDir / "wall-help.log");
    EXPECT_NE(test::slurp(mDir / "wall-help.log").find("usage: speculum-wall"), std::string::npos);

    const fs::path wallInPrefix = mPrefix / "share/speculum/config/paper-wall.toml";
    const fs::path work = mPrefix / "work";
    fs::create_directories(work);
    const std::string render = "cd " + quoted(work) + " && exec " +
                               quoted(mPrefix / "bin/speculum-node") +
                               " --render-reference --wall " + quoted(wallInPrefix) +
                               " --scale 8 --frame 3 --out " + quoted(work / "installed.png");
    // Root: a private mount namespace with an empty tmpfs over the source tree (the build tree
    // is inside it), so nothing there can be found; otherwise only another working directory.
    bool hidden = false;
    if (geteuid() == 0 && shell("command -v unshare", mDir / "unshare.log") == 0) {
        const std::string isolated = "unshare --mount --propagation private /bin/sh -c \"mount -t "
                                     "tmpfs none " +
                                     quoted(SPECULUM_SOURCE_DIR) + " && test ! -e " +
                                     quoted(fs::path(SPECULUM_SOURCE_DIR) / "CMakeLists.txt") +
                                     " && " + render + "\"";
        hidden = shell(isolated, mDir / "installed.log") == 0;
        if (!hidden) {
            std::cout << "private mount namespace refused, rendering without hiding the tree:\n"
                      << test::slurp(mDir / "installed.log");
        }
    }
    if (!hidden) {
        ASSERT_EQ(shell(render, mDir / "installed.log"), 0) << test::slurp(mDir / "installed.log");
    }
    std::cout << "installed node rendered with the source tree "
              << (hidden ? "hidden (empty tmpfs over it)" : "present, from another cwd") << "\n";

    ASSERT_EQ(shell(std::string(SPECULUM_NODE_EXE) + " --render-reference --wall " +
                        quoted(fs::path(SPECULUM_SOURCE_DIR) / "deploy/config/paper-wall.toml") +
                        " --scale 8 --frame 3 --out " + quoted(mDir / "build-tree.png"),
                    mDir / "build-tree.log"),
              0)
        << test::slurp(mDir / "build-tree.log");
    auto installed = readImageRGBA8(work / "installed.png");
    ASSERT_TRUE(installed) << installed.error().message;
    auto built = readImageRGBA8(mDir / "build-tree.png");
    ASSERT_TRUE(built) << built.error().message;
    EXPECT_GT(nonUniformFraction(*installed), 0.3) << "the installed node's image is nearly blank";
    // Same binary code, same shaders compiled in, same driver: bit-identical.
    auto match = test::imagesMatch(*installed, *built, {0, 0, 0.0}, "installed-vs-build-tree");
    EXPECT_TRUE(match);
    std::cout << match.message() << "\n";
}

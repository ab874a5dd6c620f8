#pragma once
// Shared helpers for tests: where the repo and shared assets are, golden-image checks that
// write actual/expected/diff images on failure, and child processes for the tests that run the
// real executables (SPECULUM_NODE_EXE and friends).

#include "speculum/common/image.h"

#include <gtest/gtest.h>

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

// An error message (or any text) that must name `needle`; on failure the whole text is shown.
#define EXPECT_ERROR_HAS(text, needle)                                                             \
    EXPECT_NE(std::string(text).find(needle), std::string::npos) << "error was: " << (text)

namespace speculum::test {

std::filesystem::path sourceDir();
// ../shared/assets beside the repo, or $SPECULUM_ASSETS; empty when absent (tests then skip).
std::filesystem::path sharedAssets();
// Per-test output folder under the build tree (created).
std::filesystem::path outputDir(const std::string& testName);
// outputDir(prefix + "-" + the running test's name): a folder no other test case writes, for a
// case's files when ctest runs the cases of one program side by side (one process each).
std::filesystem::path caseOutputDir(const std::string& prefix);

// Compares and, if `ok` is false for the given limits, writes <name>-actual.png,
// <name>-expected.png and <name>-diff.png into outputDir and returns a description.
struct GoldenLimits {
    int pixelThreshold = 0;      // channel difference that counts a pixel as different
    long maxDifferentPixels = 0; // how many such pixels are tolerated
    double maxMeanAbsDiff = 0.0; // mean channel difference tolerated
};
::testing::AssertionResult imagesMatch(const ImageRGBA8& actual, const ImageRGBA8& expected,
                                       const GoldenLimits& limits, const std::string& name);

// Child processes. Whoever starts one owns its pid and must waitFor it (no orphans).

// Starts args[0] with `args`, stdout and stderr into `log` (truncated), with this process's
// environment plus `extraEnv` ("NAME=value"). Returns the pid, or -1 when it cannot start.
pid_t spawn(const std::vector<std::string>& args, const std::filesystem::path& log,
            const std::vector<std::string>& extraEnv = {});
// Exit status (128 + signal when a signal ended it), or -1 after SIGKILL when it ran past
// `timeout`.
int waitFor(pid_t pid, std::chrono::seconds timeout);
// The whole file; empty when it cannot be read.
std::string slurp(const std::filesystem::path& p);
// The port a process wrote into `portFile` (its --port-file), polled every 20 ms; 0 when none
// came within `timeout`.
int waitForPortFile(const std::filesystem::path& portFile, std::chrono::milliseconds timeout);

// dir/port, where spawnListening's process writes the port it listens on.
std::filesystem::path portFile(const std::filesystem::path& dir);
// A master or speculum-calibrate listening on an ephemeral port: spawn(args + --port 0
// --port-file portFile(dir)), the port file of an earlier run removed first so waitForPortFile
// cannot read a stale port.
pid_t spawnListening(std::vector<std::string> args, const std::filesystem::path& dir,
                     const std::filesystem::path& log);

// dir/node<id>.log, where startNodes sends node `id`'s output.
std::filesystem::path nodeLog(const std::filesystem::path& dir, int id);
// speculum-node 0..count-1 of `wallFile` joining the master at 127.0.0.1:`port`, each with one
// llvmpipe thread (LP_NUM_THREADS=1: six of them share the machine) and its log at
// nodeLog(dir, id). A node that cannot start has pid -1.
std::vector<pid_t> startNodes(const std::filesystem::path& wallFile, int port,
                              const std::filesystem::path& dir, int count = 6);
// Every node exits 0 within `timeout` (they do by themselves after the master's BYE); a failure
// names the node and shows its log.
void expectNodesExitZero(const std::vector<pid_t>& nodes, const std::filesystem::path& dir,
                         std::chrono::seconds timeout);
// Polls `file` (a log another process writes) until it contains `text` (true) or `timeout`
// passes (false).
bool waitForText(const std::filesystem::path& file, const std::string& text,
                 std::chrono::milliseconds timeout);

} // namespace speculum::test

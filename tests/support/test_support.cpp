#include "test_support.h"

#include <gtest/gtest.h>

#include <csignal>
#include <cstdlib>
#include <fcntl.h>
#include <fstream>
#include <iterator>
#include <spawn.h>
#include <sstream>
#include <sys/wait.h>
#include <thread>

extern char** environ;

namespace speculum::test {

std::filesystem::path sourceDir() {
    return SPECULUM_SOURCE_DIR;
}

std::filesystem::path sharedAssets() {
    if (const char* env = std::getenv("SPECULUM_ASSETS"); env && *env) {
        return std::filesystem::exists(env) ? std::filesystem::path(env) : std::filesystem::path();
    }
    auto p = sourceDir().parent_path() / "shared" / "assets";
    return std::filesystem::exists(p) ? p : std::filesystem::path();
}

std::filesystem::path outputDir(const std::string& testName) {
    auto p = std::filesystem::path(SPECULUM_BINARY_DIR) / "test-output" / testName;
    std::filesystem::create_directories(p);
    return p;
}

std::filesystem::path caseOutputDir(const std::string& prefix) {
    const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
    return outputDir(info ? prefix + "-" + info->name() : prefix);
}

::testing::AssertionResult imagesMatch(const ImageRGBA8& actual, const ImageRGBA8& expected,
                                       const GoldenLimits& limits, const std::string& name) {
    if (actual.width != expected.width || actual.height != expected.height) {
        return ::testing::AssertionFailure()
               << name << ": size " << actual.width << "x" << actual.height << " vs expected "
               << expected.width << "x" << expected.height;
    }
    ImageDiff d = compareImages(actual, expected, limits.pixelThreshold);
    std::ostringstream msg;
    msg << name << ": " << d.pixelsOverThreshold << " pixels differ by more than "
        << limits.pixelThreshold << " (allowed " << limits.maxDifferentPixels << "), mean abs diff "
        << d.meanAbsDiff << " (allowed " << limits.maxMeanAbsDiff << "), max channel diff "
        << d.maxChannelDiff;
    bool ok = d.pixelsOverThreshold <= limits.maxDifferentPixels &&
              d.meanAbsDiff <= limits.maxMeanAbsDiff;
    if (ok) {
        return ::testing::AssertionSuccess() << msg.str();
    }
    auto dir = outputDir("golden");
    (void)writeImage(actual, dir / (name + "-actual.png"));
    (void)writeImage(expected, dir / (name + "-expected.png"));
    (void)writeImage(d.diffImage, dir / (name + "-diff.png"));
    msg << "; images written to " << dir.string();
    return ::testing::AssertionFailure() << msg.str();
}

pid_t spawn(const std::vector<std::string>& args, const std::filesystem::path& log,
            const std::vector<std::string>& extraEnv) {
    std::vector<char*> argv;
    for (const auto& a : args) {
        argv.push_back(const_cast<char*>(a.c_str()));
    }
    argv.push_back(nullptr);
    std::vector<std::string> envStrings;
    for (char** e = environ; *e; ++e) {
        envStrings.emplace_back(*e);
    }
    envStrings.insert(envStrings.end(), extraEnv.begin(), extraEnv.end());
    std::vector<char*> envp;
    for (auto& e : envStrings) {
        envp.push_back(e.data());
    }
    envp.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    pid_t pid = -1;
    int rc = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), envp.data());
    posix_spawn_file_actions_destroy(&actions);
    return rc == 0 ? pid : -1;
}

int waitFor(pid_t pid, std::chrono::seconds timeout) {
    auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
        int status = 0;
        if (waitpid(pid, &status, WNOHANG) == pid) {
            return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        }
        if (std::chrono::steady_clock::now() > deadline) {
            kill(pid, SIGKILL);
            waitpid(pid, &status, 0);
            return -1;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
}

std::string slurp(const std::filesystem::path& p) {
    std::ifstream in(p);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

int waitForPortFile(const std::filesystem::path& portFile, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
        int port = 0;
        std::ifstream in(portFile);
        in >> port;
        if (port > 0) {
            return port;
        }
        if (std::chrono::steady_clock::now() > deadline) {
            return 0;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
}

std::filesystem::path portFile(const std::filesystem::path& dir) {
    return dir / "port";
}

pid_t spawnListening(std::vector<std::string> args, const std::filesystem::path& dir,
                     const std::filesystem::path& log) {
    const auto port = portFile(dir);
    std::filesystem::remove(port);
    for (const char* a : {"--port", "0", "--port-file"}) {
        args.emplace_back(a);
    }
    args.push_back(port.string());
    return spawn(args, log);
}

std::filesystem::path nodeLog(const std::filesystem::path& dir, int id) {
    return dir / ("node" + std::to_string(id) + ".log");
}

std::vector<pid_t> startNodes(const std::filesystem::path& wallFile, int port,
                              const std::filesystem::path& dir, int count) {
    std::vector<pid_t> nodes;
    for (int id = 0; id < count; ++id) {
        nodes.push_back(spawn({SPECULUM_NODE_EXE, "--id", std::to_string(id), "--wall",
                               wallFile.string(), "--master", "127.0.0.1:" + std::to_string(port)},
                              nodeLog(dir, id), {"LP_NUM_THREADS=1"}));
    }
    return nodes;
}

void expectNodesExitZero(const std::vector<pid_t>& nodes, const std::filesystem::path& dir,
                         std::chrono::seconds timeout) {
    for (size_t id = 0; id < nodes.size(); ++id) {
        EXPECT_EQ(waitFor(nodes[id], timeout), 0) << "node " << id << ":\n"
                                                  << slurp(nodeLog(dir, static_cast<int>(id)));
    }
}

bool waitForText(const std::filesystem::path& file, const std::string& text,
                 std::chrono::milliseconds timeout) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
        if (slurp(file).find(text) != std::string::npos) {
            return true;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
}

} // namespace speculum::test

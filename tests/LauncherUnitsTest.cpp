// The systemd user units speculum-wall generates from an inventory, and the unit templates
// cmake --install ships, are what systemd itself accepts: `systemd-analyze --user verify` on
// each (syntax, every key known, ExecStart executable) reports nothing. Skipped with the reason
// where systemd-analyze is not installed; needs no running systemd.
#include "test_support.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <stdlib.h>
#include <string>
#include <vector>

namespace speculum {
namespace {

namespace fs = std::filesystem;

const fs::path kLauncher = test::sourceDir() / "deploy" / "speculum-wall";
const fs::path kAnalyze = "/usr/bin/systemd-analyze";

struct ToolRun {
    int exitCode = -1;
    std::string output;
};

ToolRun run(const std::vector<std::string>& argv, const fs::path& log,
            const std::vector<std::string>& env = {}) {
    pid_t pid = test::spawn(argv, log, env);
    ToolRun r;
    r.exitCode = pid > 0 ? test::waitFor(pid, std::chrono::seconds(60)) : -1;
    r.output = test::slurp(log);
    return r;
}

class LauncherUnitsTest : public ::testing::Test {
protected:
    void SetUp() override {
        if (!fs::exists(kAnalyze)) {
            GTEST_SKIP() << "systemd-analyze not installed (package systemd)";
        }
        fs::remove_all(mDir);
        fs::create_directories(mDir);
        // systemd-analyze --user wants a runtime directory: a private one (mkdtemp: mode 0700),
        // with a short path, as the host's own user units put sockets in it.
        std::string runtime = "/tmp/speculum-rt-XXXXXX";
        ASSERT_NE(mkdtemp(runtime.data()), nullptr);
        mRuntime = runtime;
        fs::create_directories(mPrefix / "bin");
        fs::create_symlink(SPECULUM_NODE_EXE, mPrefix / "bin" / "speculum-node");
        fs::create_symlink(SPECULUM_MASTER_EXE, mPrefix / "bin" / "speculum-master");
    }

    void TearDown() override {
        if (!mRuntime.empty()) {
            fs::remove_all(mRuntime);
        }
    }

    // systemd-analyze prints nothing about a unit it accepts. It also loads the host's own user
    // units (a gpg-agent socket, say) and may complain about those: only lines naming this unit
    // are findings.
    void expectVerified(const fs::path& unit) {
        ToolRun v = run({kAnalyze.string(), "--user", "verify", unit.string()},
                        mDir / (unit.filename().string() + ".verify.log"),
                        {"XDG_RUNTIME_DIR=" + mRuntime.string()});
        std::string findings;
        std::istringstream lines(v.output);
        for (std::string line; std::getline(lines, line);) {
            if (line.find(unit.filename().string()) != std::string::npos) {
                findings += line + "\n";
            }
        }
        EXPECT_EQ(findings, "") << unit << ":\n" << v.output;
        // A failure without a word would be systemd-analyze not running at all.
        EXPECT_TRUE(v.exitCode == 0 || !v.output.empty()) << unit << ": exit " << v.exitCode;
    }

    // One folder per test: ctest runs the two at once, and SetUp empties its folder.
    fs::path mDir = test::outputDir("LauncherUnitsTest") /
                    ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::path mPrefix = mDir / "prefix";
    fs::path mRuntime;
};

TEST_F(LauncherUnitsTest, GeneratedNodeUnitsVerify) {
    if (std::system("python3 -c 'import tomllib' >/dev/null 2>&1") != 0) {
        GTEST_SKIP() << "python3 >= 3.11 (tomllib) not found";
    }
    const fs::path wall = test::sourceDir() / "deploy" / "config" / "paper-dome.toml";
    std::ofstream(mDir / "inventory.toml")
        << "[inventory]\nname = \"units-test\"\nwall = \"" << wall.string()
        << "\"\n[master]\naddress = \"10.0.0.1\"\n[defaults]\nprefix = \"" << mPrefix.string()
        << "\"\nlaunch = \"systemd\"\nenv = { SPDLOG_LEVEL = \"info\" }\n"
        << "[[host]]\nname = \"left\"\naddress = \"10.0.0.11\"\n"
        << "[[host]]\nname = \"right\"\naddress = \"10.0.0.12\"\n";
    for (int id = 0; id < 6; ++id) {
        std::ofstream(mDir / "inventory.toml", std::ios::app)
            << "[[node]]\nid = " << id << "\nhost = \"" << (id < 3 ? "left" : "right") << "\"\n"
            << (id == 0 ? "display = \":0\"\nmonitor = 1\ncache_dir = \"/var/tmp/speculum\"\n"
                        : "");
    }
    ToolRun units = run({kLauncher.string(), (mDir / "inventory.toml").string(), "units", "--out",
                         (mDir / "units").string()},
                        mDir / "units.log");
    ASSERT_EQ(units.exitCode, 0) << units.output;
    int verified = 0;
    for (const auto& host : {"left", "right"}) {
        for (const auto& e : fs::directory_iterator(mDir / "units" / host)) {
            expectVerified(e.path());
            ++verified;
        }
    }
    EXPECT_EQ(verified, 6);
}

TEST_F(LauncherUnitsTest, InstalledUnitTemplatesVerify) {
    // What cmake --install makes of the templates: @CMAKE_INSTALL_FULL_BINDIR@ is the only
    // substitution (deploy/CMakeLists.txt, configure_file @ONLY).
    for (const std::string name : {"speculum-node@.service", "speculum-master.service"}) {
        std::string text = test::slurp(test::sourceDir() / "deploy" / "systemd" / (name + ".in"));
        ASSERT_FALSE(text.empty()) << name;
        const std::string var = "@CMAKE_INSTALL_FULL_BINDIR@";
        for (auto at = text.find(var); at != std::string::npos; at = text.find(var, at)) {
            text.replace(at, var.size(), (mPrefix / "bin").string());
        }
        // No other @VAR@ (an @ followed by capitals and another @; "node@%i" is systemd's).
        for (auto at = text.find('@'); at != std::string::npos; at = text.find('@', at + 1)) {
            const auto end = text.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZ_", at + 1);
            EXPECT_FALSE(end != std::string::npos && end > at + 1 && text[end] == '@')
                << name << " has another @VAR@ at " << at;
        }
        // A template is verified as one of its instances.
        const std::string instance =
            name == "speculum-node@.service" ? "speculum-node@3.service" : name;
        std::ofstream(mDir / instance) << text;
        expectVerified(mDir / instance);
    }
}

} // namespace
} // namespace speculum

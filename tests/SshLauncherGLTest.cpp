// speculum-wall's ssh path against a real ssh server: a private sshd on a loopback port (its own
// host key, one authorised client key, nothing else accepted) stands for six projector PCs. The
// launcher must check every host over ssh, start the six nodes there as detached processes with
// pid files, run the show to its end, and leave no node process behind after `stop`. Needs root
// (sshd drops privileges per session and logs in as this user) and /usr/sbin/sshd; skipped with
// the reason otherwise.
#include "speculum/common/image.h"
#include "speculum/common/wall.h"
#include "test_support.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <csignal>
#include <fstream>
#include <iostream>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

using namespace speculum;
using namespace std::chrono_literals;
namespace fs = std::filesystem;

namespace {

const fs::path kLauncher = test::sourceDir() / "deploy" / "speculum-wall";
const fs::path kSshd = "/usr/sbin/sshd";

int shell(const std::string& command, const fs::path& log, std::chrono::seconds timeout = 60s) {
    pid_t pid = test::spawn({"/bin/sh", "-c", command}, log);
    return pid > 0 ? test::waitFor(pid, timeout) : -1;
}

class SshLauncherGLTest : public ::testing::Test {
protected:
    void SetUp() override {
        if (geteuid() != 0) {
            GTEST_SKIP()
                << "needs root: sshd must switch to the logged-in user (run ctest as root)";
        }
        if (!fs::exists(kSshd) || shell("command -v ssh ssh-keygen", mDir / "probe.log") != 0) {
            GTEST_SKIP() << "needs openssh-server and openssh-client (deploy/install-deps.sh)";
        }
        fs::remove_all(mDir / "ssh");
        fs::create_directories(mDir / "ssh");
        const fs::path ssh = mDir / "ssh";
        ASSERT_EQ(shell("ssh-keygen -q -t ed25519 -N '' -f " + (ssh / "host_key").string() +
                            " && ssh-keygen -q -t ed25519 -N '' -f " +
                            (ssh / "client_key").string() + " && cp " +
                            (ssh / "client_key.pub").string() + " " +
                            (ssh / "authorized_keys").string() + " && mkdir -p /run/sshd",
                        mDir / "keygen.log"),
                  0)
            << test::slurp(mDir / "keygen.log");
        // A port of this process's own: other test runs may hold one at the same time.
        mPort = 20000 + getpid() % 20000;
        std::ofstream(ssh / "sshd_config")
            << "Port " << mPort << "\nListenAddress 127.0.0.1\nHostKey "
            << (ssh / "host_key").string() << "\nAuthorizedKeysFile "
            << (ssh / "authorized_keys").string()
            << "\nPasswordAuthentication no\nKbdInteractiveAuthentication no\n"
               "PermitRootLogin prohibit-password\nStrictModes no\nUsePAM no\nPidFile "
            << (ssh / "sshd.pid").string() << "\n";
        // -D: stays in the foreground as our child, so TearDown can stop it whatever happened.
        mSshd = test::spawn({kSshd.string(), "-D", "-e", "-f", (ssh / "sshd_config").string()},
                            mDir / "sshd.log");
        ASSERT_GT(mSshd, 0);
        // Up when a login works: the launcher's own first ssh must not race the listen.
        bool up = false;
        for (int i = 0; i < 50 && !up; ++i) {
            up = shell(sshCommand() + " 127.0.0.1 true", mDir / "ssh-probe.log", 10s) == 0;
            if (!up) {
                std::this_thread::sleep_for(100ms);
            }
        }
        ASSERT_TRUE(up) << "sshd did not accept the test key:\n"
                        << test::slurp(mDir / "sshd.log") << test::slurp(mDir / "ssh-probe.log");
        mArmed = true;
    }
    void TearDown() override {
        if (!mArmed) {
            return;
        }
        (void)shell(kLauncher.string() + " --state-dir " + (mDir / "state").string() + " " +
                        mInventory.string() + " stop",
                    mDir / "stop.log", 120s);
        ::kill(mSshd, SIGTERM);
        (void)test::waitFor(mSshd, 10s);
    }

    std::vector<std::string> sshOptions() const {
        return {"-p", std::to_string(mPort),
                "-i", (mDir / "ssh" / "client_key").string(),
                "-o", "BatchMode=yes",
                "-o", "StrictHostKeyChecking=no",
                "-o", "UserKnownHostsFile=/dev/null",
                "-o", "LogLevel=ERROR",
                "-o", "ConnectTimeout=10"};
    }
    std::string sshCommand() const {
        std::string c = "ssh";
        for (const auto& o : sshOptions()) {
            c += " '" + o + "'";
        }
        return c;
    }

    fs::path mDir = test::outputDir("SshLauncherGLTest");
    fs::path mInventory = mDir / "inventory.toml";
    int mPort = 0;
    pid_t mSshd = -1;
    bool mArmed = false;
};

// The nodes' pid files (the launcher keeps them on each host under the inventory's name) name
// processes that still run speculum-node.
int runningNodes(const std::string& inventoryName) {
    int running = 0;
    const char* home = getenv("HOME");
    const fs::path state =
        fs::path(home ? home : "/root") / ".local" / "state" / "speculum" / inventoryName;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(state, ec)) {
        if (e.path().extension() != ".pid") {
            continue;
        }
        std::ifstream in(e.path());
        pid_t pid = 0;
        if (in >> pid && pid > 0 &&
            test::slurp("/proc/" + std::to_string(pid) + "/cmdline").find("speculum-node") !=
                std::string::npos) {
            ++running;
        }
    }
    return running;
}

} // namespace

TEST_F(SshLauncherGLTest, SixNodesStartedOverSshRenderTheWallAndStopCleanly) {
    WallConfig wall = planarWall();
    wall.cluster.joinTimeoutMs = 60000;
    const auto [dir, wallFile, secretFile] = test::writeClusterFolder("SshLauncherGLTest", wall);
    fs::permissions(secretFile, fs::perms::owner_read | fs::perms::owner_write);
    fs::remove_all(dir / "out");

    const fs::path prefix = dir / "prefix";
    fs::remove_all(prefix);
    fs::create_directories(prefix / "bin");
    fs::create_symlink(SPECULUM_MASTER_EXE, prefix / "bin" / "speculum-master");
    fs::create_symlink(SPECULUM_NODE_EXE, prefix / "bin" / "speculum-node");

    const std::string name = "ssh-test-" + std::to_string(getpid());
    std::ofstream inv(mInventory);
    inv << "[inventory]\nname = \"" << name << "\"\nwall = \"" << wallFile.string() << "\"\n"
        << "[master]\naddress = \"127.0.0.1\"\nport = 0\nprefix = \"" << prefix.string()
        << "\"\nargs = [\"--frames\", \"100\", \"--scale\", \"4\", \"--fps\", \"10\", \"--time\", "
           "\"live\"]\nout = \""
        << (dir / "out").string() << "\"\n[defaults]\nprefix = \"" << prefix.string()
        << "\"\nlaunch = \"process\"\nenv = { LP_NUM_THREADS = \"1\" }\nssh_options = [";
    const auto opts = sshOptions();
    for (std::size_t i = 0; i < opts.size(); ++i) {
        inv << (i ? ", " : "") << "\"" << opts[i] << "\"";
    }
    inv << "]\n";
    for (int id = 0; id < 6; ++id) {
        inv << "[[host]]\nname = \"pc" << id << "\"\naddress = \"127.0.0.1\"\n[[node]]\nid = " << id
            << "\nhost = \"pc" << id << "\"\n";
    }
    inv.close();
    const std::string wallCmd = kLauncher.string() + " --state-dir " + (mDir / "state").string() +
                                " " + mInventory.string();

    // check: every host answers over ssh with the same version and the same wall and secret.
    ASSERT_EQ(shell(wallCmd + " check", mDir / "check.log"), 0) << test::slurp(mDir / "check.log");
    const std::string check = test::slurp(mDir / "check.log");
    for (int id = 0; id < 6; ++id) {
        EXPECT_NE(check.find("pc" + std::to_string(id) + ": ok"), std::string::npos) << check;
    }

    // start without --wait returns once everything is launched; while the show (100 frames at
    // 10 fps of the clock) runs, status sees the six nodes running under their pid files.
    ASSERT_EQ(shell(wallCmd + " start", mDir / "start.log", 180s), 0)
        << test::slurp(mDir / "start.log");
    const fs::path masterLogFile = mDir / "state" / "master.log";
    ASSERT_TRUE(test::waitForText(masterLogFile, "all 6 nodes ready", 120s))
        << test::slurp(masterLogFile);
    EXPECT_EQ(shell(wallCmd + " status", mDir / "status.log"), 0)
        << test::slurp(mDir / "status.log");
    const std::string status = test::slurp(mDir / "status.log");
    EXPECT_NE(status.find("master: running"), std::string::npos) << status;
    for (int id = 0; id < 6; ++id) {
        EXPECT_NE(status.find("node " + std::to_string(id) + ": running"), std::string::npos)
            << status;
    }
    EXPECT_EQ(runningNodes(name), 6) << status;

    // The show ends by itself (the master says BYE and writes its outputs); stop then finds
    // nothing left to stop and removes the pid files, and no node runs on any host.
    ASSERT_TRUE(test::waitForText(masterLogFile, "master: wrote", 120s))
        << test::slurp(masterLogFile);
    ASSERT_EQ(shell(wallCmd + " stop", mDir / "stop.log", 120s), 0)
        << test::slurp(mDir / "stop.log");
    for (int i = 0; i < 100 && runningNodes(name) > 0; ++i) {
        std::this_thread::sleep_for(100ms);
    }
    EXPECT_EQ(runningNodes(name), 0) << test::slurp(mDir / "stop.log");
    const std::string masterLog = test::slurp(masterLogFile);
    for (int id = 0; id < 6; ++id) {
        EXPECT_NE(masterLog.find("node " + std::to_string(id) + " authenticated from 127.0.0.1"),
                  std::string::npos)
            << masterLog;
    }
    auto stitched = readImageRGBA8(dir / "out" / "wall.png");
    ASSERT_TRUE(stitched) << stitched.error().message << "\n" << masterLog;
    EXPECT_GT(nonUniformFraction(*stitched), 0.3) << "the wall image is nearly blank";
}

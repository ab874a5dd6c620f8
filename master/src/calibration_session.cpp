// CalibrationSession: the run's admission (Cluster), then pattern rounds (PatternRounds) instead
// of frames.
#include "speculum/master/calibration_session.h"

#include "cluster.h"
#include "cluster_inputs.h"
#include "pattern_rounds.h"
#include "stop_flag.h"

#include "speculum/protocol/wire.h"

#include <optional>
#include <thread>

namespace speculum::master {

using namespace speculum::protocol;

struct CalibrationSession::Impl {
    CalibrationSessionOptions options;
    ClusterInputs inputs; // the cluster keeps a reference: declared before it
    std::unique_ptr<Cluster> cluster;
    std::unique_ptr<PatternRounds> rounds;
    std::vector<std::optional<PatternMsg>> showing; // per node; nullopt = not known
    std::uint64_t sequence = 0;
};

CalibrationSession::CalibrationSession() : mImpl(std::make_unique<Impl>()) {}

CalibrationSession::~CalibrationSession() {
    close("calibration session closed");
}

Expected<std::unique_ptr<CalibrationSession>>
CalibrationSession::open(const CalibrationSessionOptions& options, ExitCode* failure) {
    if (failure) {
        *failure = ExitCode::BadInput;
    }
    auto fail = [&](ExitCode kind, const std::string& why) {
        if (failure) {
            *failure = kind;
        }
        return makeError("CalibrationSession::open: " + why);
    };
    if (options.wallFile.empty()) {
        return fail(ExitCode::BadInput, "no wall file given (the nodes' wall config)");
    }
    if (options.settle.count() < 0) {
        return fail(ExitCode::BadInput,
                    "settle delay " + std::to_string(options.settle.count()) + " ms is negative");
    }
    clearStopRequest();
    std::unique_ptr<CalibrationSession> session(new CalibrationSession());
    Impl& d = *session->mImpl;
    d.options = options;
    // The nodes need a scene to join, though they never render it here: the built-in one.
    auto inputs = loadClusterInputs(options.wallFile, {}, options.scaleDivisor, {});
    if (!inputs) {
        return fail(stopRequested() ? ExitCode::Stopped : ExitCode::BadInput,
                    inputs.error().message);
    }
    d.inputs = std::move(inputs.value());
    d.cluster = std::make_unique<Cluster>(d.inputs);
    if (auto s = d.cluster->join(options.portOverride, options.portFile); !s) {
        d.cluster->shutdown("join failed");
        return fail(stopRequested() ? ExitCode::Stopped : ExitCode::NodesDidNotJoin,
                    s.error().message);
    }
    d.rounds = std::make_unique<PatternRounds>(*d.cluster);
    d.showing.assign(static_cast<size_t>(d.inputs.wall.nodeCount()), std::nullopt);
    return session;
}

const WallConfig& CalibrationSession::wall() const {
    return mImpl->cluster->wall();
}

int CalibrationSession::port() const {
    return mImpl->cluster->port();
}

Expected<CalibrationSession::Shown> CalibrationSession::showPattern(int node, PatternMsg pattern) {
    Impl& d = *mImpl;
    const int n = d.cluster->wall().nodeCount();
    if (node < 0 || node >= n) {
        return makeError("CalibrationSession::showPattern: node " + std::to_string(node) +
                         " outside 0.." + std::to_string(n - 1));
    }
    pattern.sequence = ++d.sequence;
    pattern.readback = d.options.readback;
    if (auto s = validateMessage(pattern); !s) {
        return makeError("CalibrationSession::showPattern: node " + std::to_string(node) + ": " +
                         s.error().message);
    }
    // Black to every other node, unless it is known to show black already.
    std::vector<std::optional<PatternMsg>> perNode(static_cast<size_t>(n));
    perNode[static_cast<size_t>(node)] = pattern;
    for (int id = 0; id < n; ++id) {
        const auto& now = d.showing[static_cast<size_t>(id)];
        if (id != node && (!now || now->spec.kind != display::PatternKind::Black)) {
            PatternMsg black = pattern;
            black.spec = display::PatternSpec{}; // black
            perNode[static_cast<size_t>(id)] = black;
        }
    }
    auto acks = d.rounds->show(perNode);
    if (!acks) {
        d.showing.assign(static_cast<size_t>(n), std::nullopt); // unknown after a failed round
        return makeError("CalibrationSession::showPattern: " + acks.error().message);
    }
    Shown shown;
    shown.readbacks.resize(static_cast<size_t>(n));
    shown.notes.resize(static_cast<size_t>(n));
    for (int id = 0; id < n; ++id) {
        const auto i = static_cast<size_t>(id);
        if (!perNode[i]) {
            continue;
        }
        d.showing[i] = perNode[i];
        PatternDoneMsg& ack = *acks.value()[i];
        shown.notes[i] = ack.note;
        if (!ack.rgba.empty()) {
            shown.readbacks[i] = ImageRGBA8{static_cast<int>(ack.width),
                                            static_cast<int>(ack.height), std::move(ack.rgba)};
        }
    }
    if (d.options.settle.count() > 0) {
        std::this_thread::sleep_for(d.options.settle);
    }
    return shown;
}

void CalibrationSession::close(const std::string& reason) {
    if (mImpl && mImpl->cluster) {
        mImpl->cluster->shutdown(reason);
    }
}

} // namespace speculum::master

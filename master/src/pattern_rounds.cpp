#include "pattern_rounds.h"

#include <string>

namespace speculum::master {

using namespace speculum::protocol;

Expected<PatternRounds::Acks>
PatternRounds::show(const std::vector<std::optional<PatternMsg>>& perNode) {
    const int n = mCluster.wall().nodeCount();
    Acks acks(static_cast<size_t>(n));
    int remaining = 0;
    for (int id = 0; id < n; ++id) {
        const auto& p = perNode[static_cast<size_t>(id)];
        if (!p) {
            continue;
        }
        if (!mCluster.joined(id)) {
            return makeError("PatternRounds::show: node " + std::to_string(id) +
                             " is not connected");
        }
        if (auto s = mCluster.send(id, *p); !s) {
            return makeError("PatternRounds::show: node " + std::to_string(id) +
                             " lost at PATTERN " + std::to_string(p->sequence) + ": " +
                             s.error().message);
        }
        ++remaining;
    }
    const int timeoutMs = mCluster.wall().cluster.frameTimeoutMs;
    auto end = mCluster.awaitReplies(
        Clock::now() + std::chrono::milliseconds(timeoutMs), [&] { return remaining == 0; },
        [&](NodeEvent& e) { return onEvent(perNode, acks, remaining, e); });
    if (!end) {
        return end.error();
    }
    if (*end == Cluster::WaitEnd::StopRequested) {
        return makeError("PatternRounds::show: stop requested");
    }
    if (*end == Cluster::WaitEnd::TimedOut) {
        std::string late;
        for (int id = 0; id < n; ++id) {
            if (perNode[static_cast<size_t>(id)] && !acks[static_cast<size_t>(id)]) {
                late += (late.empty() ? "" : ", ") + std::to_string(id);
            }
        }
        return makeError("PatternRounds::show: timed out after " + std::to_string(timeoutMs) +
                         " ms waiting for nodes " + late + " to show their pattern");
    }
    return acks;
}

Status PatternRounds::onEvent(const std::vector<std::optional<PatternMsg>>& perNode, Acks& acks,
                              int& remaining, NodeEvent& e) {
    const std::string node = "PatternRounds::show: node " + std::to_string(e.nodeId);
    if (!e.message) {
        return makeError(node + " (" + e.peer + ") lost: " + e.message.error().message);
    }
    Message& m = e.message.value();
    const auto idx = static_cast<size_t>(e.nodeId);
    if (auto* d = std::get_if<PatternDoneMsg>(&m)) {
        if (perNode[idx] && d->sequence == perNode[idx]->sequence && !acks[idx]) {
            acks[idx] = std::move(*d);
            --remaining;
        }
        return {};
    }
    if (auto* err = std::get_if<ErrorMsg>(&m)) {
        return makeError(node + " refused the pattern: " + err->message);
    }
    return makeError(node + " sent " + messageTypeName(typeOf(m)) +
                     " out of turn during calibration");
}

} // namespace speculum::master

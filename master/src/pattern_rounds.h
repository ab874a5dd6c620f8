#pragma once
// Calibration rounds on the joined nodes: PATTERN to the nodes that are to change what they
// show, then each one's PATTERN_DONE with that sequence number within the frame timeout. A
// PATTERN_DONE of an earlier, failed round is ignored.
//
// Threads: runs on the thread that owns the Cluster.

#include "cluster.h"

#include "speculum/common/expected.h"
#include "speculum/protocol/messages.h"

#include <optional>
#include <vector>

namespace speculum::master {

class PatternRounds {
public:
    // Keeps a reference: the cluster (joined) outlives the rounds.
    explicit PatternRounds(Cluster& cluster) : mCluster(cluster) {}

    using Acks = std::vector<std::optional<protocol::PatternDoneMsg>>;
    // Sends perNode[i] (where set) to node i; the answer holds each such node's PATTERN_DONE.
    // Errors name PatternRounds::show and the node: not connected, lost, refused the pattern
    // (its reason), out of turn, timed out (naming the late nodes), or a stop request.
    Expected<Acks> show(const std::vector<std::optional<protocol::PatternMsg>>& perNode);

private:
    Status onEvent(const std::vector<std::optional<protocol::PatternMsg>>& perNode, Acks& acks,
                   int& remaining, NodeEvent& e);

    Cluster& mCluster;
};

} // namespace speculum::master

#include "speculum/master/stats.h"

#include "speculum/common/statistics.h"

#include <algorithm>
#include <cmath>
#include <iomanip>

namespace speculum::master {

MasterLoad masterLoad(const RunStats& stats) {
    MasterLoad load;
    std::vector<double> cpu, perNode;
    for (const FrameStats& f : stats.frames) {
        int in = 0;
        for (const NodeFrameStats& n : f.nodes) {
            in += n.inFrame ? 1 : 0;
        }
        cpu.push_back(f.masterCpuMs);
        perNode.push_back(in > 0 ? f.masterCpuMs / in : 0.0);
        const double slotEndMs = static_cast<double>(f.frame + 1) * 1000.0 / stats.paceFps;
        if (stats.paceFps > 0.0 && f.startMs + f.frameMs > slotEndMs) {
            ++load.lateFrames;
        }
    }
    load.cpuMsMedian = median(cpu);
    load.cpuMsP95 = percentileNearestRank(cpu, 95.0);
    load.cpuMsPerNodeMedian = median(perNode);
    load.cpuMsPerNodeP95 = percentileNearestRank(perNode, 95.0);
    if (stats.frames.size() > 1) {
        // The rate frames began at: exactly the pace when every frame went out on its slot.
        const double spanMs = stats.frames.back().startMs - stats.frames.front().startMs;
        load.achievedFps =
            spanMs > 0.0 ? 1000.0 * static_cast<double>(stats.frames.size() - 1) / spanMs : 0.0;
    }
    return load;
}

std::optional<double> relayRate(const FrameStats& frame) {
    if (frame.relayBytes == 0 || frame.relayMs <= 0.0) {
        return std::nullopt;
    }
    return static_cast<double>(frame.relayBytes) / (frame.relayMs / 1e3);
}

namespace {

void fixed(std::ostream& out, double v, int w) {
    out << std::setw(w) << std::fixed << std::setprecision(1) << v;
}

// " render /  wait  |" for one node, then " frame ms | fps" for the cluster: a frame's row and
// the median row line up.
void renderWaitCell(std::ostream& out, double renderMs, double waitMs) {
    out << " ";
    fixed(out, renderMs, 8);
    out << " /";
    fixed(out, waitMs, 7);
    out << "  |";
}

void frameCells(std::ostream& out, double frameMs) {
    out << " ";
    fixed(out, frameMs, 8);
    out << " | ";
    fixed(out, frameMs > 0 ? 1000.0 / frameMs : 0.0, 5);
    out << "\n";
}

void printFrameRows(const RunStats& stats, std::ostream& out) {
    out << "frame |";
    for (int n = 0; n < stats.nodeCount; ++n) {
        out << " node" << n << " render/wait ms |";
    }
    out << " frame ms |   fps\n";
    for (const FrameStats& f : stats.frames) {
        out << std::setw(5) << f.frame << " |";
        for (const NodeFrameStats& n : f.nodes) {
            if (n.inFrame) {
                renderWaitCell(out, n.renderMs, n.waitMs);
            } else {
                out << "   not in the frame |";
            }
        }
        frameCells(out, f.frameMs);
    }
}

void printMedianRow(const RunStats& stats, std::ostream& out) {
    out << "median|";
    std::vector<double> frameMs;
    for (const FrameStats& f : stats.frames) {
        frameMs.push_back(f.frameMs);
    }
    for (int n = 0; n < stats.nodeCount; ++n) {
        std::vector<double> r, w;
        for (const FrameStats& f : stats.frames) {
            const NodeFrameStats& s = f.nodes[static_cast<size_t>(n)];
            if (s.inFrame) {
                r.push_back(s.renderMs);
                w.push_back(s.waitMs);
            }
        }
        renderWaitCell(out, median(r), median(w));
    }
    frameCells(out, median(frameMs));
}

// Median over frames of the entry named like entry `k` of the first node's first frame in each
// node's list (`field` picks passMs or metrics): by name, because nodes report different lists
// (a face producer and a receiver, a tile with a mirror and one without). A frame without it
// does not count.
template <typename Field>
double nodeMedian(const RunStats& stats, int node, size_t k, Field field) {
    const auto& first = field(stats.frames.front().nodes.front());
    if (k >= first.size()) {
        return median({});
    }
    const std::string& name = first[k].first;
    std::vector<double> v;
    for (const FrameStats& f : stats.frames) {
        for (const auto& entry : field(f.nodes[static_cast<size_t>(node)])) {
            if (entry.first == name) {
                v.push_back(entry.second);
                break;
            }
        }
    }
    return median(v);
}

// Pass breakdown (medians over frames) so a slow pass is visible per node.
void printPassMedians(const RunStats& stats, std::ostream& out) {
    out << "median pass ms per node (CPU to glFinish):";
    if (!stats.frames.front().nodes.empty()) {
        const auto& passes = stats.frames.front().nodes.front().passMs;
        for (size_t p = 0; p < passes.size(); ++p) {
            out << "\n  " << std::setw(10) << passes[p].first << ":";
            for (int n = 0; n < stats.nodeCount; ++n) {
                out << " ";
                fixed(out,
                      nodeMedian(
                          stats, n, p,
                          [](const NodeFrameStats& s) -> const auto& { return s.passMs; }),
                      7);
            }
        }
    }
    out << "\n";
}

// Environment maps: per node, medians over frames of what it reported.
void printEnvMedians(const RunStats& stats, std::ostream& out) {
    bool anyMetrics = false;
    for (const FrameStats& f : stats.frames) {
        for (const NodeFrameStats& n : f.nodes) {
            anyMetrics |= !n.metrics.empty();
        }
    }
    if (!anyMetrics) {
        return;
    }
    out << "environment map (median per node):";
    const auto& names = stats.frames.front().nodes.front().metrics;
    for (size_t k = 0; k < names.size(); ++k) {
        out << "\n  " << std::setw(18) << names[k].first << ":";
        for (int n = 0; n < stats.nodeCount; ++n) {
            double value = nodeMedian(
                stats, n, k, [](const NodeFrameStats& s) -> const auto& { return s.metrics; });
            out << " " << std::setw(10)
                << (value == std::floor(value) ? std::setprecision(0) : std::setprecision(4))
                << std::fixed << value;
        }
    }
    out << "\n";
}

// Why passes that did not run were skipped (last frame).
void printSkippedPasses(const RunStats& stats, std::ostream& out) {
    const FrameStats& last = stats.frames.back();
    for (int n = 0; n < stats.nodeCount; ++n) {
        for (const auto& [pass, why] : last.nodes[static_cast<size_t>(n)].notes) {
            out << "  node" << n << " frame " << last.frame << ": " << pass << " not run (" << why
                << ")\n";
        }
    }
}

// One line a script can grep (deploy/bench-scale.sh): the master's own cost and the pacing.
void printMasterLoad(const RunStats& stats, std::ostream& out) {
    const MasterLoad load = masterLoad(stats);
    out << std::fixed << std::setprecision(3) << "master: cpu ms/frame median " << load.cpuMsMedian
        << " p95 " << load.cpuMsP95 << ", per node median " << load.cpuMsPerNodeMedian << " p95 "
        << load.cpuMsPerNodeP95 << " (process CPU, all threads); " << std::setprecision(2)
        << load.achievedFps << " fps achieved";
    if (stats.paceFps > 0.0) {
        out << " (target " << stats.paceFps << "), " << load.lateFrames << " of "
            << stats.frames.size() << " frames late";
    }
    out << "; time " << (stats.liveTime ? "live (master clock)" : "offline (frame / fps)")
        << std::setprecision(3)
        << ", last frame at t = " << (stats.frames.empty() ? 0.0 : stats.frames.back().timeSec)
        << " s\n";
}

// The face relay, only in runs that relayed: what it moved and at what rate the master wrote.
void printRelay(const RunStats& stats, std::ostream& out) {
    std::vector<double> mb, ms, rate;
    for (const FrameStats& f : stats.frames) {
        if (const auto r = relayRate(f)) {
            mb.push_back(static_cast<double>(f.relayBytes) / 1e6);
            ms.push_back(f.relayMs);
            rate.push_back(*r / 1e6);
        }
    }
    if (rate.empty()) {
        return;
    }
    out << std::fixed << std::setprecision(2) << "master relay: " << rate.size()
        << " frames relayed faces, median " << median(mb) << " MB of copies in " << median(ms)
        << " ms of the relay thread's wall time, " << median(rate) << " MB/s (p25 "
        << percentileNearestRank(rate, 25.0) << ", p75 " << percentileNearestRank(rate, 75.0)
        << ")\n";
}

// Drops and rejoins, and how many frames each node was in: what a show that lost a node did.
void printMembership(const RunStats& stats, std::ostream& out) {
    int drops = 0;
    int rejoins = 0;
    for (const MembershipRecord& m : stats.membership) {
        (m.dropped ? drops : rejoins) += 1;
    }
    out << "membership: " << drops << " drops, " << rejoins << " rejoins, " << stats.refusedOverCap
        << " connections refused over the pre-HELLO cap\n";
    for (const MembershipRecord& m : stats.membership) {
        out << "  frame " << m.frame << ": node " << m.nodeId
            << (m.dropped ? " dropped: " : " rejoined: ") << m.why << "\n";
    }
    for (int n = 0; n < stats.nodeCount; ++n) {
        std::size_t in = 0;
        for (const FrameStats& f : stats.frames) {
            in += f.nodes[static_cast<size_t>(n)].inFrame ? 1 : 0;
        }
        out << "  node " << n << ": in " << in << " of " << stats.frames.size() << " frames\n";
    }
}

} // namespace

void printTable(const RunStats& stats, std::ostream& out) {
    out << "Speculum cluster run: " << stats.nodeCount << " nodes, " << stats.tileWidth << "x"
        << stats.tileHeight << " tiles, scene bundle " << stats.sceneBytes << " bytes\n";
    printFrameRows(stats, out);
    if (stats.frames.empty()) {
        return;
    }
    printMedianRow(stats, out);
    printPassMedians(stats, out);
    printEnvMedians(stats, out);
    printSkippedPasses(stats, out);
    printMasterLoad(stats, out);
    printRelay(stats, out);
    printMembership(stats, out);
}

void writeCsv(const RunStats& stats, std::ostream& out) {
    out << "frame,node,render_ms,wait_ms,frame_ms,pass,pass_ms\n";
    // Metrics follow as rows whose "pass" is the metric name and "pass_ms" its value.
    for (const FrameStats& f : stats.frames) {
        for (size_t n = 0; n < f.nodes.size(); ++n) {
            const NodeFrameStats& s = f.nodes[n];
            if (!s.inFrame) {
                continue;
            }
            for (const auto& [pass, ms] : s.passMs) {
                out << f.frame << "," << n << "," << s.renderMs << "," << s.waitMs << ","
                    << f.frameMs << "," << pass << "," << ms << "\n";
            }
            for (const auto& [name, value] : s.metrics) {
                out << f.frame << "," << n << "," << s.renderMs << "," << s.waitMs << ","
                    << f.frameMs << "," << name << "," << value << "\n";
            }
            if (s.passMs.empty()) {
                out << f.frame << "," << n << "," << s.renderMs << "," << s.waitMs << ","
                    << f.frameMs << ",,\n";
            }
        }
    }
}

} // namespace speculum::master

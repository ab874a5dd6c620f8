#include "speculum/master/stats.h"

#include <algorithm>
#include <cmath>
#include <iomanip>

namespace speculum::master {

double median(std::vector<double> values) {
    if (values.empty()) {
        return 0.0;
    }
    std::sort(values.begin(), values.end());
    size_t n = values.size();
    return n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

void printTable(const RunStats& stats, std::ostream& out) {
    out << "Speculum cluster run: " << stats.nodeCount << " nodes, " << stats.tileWidth << "x"
        << stats.tileHeight << " tiles, scene bundle " << stats.sceneBytes << " bytes\n";
    out << "frame |";
    for (int n = 0; n < stats.nodeCount; ++n) {
        out << " node" << n << " render/wait ms |";
    }
    out << " frame ms |   fps\n";
    auto fixed = [&](double v, int w) {
        out << std::setw(w) << std::fixed << std::setprecision(1) << v;
    };
    for (const FrameStats& f : stats.frames) {
        out << std::setw(5) << f.frame << " |";
        for (const NodeFrameStats& n : f.nodes) {
            out << " ";
            fixed(n.renderMs, 8);
            out << " /";
            fixed(n.waitMs, 7);
            out << "  |";
        }
        out << " ";
        fixed(f.frameMs, 8);
        out << " | ";
        fixed(f.frameMs > 0 ? 1000.0 / f.frameMs : 0.0, 5);
        out << "\n";
    }
    if (stats.frames.empty()) {
        return;
    }
    out << "median|";
    std::vector<double> frameMs;
    for (const FrameStats& f : stats.frames) {
        frameMs.push_back(f.frameMs);
    }
    for (int n = 0; n < stats.nodeCount; ++n) {
        std::vector<double> r, w;
        for (const FrameStats& f : stats.frames) {
            r.push_back(f.nodes[static_cast<size_t>(n)].renderMs);
            w.push_back(f.nodes[static_cast<size_t>(n)].waitMs);
        }
        out << " ";
        fixed(median(r), 8);
        out << " /";
        fixed(median(w), 7);
        out << "  |";
    }
    double m = median(frameMs);
    out << " ";
    fixed(m, 8);
    out << " | ";
    fixed(m > 0 ? 1000.0 / m : 0.0, 5);
    out << "\n";
    // Pass breakdown (medians over frames) so a slow pass is visible per node.
    out << "median pass ms per node (CPU to glFinish):";
    if (!stats.frames.front().nodes.empty()) {
        for (size_t p = 0; p < stats.frames.front().nodes.front().passMs.size(); ++p) {
            out << "\n  " << std::setw(10) << stats.frames.front().nodes.front().passMs[p].first
                << ":";
            for (int n = 0; n < stats.nodeCount; ++n) {
                std::vector<double> v;
                for (const FrameStats& f : stats.frames) {
                    const auto& passes = f.nodes[static_cast<size_t>(n)].passMs;
                    if (p < passes.size()) {
                        v.push_back(passes[p].second);
                    }
                }
                out << " ";
                fixed(median(v), 7);
            }
        }
    }
    out << "\n";
    // Environment maps: per node, medians over frames of what it reported, and why passes that
    // did not run were skipped (last frame).
    bool anyMetrics = false;
    for (const FrameStats& f : stats.frames) {
        for (const NodeFrameStats& n : f.nodes) {
            anyMetrics |= !n.metrics.empty();
        }
    }
    if (anyMetrics) {
        out << "environment map (median per node):";
        const auto& names = stats.frames.front().nodes.front().metrics;
        for (size_t k = 0; k < names.size(); ++k) {
            out << "\n  " << std::setw(18) << names[k].first << ":";
            for (int n = 0; n < stats.nodeCount; ++n) {
                std::vector<double> v;
                for (const FrameStats& f : stats.frames) {
                    const auto& metrics = f.nodes[static_cast<size_t>(n)].metrics;
                    if (k < metrics.size()) {
                        v.push_back(metrics[k].second);
                    }
                }
                double value = median(v);
                out << " " << std::setw(10)
                    << (value == std::floor(value) ? std::setprecision(0) : std::setprecision(4))
                    << std::fixed << value;
            }
        }
        out << "\n";
    }
    const FrameStats& last = stats.frames.back();
    for (int n = 0; n < stats.nodeCount; ++n) {
        for (const auto& [pass, why] : last.nodes[static_cast<size_t>(n)].notes) {
            out << "  node" << n << " frame " << last.frame << ": " << pass << " not run (" << why
                << ")\n";
        }
    }
}

void writeCsv(const RunStats& stats, std::ostream& out) {
    out << "frame,node,render_ms,wait_ms,frame_ms,pass,pass_ms\n";
    // Metrics follow as rows whose "pass" is the metric name and "pass_ms" its value.
    for (const FrameStats& f : stats.frames) {
        for (size_t n = 0; n < f.nodes.size(); ++n) {
            const NodeFrameStats& s = f.nodes[n];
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

#include "speculum/master/cost_model.h"

#include "speculum/common/check.h"
#include "speculum/common/statistics.h"
#include "speculum/protocol/metric_names.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <map>
#include <numeric>
#include <sstream>

namespace speculum::master {

namespace metric = protocol::metric;

namespace {

constexpr double kFaces = kCubeFaces;

void checkInputs(const ModelInputs& in) {
    SPECULUM_CHECK(in.linkRate > 0.0 && in.genRate > 0.0 && in.faceBytes > 0.0 &&
                   in.stencilRatio > 0.0 && in.nodes >= 1)
        << "CostModel: N, P, E, s must be > 0 and M >= 1 (N " << in.linkRate << ", P " << in.genRate
        << ", E " << in.faceBytes << ", s " << in.stencilRatio << ", M " << in.nodes << ")";
    SPECULUM_CHECK(in.efficiency >= 0.0 && in.efficiency <= 1.0)
        << "CostModel: e must be in 0..1, is " << in.efficiency;
}

} // namespace

// ---- The paper's formulas -------------------------------------------------------------------

Cost paperBroadcast(const ModelInputs& in) {
    checkInputs(in);
    return {kFaces * in.faceBytes / in.linkRate, kFaces * in.faceBytes / in.genRate};
}

Cost paperSplit(const ModelInputs& in) {
    checkInputs(in);
    return {kFaces * in.faceBytes / in.linkRate, in.faceBytes / in.genRate};
}

Cost paperLocal(const ModelInputs& in) {
    checkInputs(in);
    return {0.0, kFaces * in.faceBytes / in.genRate};
}

Cost paperLocalMirrorTiles(const ModelInputs& in) {
    checkInputs(in);
    return {0.0, in.showsMirror ? kFaces * in.faceBytes / in.genRate : 0.0};
}

Cost paperRegion(const ModelInputs& in) {
    checkInputs(in);
    const double e6 = kFaces * in.faceBytes;
    return {0.0, (e6 / in.stencilRatio + e6) / in.genRate * in.efficiency};
}

Cost paperCost(EnvStrategy strategy, const ModelInputs& in) {
    switch (strategy) {
    case EnvStrategy::Broadcast:
        return paperBroadcast(in);
    case EnvStrategy::Split:
        return paperSplit(in);
    case EnvStrategy::Local:
        return paperLocal(in);
    case EnvStrategy::LocalMirrorTiles:
        return paperLocalMirrorTiles(in);
    case EnvStrategy::Region:
        return paperRegion(in);
    case EnvStrategy::Auto:
        break;
    }
    SPECULUM_CHECK(false) << "paperCost: 'auto' is a choice among strategies, not a cost";
    return {};
}

// ---- Least squares ----------------------------------------------------------------------------

namespace {

// Two x values closer than this (relative to the spread of x) are one point: a fit through
// points that all share x has no slope to find.
constexpr double kDistinctRelative = 1e-9;

double rms(const std::vector<double>& r) {
    if (r.empty()) {
        return 0.0;
    }
    double sum = 0.0;
    for (double v : r) {
        sum += v * v;
    }
    return std::sqrt(sum / static_cast<double>(r.size()));
}

} // namespace

Expected<LineFit> fitLine(const std::vector<double>& x, const std::vector<double>& y) {
    SPECULUM_CHECK(x.size() == y.size())
        << "fitLine: " << x.size() << " x for " << y.size() << " y";
    const auto n = static_cast<double>(x.size());
    if (x.size() < static_cast<size_t>(kMinFitPoints)) {
        return makeError("CostModel::fitLine: " + std::to_string(x.size()) + " points, need " +
                         std::to_string(kMinFitPoints));
    }
    // Centred sums: numerically stable for pixel counts in the millions.
    const double mx = std::accumulate(x.begin(), x.end(), 0.0) / n;
    const double my = std::accumulate(y.begin(), y.end(), 0.0) / n;
    double sxx = 0.0, sxy = 0.0, scale = 0.0;
    for (size_t i = 0; i < x.size(); ++i) {
        sxx += (x[i] - mx) * (x[i] - mx);
        sxy += (x[i] - mx) * (y[i] - my);
        scale = std::max(scale, std::abs(x[i]));
    }
    if (sxx <= kDistinctRelative * kDistinctRelative * std::max(scale * scale, 1e-300) * n) {
        return makeError("CostModel::fitLine: all " + std::to_string(x.size()) +
                         " points share one x (" + std::to_string(mx) + "): no slope to fit");
    }
    LineFit fit;
    fit.b = sxy / sxx;
    fit.a = my - fit.b * mx;
    fit.points = static_cast<int>(x.size());
    std::vector<double> r;
    for (size_t i = 0; i < x.size(); ++i) {
        r.push_back(y[i] - (fit.a + fit.b * x[i]));
    }
    fit.rmsResidual = rms(r);
    return fit;
}

Expected<TwoFit> fitTwo(const std::vector<double>& u, const std::vector<double>& v,
                        const std::vector<double>& y) {
    SPECULUM_CHECK(u.size() == v.size() && u.size() == y.size())
        << "fitTwo: " << u.size() << " u, " << v.size() << " v, " << y.size() << " y";
    if (u.size() < static_cast<size_t>(kMinFitPoints)) {
        return makeError("CostModel::fitTwo: " + std::to_string(u.size()) + " points, need " +
                         std::to_string(kMinFitPoints));
    }
    // Normal equations of y = f u + t v, each column scaled to unit norm first so faces (~6)
    // and texels (~1e5) weigh alike in the conditioning check.
    double nu = 0.0, nv = 0.0;
    for (size_t i = 0; i < u.size(); ++i) {
        nu += u[i] * u[i];
        nv += v[i] * v[i];
    }
    nu = std::sqrt(nu);
    nv = std::sqrt(nv);
    if (nu == 0.0 || nv == 0.0) {
        return makeError("CostModel::fitTwo: one regressor is zero at every point");
    }
    double uu = 0.0, uv = 0.0, vv = 0.0, uy = 0.0, vy = 0.0;
    for (size_t i = 0; i < u.size(); ++i) {
        const double a = u[i] / nu, b = v[i] / nv;
        uu += a * a;
        uv += a * b;
        vv += b * b;
        uy += a * y[i];
        vy += b * y[i];
    }
    const double det = uu * vv - uv * uv; // 1 - cos^2 of the angle between the columns
    // Columns within ~0.5 degrees of parallel: faces and texels moved together in every frame
    // (e.g. whole faces only), so the fixed and per-texel costs cannot be told apart.
    constexpr double kMinDet = 1e-4;
    if (det < kMinDet) {
        return makeError("CostModel::fitTwo: faces and texels are proportional over all " +
                         std::to_string(u.size()) +
                         " points: per-face and per-texel cost cannot be separated");
    }
    TwoFit fit;
    fit.f = (vv * uy - uv * vy) / det / nu;
    fit.t = (uu * vy - uv * uy) / det / nv;
    fit.points = static_cast<int>(u.size());
    std::vector<double> r;
    for (size_t i = 0; i < u.size(); ++i) {
        r.push_back(y[i] - (fit.f * u[i] + fit.t * v[i]));
    }
    fit.rmsResidual = rms(r);
    return fit;
}

namespace {

bool sameFaceCount(const std::vector<double>& faces) {
    return !faces.empty() &&
           std::all_of(faces.begin(), faces.end(), [&](double f) { return f == faces.front(); });
}

} // namespace

RefinedTerms fitRefinedTerms(const FitSamples& samples, const ModelInputs& fallback,
                             double bytesPerTexel) {
    SPECULUM_CHECK(bytesPerTexel > 0.0) << "fitRefinedTerms: bytes per texel " << bytesPerTexel;
    RefinedTerms terms;
    std::ostringstream note;
    // A fit with a negative term is an artefact of few, clustered points (one mirror tile):
    // the measured medians then stand in.
    auto regionLine = fitLine(samples.mirrorPixels, samples.regionSec);
    if (regionLine && (regionLine->a < 0.0 || regionLine->b <= 0.0)) {
        regionLine = makeError("CostModel::fitRefinedTerms: region fit has a negative term");
    }
    if (auto& line = regionLine) {
        terms.regionA = line->a;
        terms.regionB = line->b;
        terms.regionFitted = true;
        note << "fitted over " << line->points << " node-frames, rms residual "
             << line->rmsResidual * 1e3 << " ms";
    } else {
        note << "not fitted (" << line.error().message
             << "): each node's measured median region pass, else the paper's stencil term "
                "6E/s/P * e";
    }
    terms.regionNote = note.str();
    note.str("");
    auto twoFit = fitTwo(samples.faces, samples.texels, samples.genSec);
    if (twoFit && (twoFit->f < 0.0 || twoFit->t <= 0.0)) {
        twoFit = makeError("CostModel::fitRefinedTerms: generation fit has a negative term");
    }
    if (auto& two = twoFit) {
        terms.faceSec = two->f;
        terms.texelSec = two->t;
        terms.genFitted = true;
        note << "fitted over " << two->points << " node-frames, rms residual "
             << two->rmsResidual * 1e3 << " ms";
    } else if (auto line = sameFaceCount(samples.faces) ? fitLine(samples.texels, samples.genSec)
                                                        : Expected<LineFit>(two.error());
               line && line->a >= 0.0 && line->b > 0.0) {
        // Every frame rendered F faces: the intercept is F faces' fixed cost.
        terms.faceSec = line->a / samples.faces.front();
        terms.texelSec = line->b;
        terms.genFitted = true;
        note << "fitted as a + b texels over " << line->points << " node-frames that all "
             << "rendered " << samples.faces.front() << " faces (a / faces per face), rms "
             << "residual " << line->rmsResidual * 1e3 << " ms";
    } else {
        terms.faceSec = 0.0;
        terms.texelSec = fallback.genRate > 0.0 ? bytesPerTexel / fallback.genRate : 0.0;
        note << "not fitted (" << two.error().message;
        if (sameFaceCount(samples.faces)) {
            note << "; a + b texels: "
                 << (line ? std::string("a negative term") : line.error().message);
        }
        note << "): the paper's 1/P per texel byte at each node's own P (node 0's shown), no "
                "per-face cost";
    }
    terms.genNote = note.str();
    if (!samples.relayRate.empty()) {
        terms.relayRate = median(samples.relayRate);
        std::ostringstream relay;
        relay << "the master's relay measured at " << terms.relayRate / 1e6 << " MB/s over "
              << samples.relayRate.size() << " frames";
        terms.relayNote = relay.str();
    } else {
        terms.relayNote = "the master's relay not measured (no frame relayed): its copies at N";
    }
    std::ostringstream cpu;
    if (!samples.readbackSecPerFace.empty()) {
        terms.readbackSecPerFace = median(samples.readbackSecPerFace);
        cpu << "read-back " << terms.readbackSecPerFace * 1e3 << " ms per face sent";
    } else {
        cpu << "read-back not measured (no face sent): 0";
    }
    if (!samples.uploadSecPerFace.empty()) {
        terms.uploadSecPerFace = median(samples.uploadSecPerFace);
        cpu << ", upload " << terms.uploadSecPerFace * 1e3 << " ms per face received";
    } else {
        cpu << ", upload not measured (no face received): 0";
    }
    terms.exchangeCpuNote = cpu.str();
    return terms;
}

// ---- Cluster predictions ------------------------------------------------------------------------

int splitFaces(int node, int nodeCount) {
    SPECULUM_CHECK(nodeCount >= 1 && node >= 0 && node < nodeCount)
        << "splitFaces: node " << node << " of " << nodeCount;
    int faces = 0;
    for (int f = 0; f < kCubeFaces; ++f) {
        faces += display::faceProducer(EnvStrategy::Split, f, nodeCount) == node ? 1 : 0;
    }
    return faces;
}

Prediction predictPaper(EnvStrategy strategy, const std::vector<ModelInputs>& nodes) {
    SPECULUM_CHECK(!nodes.empty()) << "predictPaper: no nodes";
    Prediction p;
    p.strategy = strategy;
    for (size_t i = 0; i < nodes.size(); ++i) {
        const Cost c = paperCost(strategy, nodes[i]);
        p.commSec = std::max(p.commSec, c.commSec);
        p.computeMaxSec = std::max(p.computeMaxSec, c.computeSec);
        // Work as the paper's setting implies: under broadcast only the producer generates,
        // under split only the six face owners do.
        const bool generates = strategy == EnvStrategy::Broadcast ? i == 0
                               : strategy == EnvStrategy::Split   ? i < kCubeFaces
                                                                  : true;
        p.workSec += generates ? c.computeSec : 0.0;
    }
    return p;
}

namespace {

// The relay as implemented: every face goes node -> master -> each other node over unicast TCP,
// store-and-forward per face message (the master forwards a face once it has all of it). Each
// link is shaped by its own token bucket per direction at N (PerLink), so the master's copies
// to the M-1 others go out in parallel and the last face reaches everyone one face time after
// it reached the master. With one shared egress the master's M-1 copies queue behind each other.
// `uploadFaces[i]` faces leave node i; every node ends up with all six.
// `relayRate` > 0: the master's measured egress, which every copy passes through.
double relaySec(const std::vector<int>& uploadFaces, double faceBytes, double linkRate,
                double relayRate, RelayTopology relay) {
    const int m = static_cast<int>(uploadFaces.size());
    if (m <= 1) {
        return 0.0;
    }
    const double face = faceBytes / linkRate;
    double uplink = 0.0; // the busiest uplink: node links run in parallel
    for (int k : uploadFaces) {
        uplink = std::max(uplink, k * face);
    }
    if (relay == RelayTopology::SharedEgress) {
        // Every face goes to the M-1 nodes that did not make it, all written by the one relay
        // thread.
        const double copiesBytes = kFaces * (m - 1) * faceBytes;
        const double egress = relayRate > 0.0 ? copiesBytes / relayRate : copiesBytes / linkRate;
        return face + std::max(uplink - face, egress);
    }
    // A writer per link: the measured relay rate, on shaped links their rate one after another,
    // says nothing about this relay.
    double downlink = 0.0; // the busiest downlink: faces a node did not make
    for (int k : uploadFaces) {
        downlink = std::max(downlink, (kFaces - k) * face);
    }
    return std::max(uplink, face + downlink);
}

// Without a fit, each node at its own P, as the paper prices it: P is timed per node at scene
// load, and one node's value standing for all (1.7x apart across one run's six nodes, which
// share two cores) would price the mirror tile at another tile's rate.
double genSec(const RefinedTerms& t, const ModelInputs& in, double bytesPerTexel, double faces,
              double texels) {
    if (!t.genFitted && in.genRate > 0.0) {
        return texels * bytesPerTexel / in.genRate;
    }
    return t.faceSec * faces + t.texelSec * texels;
}

} // namespace

Prediction predictRefined(EnvStrategy strategy, const std::vector<ModelInputs>& nodes,
                          const RefinedTerms& terms, double bytesPerTexel) {
    SPECULUM_CHECK(!nodes.empty() && bytesPerTexel > 0.0)
        << "predictRefined: " << nodes.size() << " nodes, " << bytesPerTexel << " bytes/texel";
    Prediction p;
    p.strategy = strategy;
    const int m = static_cast<int>(nodes.size());
    double linkRate = nodes.front().linkRate;
    for (const ModelInputs& in : nodes) {
        checkInputs(in);
        linkRate = std::min(linkRate, in.linkRate); // the slowest link sets the exchange
    }
    const double faceBytes = nodes.front().faceBytes;
    const double texelsPerFace = faceBytes / bytesPerTexel;
    std::vector<int> upload(static_cast<size_t>(m), 0);
    for (int i = 0; i < m; ++i) {
        const ModelInputs& in = nodes[static_cast<size_t>(i)];
        double compute = 0.0;
        switch (strategy) {
        case EnvStrategy::Broadcast:
            upload[static_cast<size_t>(i)] = i == 0 ? kCubeFaces : 0;
            compute =
                i == 0 ? genSec(terms, in, bytesPerTexel, kFaces, kFaces * texelsPerFace) : 0.0;
            break;
        case EnvStrategy::Split: {
            const int k = splitFaces(i, m);
            upload[static_cast<size_t>(i)] = k;
            // The faces node i draws, at their measured shares of a whole map: with even shares
            // this is k faces' price; a face holding a dense mesh makes its producer the slowest
            // node.
            double share = 0.0;
            for (int f = 0; f < kCubeFaces; ++f) {
                if (display::faceProducer(EnvStrategy::Split, f, m) == i) {
                    share += in.faceShare[static_cast<size_t>(f)];
                }
            }
            compute = genSec(terms, in, bytesPerTexel, kFaces, kFaces * texelsPerFace) * share;
            break;
        }
        case EnvStrategy::Local:
            compute = genSec(terms, in, bytesPerTexel, kFaces, kFaces * texelsPerFace);
            break;
        case EnvStrategy::LocalMirrorTiles:
            compute = in.showsMirror
                          ? genSec(terms, in, bytesPerTexel, kFaces, kFaces * texelsPerFace)
                          : 0.0;
            break;
        case EnvStrategy::Region: {
            if (!in.showsMirror) {
                break; // no mirror: neither region nor env pass runs
            }
            double pass = kFaces * faceBytes / in.stencilRatio / in.genRate * in.efficiency;
            if (terms.regionFitted) {
                pass = terms.regionA + terms.regionB * in.mirrorPixels;
            } else if (in.regionSec) {
                pass = *in.regionSec;
            }
            // Texels stay valid from frame to frame: a frame renders the measured share of its
            // region (cells newly reached or covered by something that moved), in the measured
            // share of its faces.
            // Without a fit (one mirror tile gives few, clustered points) the node's measured
            // generation stands in: it holds the per-cell draws and repairs no term prices.
            const double gen =
                !terms.genFitted && in.regionGenSec
                    ? *in.regionGenSec
                    : genSec(terms, in, bytesPerTexel, in.regionFaces * in.renewedFaceShare,
                             in.efficiency * kFaces * texelsPerFace * in.renewedFraction);
            compute = std::max(0.0, pass) + gen;
            break;
        }
        case EnvStrategy::Auto:
            SPECULUM_CHECK(false) << "predictRefined: 'auto' is a choice, not a cost";
        }
        if (display::exchangesFaces(strategy) && m > 1) {
            // A node reads back the faces it sends and uploads the ones it did not make.
            const int sent = upload[static_cast<size_t>(i)];
            compute +=
                sent * terms.readbackSecPerFace + (kCubeFaces - sent) * terms.uploadSecPerFace;
        }
        compute = std::max(0.0, compute); // a fit's intercept may dip below 0 at tiny inputs
        p.computeMaxSec = std::max(p.computeMaxSec, compute);
        p.workSec += compute;
    }
    if (display::exchangesFaces(strategy)) {
        p.commSec = relaySec(upload, faceBytes, linkRate, terms.relayRate, terms.relay);
    }
    return p;
}

std::vector<ModelInputs> extrapolateNodes(const std::vector<ModelInputs>& measured, int nodeCount) {
    SPECULUM_CHECK(!measured.empty() && nodeCount >= 1)
        << "extrapolateNodes: " << measured.size() << " measured nodes to " << nodeCount;
    const int m0 = static_cast<int>(measured.size());
    std::vector<const ModelInputs*> mirrorTiles;
    double minE = 1.0;
    for (const ModelInputs& in : measured) {
        if (in.showsMirror) {
            mirrorTiles.push_back(&in);
            minE = std::min(minE, in.efficiency);
        }
    }
    const int mirrorCount =
        mirrorTiles.empty()
            ? 0
            : std::max(1, static_cast<int>(std::lround(static_cast<double>(mirrorTiles.size()) *
                                                       nodeCount / static_cast<double>(m0))));
    const double shrink = static_cast<double>(m0) / nodeCount;
    std::vector<ModelInputs> out;
    for (int i = 0; i < nodeCount; ++i) {
        // Tiles cycle through the measured ones so N, P, E, s keep their measured spread.
        ModelInputs in = measured[static_cast<size_t>(i % m0)];
        in.nodes = nodeCount;
        in.showsMirror = i < mirrorCount;
        if (in.showsMirror) {
            const ModelInputs& src = *mirrorTiles[static_cast<size_t>(i) % mirrorTiles.size()];
            in.mirrorPixels = src.mirrorPixels * std::min(1.0, shrink);
            in.efficiency = std::clamp(src.efficiency * std::min(1.0, shrink), minE, 1.0);
            in.regionFaces = src.regionFaces;
            // The mirror tile's own region-method measurements, not those of the tile whose
            // link and generation rates this one borrows (a tile without a mirror has none, and
            // the region would be priced as renewed whole every frame). A measured pass without
            // a fit scales with the mirror's pixels, a measured generation with e.
            in.renewedFraction = src.renewedFraction;
            in.renewedFaceShare = src.renewedFaceShare;
            in.regionSec = src.regionSec;
            in.regionGenSec = src.regionGenSec;
            if (in.regionSec) {
                *in.regionSec *= std::min(1.0, shrink);
            }
            if (in.regionGenSec && src.efficiency > 0.0) {
                *in.regionGenSec *= in.efficiency / src.efficiency;
            }
        } else {
            in.mirrorPixels = 0.0;
            in.efficiency = 0.0;
            in.regionFaces = 0;
            in.regionSec.reset();
            in.regionGenSec.reset();
            in.renewedFraction = 1.0;
            in.renewedFaceShare = 1.0;
        }
        out.push_back(in);
    }
    return out;
}

// ---- Choosing ---------------------------------------------------------------------------------

EnvStrategy cheapest(const std::vector<Prediction>& predictions) {
    SPECULUM_CHECK(!predictions.empty()) << "cheapest: no predictions";
    // local renders on the mirror tiles exactly what local_mirror_tiles does, and more on the
    // others: it never waits less. Its cluster time is taken as at least local_mirror_tiles',
    // so a measurement of one against a prediction of the other (noise of a few percent)
    // cannot make it the pick.
    std::optional<double> mirrorTilesSec;
    for (const Prediction& p : predictions) {
        if (p.strategy == EnvStrategy::LocalMirrorTiles) {
            mirrorTilesSec = p.clusterSec();
        }
    }
    const auto clusterOf = [&](const Prediction& p) {
        return p.strategy == EnvStrategy::Local && mirrorTilesSec
                   ? std::max(p.clusterSec(), *mirrorTilesSec)
                   : p.clusterSec();
    };
    // Equal cluster times (local and local_mirror_tiles wait for the same slowest node): the
    // one with less work, which leaves the other nodes' CPU to their own tiles; local last.
    const auto best = std::min_element(
        predictions.begin(), predictions.end(), [&](const Prediction& a, const Prediction& b) {
            const double ca = clusterOf(a), cb = clusterOf(b);
            if (ca != cb) {
                return ca < cb;
            }
            if (a.workSec != b.workSec) {
                return a.workSec < b.workSec;
            }
            return a.strategy != EnvStrategy::Local && b.strategy == EnvStrategy::Local;
        });
    return best->strategy;
}

namespace {

const Prediction& find(const std::vector<Prediction>& ps, EnvStrategy s) {
    const auto it =
        std::find_if(ps.begin(), ps.end(), [&](const Prediction& p) { return p.strategy == s; });
    SPECULUM_CHECK(it != ps.end())
        << "StrategyChooser: no prediction for " << display::envStrategyName(s);
    return *it;
}

} // namespace

void StrategyChooser::remember(EnvStrategy strategy, double commSec, double computeMaxSec) {
    auto it = std::find_if(mMeasured.begin(), mMeasured.end(),
                           [&](const Prediction& p) { return p.strategy == strategy; });
    Prediction m;
    m.strategy = strategy;
    m.commSec = commSec;
    m.computeMaxSec = computeMaxSec;
    if (it == mMeasured.end()) {
        mMeasured.push_back(m);
    } else {
        *it = m;
    }
}

std::optional<double> StrategyChooser::cheapestMeasuredBesides(EnvStrategy strategy) const {
    std::optional<double> best;
    for (const Prediction& m : mMeasured) {
        if (m.strategy != strategy && (!best || m.clusterSec() < *best)) {
            best = m.clusterSec();
        }
    }
    return best;
}

EnvStrategy StrategyChooser::choose(std::vector<Prediction> predictions) {
    SPECULUM_CHECK(predictions.size() == kCostedStrategies.size())
        << "StrategyChooser::choose: " << predictions.size() << " predictions, expected "
        << kCostedStrategies.size();
    for (EnvStrategy s : kCostedStrategies) {
        (void)find(predictions, s);
    }
    for (Prediction& p : predictions) {
        for (const Prediction& m : mMeasured) {
            if (m.strategy == p.strategy) {
                p.commSec = m.commSec;
                p.computeMaxSec = m.computeMaxSec;
            }
        }
    }
    if (mCurrent) {
        double change = 0.0;
        for (EnvStrategy s : kCostedStrategies) {
            const double before = find(mAtDecision, s).clusterSec();
            const double now = find(predictions, s).clusterSec();
            const double scale = std::max({std::abs(before), std::abs(now), 1e-12});
            change = std::max(change, std::abs(now - before) / scale);
        }
        if (change <= kRedecideFraction) {
            return *mCurrent;
        }
    }
    EnvStrategy best = cheapest(predictions);
    if (mCurrent && best != *mCurrent) {
        const double currentSec = find(predictions, *mCurrent).clusterSec();
        const double bestSec = find(predictions, best).clusterSec();
        if (bestSec >= currentSec * (1.0 - kSwitchMargin)) {
            best = *mCurrent; // not enough cheaper to be worth a switch
        }
    }
    mCurrent = best;
    mAtDecision = predictions;
    ++mDecisions;
    return best;
}

EnvStrategy chooseStrategy(const std::vector<ModelInputs>& nodes, const RefinedTerms& terms,
                           double bytesPerTexel, StrategyChooser& chooser) {
    std::vector<Prediction> ps;
    ps.reserve(kCostedStrategies.size());
    for (EnvStrategy s : kCostedStrategies) {
        ps.push_back(predictRefined(s, nodes, terms, bytesPerTexel));
    }
    return chooser.choose(ps);
}

// ---- Measuring a run ------------------------------------------------------------------------

namespace {

std::optional<double> metricOf(const NodeFrameStats& n, const char* name) {
    for (const auto& [k, v] : n.metrics) {
        if (k == name && std::isfinite(v)) {
            return v;
        }
    }
    return std::nullopt;
}

// A pass's CPU ms, 0 when it was skipped (it really cost nothing), nothing when not reported.
std::optional<double> passOf(const NodeFrameStats& n, const char* name) {
    for (const auto& [k, v] : n.passMs) {
        if (k == name) {
            return v;
        }
    }
    return std::nullopt;
}

// First the metric the node is meant to report, else an older source that measures the same.
std::optional<double> firstOf(std::optional<double> a, std::optional<double> b) {
    return a ? a : b;
}

struct Series {
    std::vector<double> values;
    std::string source;
    void add(std::optional<double> v, const std::string& from) {
        if (v) {
            values.push_back(*v);
            if (source.empty()) {
                source = from;
            }
        }
    }
    Measured measured() const {
        if (values.empty()) {
            return {std::nullopt, ""};
        }
        return {median(values), source};
    }
};

} // namespace

RunMeasurement measureModelInputs(const RunStats& stats, EnvStrategy strategy, int envResolution,
                                  display::EnvFormat format) {
    SPECULUM_CHECK(envResolution > 0) << "measureModelInputs: env resolution " << envResolution;
    RunMeasurement m;
    m.nodeCount = stats.nodeCount;
    m.envResolution = envResolution;
    m.strategy = strategy;
    const double res2 = static_cast<double>(envResolution) * envResolution;
    const double texelBytes = display::envTexelBytes(format);
    // Only the run's very first frame is left out (a window of later frames keeps all of its).
    const size_t first = stats.frames.size() > 1 && stats.frames.front().frame == 0 ? 1 : 0;
    m.framesUsed = static_cast<int>(stats.frames.size() - first);
    const auto nodeCount = static_cast<size_t>(std::max(stats.nodeCount, 0));
    struct NodeSeries {
        Series n, p, e, s, eff, pixels, faces, regionMs, genMs, exchangeMs, mirrors, computeMs,
            renewed, renewedFaces;
        std::array<Series, kCubeFaces> faceShare;
    };
    std::vector<NodeSeries> series(nodeCount);
    std::vector<std::optional<double>> frameExchange; // per frame: none where nothing was sent
    for (size_t f = first; f < stats.frames.size(); ++f) {
        const FrameStats& frame = stats.frames[f];
        double computeMax = 0.0, work = 0.0;
        // The frame's critical path through the exchange: a node's compute, then its exchange
        // (a receiver's wait starts with the frame, so it holds the producers' generation).
        std::optional<double> critical;
        for (size_t i = 0; i < std::min(nodeCount, frame.nodes.size()); ++i) {
            const NodeFrameStats& n = frame.nodes[i];
            NodeSeries& s = series[i];
            const auto faceBytes = metricOf(n, metric::kEnvFaceBytes);
            s.e.add(faceBytes, metric::kEnvFaceBytes);
            s.s.add(metricOf(n, metric::kEnvStencilRatio), metric::kEnvStencilRatio);
            s.eff.add(metricOf(n, metric::kEnvE), metric::kEnvE);
            const auto pixels = metricOf(n, metric::kRegionMirrorPixels);
            s.pixels.add(pixels, metric::kRegionMirrorPixels);
            const auto skipped = metricOf(n, metric::kEnvFacesSkipped);
            const auto mirrors = metricOf(n, metric::kEnvMirrors);
            s.mirrors.add(mirrors, metric::kEnvMirrors);
            if (skipped) {
                s.faces.add(kFaces - *skipped, std::string("6 - ") + metric::kEnvFacesSkipped);
            }
            // The incremental update's share, where the region method made the map.
            const auto marked = metricOf(n, metric::kEnvMarkedTexels);
            const auto rendered = metricOf(n, metric::kEnvRenderedTexels);
            if (strategy == EnvStrategy::Region && marked && rendered && *marked > 0.0) {
                s.renewed.add(std::min(1.0, *rendered / *marked),
                              "env.rendered_texels / env.marked_texels");
            }
            const auto facesRendered = metricOf(n, metric::kEnvFacesRendered);
            if (strategy == EnvStrategy::Region && facesRendered && skipped && *skipped < kFaces) {
                s.renewedFaces.add(std::min(1.0, *facesRendered / (kFaces - *skipped)),
                                   "env.faces_rendered / (6 - env.faces_skipped)");
            }
            const auto regionMs = firstOf(metricOf(n, metric::kRegionCpuMs), passOf(n, "region"));
            s.regionMs.add(regionMs, metricOf(n, metric::kRegionCpuMs) ? metric::kRegionCpuMs
                                                                       : "pass 'region'");
            const auto genMs = firstOf(metricOf(n, metric::kEnvCpuMs), passOf(n, "env"));
            s.genMs.add(genMs, metricOf(n, metric::kEnvCpuMs) ? metric::kEnvCpuMs : "pass 'env'");
            const auto sendMs = metricOf(n, metric::kExchangeSendMs);
            const auto waitMs = metricOf(n, metric::kExchangeWaitMs);
            std::optional<double> exchanged;
            if (sendMs || waitMs) {
                exchanged = sendMs.value_or(0.0) + waitMs.value_or(0.0);
                s.exchangeMs.add(exchanged, "exchange.send_ms + exchange.wait_ms");
            }
            const auto sent = metricOf(n, metric::kExchangeBytesSent);
            if (sent && sendMs && *sent > 0.0 && *sendMs > 0.0) {
                s.n.add(*sent / (*sendMs / 1e3), "exchange.bytes_sent / exchange.send_ms");
            }
            // Texels generated this frame: the metric, else the occlusion-query count of shaded
            // fragments (overdraw included, so P comes out a little high).
            const auto texels = firstOf(metricOf(n, metric::kEnvRenderedTexels),
                                        metricOf(n, metric::kEnvShadedTexels));
            const auto faces =
                firstOf(metricOf(n, metric::kEnvFacesRendered),
                        skipped ? std::optional<double>(kFaces - *skipped) : std::nullopt);
            const double bytesPerTexel = faceBytes ? *faceBytes / res2 : texelBytes;
            for (size_t face = 0; face < s.faceShare.size(); ++face) {
                s.faceShare[face].add(metricOf(n, metric::kEnvFaceShare[face]),
                                      metric::kEnvFaceShare[face]);
            }
            const auto wholeRate = metricOf(n, metric::kEnvWholeFaceRate);
            if (wholeRate && *wholeRate > 0.0) {
                s.p.add(wholeRate, metric::kEnvWholeFaceRate);
            }
            if (texels && genMs && *texels > 0.0 && *genMs > 0.0) {
                if (!wholeRate) {
                    s.p.add(*texels * bytesPerTexel / (*genMs / 1e3),
                            metricOf(n, metric::kEnvRenderedTexels)
                                ? "env.rendered_texels * E/res^2 / env time"
                                : "env.shaded_texels * E/res^2 / env time");
                }
                if (faces && *faces > 0.0) {
                    m.samples.faces.push_back(*faces);
                    m.samples.texels.push_back(*texels);
                    m.samples.genSec.push_back(*genMs / 1e3);
                }
            }
            if (pixels && regionMs && *pixels > 0.0 && *regionMs > 0.0) {
                m.samples.mirrorPixels.push_back(*pixels);
                m.samples.regionSec.push_back(*regionMs / 1e3);
            }
            // Reading faces back for sending and uploading received ones is CPU the exchange
            // costs each node: part of keeping its map current, priced per face.
            const auto readbackMs = metricOf(n, metric::kExchangeReadbackMs);
            const auto uploadMs = metricOf(n, metric::kExchangeUploadMs);
            const auto received = metricOf(n, metric::kExchangeBytesReceived);
            if (faceBytes && *faceBytes > 0.0) {
                if (readbackMs && sent && *sent >= *faceBytes) {
                    m.samples.readbackSecPerFace.push_back(*readbackMs / 1e3 /
                                                           std::round(*sent / *faceBytes));
                }
                if (uploadMs && received && *received >= *faceBytes) {
                    m.samples.uploadSecPerFace.push_back(*uploadMs / 1e3 /
                                                         std::round(*received / *faceBytes));
                }
            }
            const double compute = regionMs.value_or(0.0) + genMs.value_or(0.0) +
                                   readbackMs.value_or(0.0) + uploadMs.value_or(0.0);
            if (regionMs || genMs || readbackMs || uploadMs) {
                s.computeMs.add(compute, "region + env + exchange readback/upload");
            }
            computeMax = std::max(computeMax, compute);
            work += compute;
            if (exchanged) {
                critical = std::max(critical.value_or(0.0), compute + *exchanged);
            }
        }
        if (const auto rate = relayRate(frame)) {
            m.samples.relayRate.push_back(*rate);
        }
        m.frameComputeMaxMs.push_back(computeMax);
        m.frameWorkMs.push_back(work);
        // Communication is what the exchange adds to the slowest node's computation: counting
        // each node's exchange whole would count the producers' generation twice (broadcast's
        // five receivers wait through node 0's six faces).
        frameExchange.push_back(critical ? std::optional(std::max(0.0, *critical - computeMax))
                                         : std::nullopt);
    }
    // Once some frame of the run exchanged, one that did not (the environment unchanged, or
    // auto running a strategy that exchanges nothing) spent nothing on it: its 0 counts in
    // the medians. A run none of whose frames did keeps no exchange time (not measured).
    if (std::any_of(frameExchange.begin(), frameExchange.end(),
                    [](const auto& x) { return x.has_value(); })) {
        for (const auto& x : frameExchange) {
            m.frameExchangeMaxMs.push_back(x.value_or(0.0));
        }
    }
    // Cluster-wide fallbacks for the prediction inputs, each stated.
    std::vector<double> allP, allN, allS;
    for (const NodeSeries& s : series) {
        if (auto v = s.p.measured().value) {
            allP.push_back(*v);
        }
        if (auto v = s.n.measured().value) {
            allN.push_back(*v);
        }
        if (auto v = s.s.measured().value) {
            allS.push_back(*v);
        }
    }
    const double faceBytesFromSettings = res2 * texelBytes;
    for (size_t i = 0; i < nodeCount; ++i) {
        const NodeSeries& s = series[i];
        NodeMeasurement nm;
        nm.linkRate = s.n.measured();
        nm.genRate = s.p.measured();
        nm.faceBytes = s.e.measured();
        nm.stencilRatio = s.s.measured();
        nm.efficiency = s.eff.measured();
        nm.mirrorPixels = s.pixels.measured();
        nm.regionFaces = s.faces.measured();
        nm.regionMs = s.regionMs.measured();
        nm.genMs = s.genMs.measured();
        nm.exchangeMs = s.exchangeMs.measured();
        const auto mirrors = s.mirrors.measured().value;
        nm.showsMirror =
            mirrors ? *mirrors > 0.0
                    : nm.efficiency.value.value_or(0.0) > 0.0 || nm.genMs.value.value_or(0.0) > 0.0;
        if (!s.computeMs.values.empty()) {
            nm.computeMsMedian = median(s.computeMs.values);
            nm.computeMsP95 = quantile(s.computeMs.values, 0.95);
        }
        if (!s.exchangeMs.values.empty()) {
            nm.exchangeMsP95 = quantile(s.exchangeMs.values, 0.95);
        }
        ModelInputs in;
        in.nodes = stats.nodeCount;
        in.linkRate = nm.linkRate.value.value_or(allN.empty() ? kAssumedLinkRate : median(allN));
        in.genRate = nm.genRate.value.value_or(allP.empty() ? 0.0 : median(allP));
        in.faceBytes = nm.faceBytes.value.value_or(faceBytesFromSettings);
        // The run's texel (64 or 32 bits) against an 8-bit stencil, when the node did not say.
        in.stencilRatio = nm.stencilRatio.value.value_or(allS.empty() ? texelBytes : median(allS));
        in.efficiency = std::clamp(nm.efficiency.value.value_or(0.0), 0.0, 1.0);
        in.mirrorPixels = nm.mirrorPixels.value.value_or(0.0);
        in.renewedFraction = s.renewed.measured().value.value_or(1.0);
        in.renewedFaceShare = s.renewedFaces.measured().value.value_or(1.0);
        in.regionFaces = static_cast<int>(std::lround(nm.regionFaces.value.value_or(kFaces)));
        in.showsMirror = nm.showsMirror;
        // In a region run a median of 0 is the pass's measured cost: it was skipped (view and
        // mirrors unchanged), and the paper's stencil term would price a pass that never ran. In
        // any other run the pass does not run at all, so its 0 says nothing about its cost.
        if (nm.showsMirror && nm.regionMs.value &&
            (*nm.regionMs.value > 0.0 || strategy == EnvStrategy::Region)) {
            in.regionSec = *nm.regionMs.value / 1e3;
        }
        if (strategy == EnvStrategy::Region && nm.showsMirror && nm.genMs.value) {
            in.regionGenSec = *nm.genMs.value / 1e3;
        }
        // The shares as measured where all six are, finite and positive (normalised against
        // rounding); else even, as the paper's E/P per face.
        std::array<double, kCubeFaces> shares{};
        double shareSum = 0.0;
        bool sharesOk = true;
        for (size_t face = 0; face < shares.size(); ++face) {
            const auto v = s.faceShare[face].measured().value;
            sharesOk = sharesOk && v && std::isfinite(*v) && *v > 0.0;
            shares[face] = v.value_or(0.0);
            shareSum += shares[face];
        }
        if (sharesOk && shareSum > 0.0) {
            for (size_t face = 0; face < shares.size(); ++face) {
                in.faceShare[face] = shares[face] / shareSum;
            }
        }
        m.inputs.push_back(in);
        m.nodes.push_back(std::move(nm));
    }
    if (allN.empty()) {
        std::ostringstream a;
        a << "N not measured (no exchange metrics): assumed " << kAssumedLinkRate
          << " B/s (100 Mbit/s)";
        m.assumptions.push_back(a.str());
    }
    if (allP.empty()) {
        m.assumptions.push_back("P not measured (no frame generated environment texels): "
                                "no prediction can be made");
    } else if (allP.size() < nodeCount) {
        m.assumptions.push_back("P on nodes that generated nothing: the median of the others");
    }
    double maxE = 0.0;
    for (const NodeMeasurement& n : m.nodes) {
        maxE = std::max(maxE, n.efficiency.value.value_or(0.0));
    }
    // Below this the run rendered mostly partial faces: its P includes per-face and stencil
    // costs spread over few texels, and whole-face strategies are extrapolated far from it.
    constexpr double kPartialFaces = 0.5;
    const bool wholeFaceP = std::any_of(series.begin(), series.end(), [](const NodeSeries& s) {
        return s.p.source == metric::kEnvWholeFaceRate;
    });
    if (!allP.empty() && !wholeFaceP && maxE > 0.0 && maxE < kPartialFaces) {
        std::ostringstream a;
        a << "P measured on partial faces (e <= " << maxE
          << "): predictions for whole-face strategies extrapolate P from region texels and "
             "include their fixed costs per texel; a run of that strategy measures them";
        m.assumptions.push_back(a.str());
    }
    if (std::none_of(m.nodes.begin(), m.nodes.end(),
                     [](const NodeMeasurement& n) { return n.faceBytes.value.has_value(); })) {
        m.assumptions.push_back("E not reported (env.face_bytes): res^2 * 8 B (RGBA16F) from "
                                "the render settings");
    }
    if (allS.empty()) {
        m.assumptions.push_back("s not reported (env.s): 8 (64-bit RGBA16F texel / 8-bit "
                                "stencil)");
    }
    return m;
}

namespace {

bool canPredict(const RunMeasurement& m) {
    return !m.inputs.empty() && std::all_of(m.inputs.begin(), m.inputs.end(),
                                            [](const ModelInputs& in) { return in.genRate > 0.0; });
}

double bytesPerTexelOf(const RunMeasurement& m) {
    const double res2 = static_cast<double>(m.envResolution) * m.envResolution;
    return m.inputs.front().faceBytes / res2;
}

} // namespace

EnvStrategy strategyForFrame(const RunStats& soFar, int envResolution, StrategyChooser& chooser,
                             display::EnvFormat format, double linkRateBound) {
    SPECULUM_CHECK(linkRateBound >= 0.0) << "strategyForFrame: link rate bound " << linkRateBound;
    const EnvStrategy current = chooser.current().value_or(EnvStrategy::Region);
    // Only frames that ran the current strategy, past its first (shader compilation, first
    // maps): inputs measured under one strategy are what the model can trust.
    RunStats window = soFar;
    window.frames.clear();
    for (std::size_t k = 0; k < soFar.frames.size(); ++k) {
        const FrameStats& f = soFar.frames[k];
        const bool ranCurrent = f.autoStrategy.value_or(EnvStrategy::Region) == current;
        const bool afterSwitch =
            k > 0 && soFar.frames[k - 1].autoStrategy.value_or(EnvStrategy::Region) == current;
        if (ranCurrent && afterSwitch) {
            window.frames.push_back(f);
        }
    }
    if (window.frames.size() > kAutoWindowFrames) {
        window.frames.erase(window.frames.begin(),
                            window.frames.end() - static_cast<std::ptrdiff_t>(kAutoWindowFrames));
    }
    // A strategy's first frame is left out of its medians (first maps), but an exchange's
    // communication then is what it will be every frame: on that alone, an exchange whose
    // first frame already costs more than kAutoAbandonRatio times the best strategy measured
    // is left at once (over a link too slow for it, each frame waits exchange_timeout_ms).
    bool firstOnly = false;
    if (window.frames.empty()) {
        if (!display::exchangesFaces(current) || soFar.frames.empty() ||
            soFar.frames.back().autoStrategy.value_or(EnvStrategy::Region) != current) {
            return current;
        }
        window.frames.push_back(soFar.frames.back());
        firstOnly = true;
    }
    // measureModelInputs leaves the first frame out only when it is frame 0.
    RunMeasurement m = measureModelInputs(window, current, envResolution, format);
    if (!canPredict(m)) {
        return current;
    }
    const double commSec = m.frameExchangeMaxMs.empty() ? 0.0 : median(m.frameExchangeMaxMs) / 1e3;
    const std::optional<double> computeSec = m.frameComputeMaxMs.empty()
                                                 ? std::nullopt
                                                 : std::optional(median(m.frameComputeMaxMs) / 1e3);
    if (firstOnly || window.frames.size() < kAutoSettleFrames) {
        const auto other = chooser.cheapestMeasuredBesides(current);
        const double now = commSec + (firstOnly ? 0.0 : computeSec.value_or(0.0));
        if (!other || !(now > kAutoAbandonRatio * *other)) {
            return current;
        }
    }
    const bool linkMeasured = std::any_of(
        m.nodes.begin(), m.nodes.end(), [](const auto& n) { return n.linkRate.value.has_value(); });
    if (!linkMeasured) {
        // An unshaped link with nothing measured on it: as good as free (a face's time at
        // this rate is below a nanosecond), so only computation decides whether to try it.
        constexpr double kFreeLinkRate = 1e15;
        for (ModelInputs& in : m.inputs) {
            in.linkRate = linkRateBound > 0.0 ? linkRateBound : kFreeLinkRate;
        }
    }
    if (computeSec) {
        chooser.remember(current, commSec, *computeSec);
    }
    const double bpt = bytesPerTexelOf(m);
    return chooseStrategy(m.inputs, fitRefinedTerms(m.samples, m.inputs.front(), bpt), bpt,
                          chooser);
}

// ---- Reports --------------------------------------------------------------------------------

namespace {

std::string num(std::optional<double> v, int precision = 3) {
    if (!v) {
        return "not measured";
    }
    std::ostringstream o;
    o << std::setprecision(precision) << std::defaultfloat << *v;
    return o.str();
}

std::string ms(double sec) {
    std::ostringstream o;
    o << std::fixed << std::setprecision(2) << sec * 1e3;
    return o.str();
}

struct AllPredictions {
    int nodes = 0;
    std::vector<Prediction> paper, refined;
    std::vector<Prediction> parallelLinks; // refined, the relay's copies in parallel
};

AllPredictions predictAll(const RunMeasurement& m, const std::vector<ModelInputs>& inputs,
                          const RefinedTerms& terms) {
    AllPredictions a;
    a.nodes = static_cast<int>(inputs.size());
    for (EnvStrategy s : kCostedStrategies) {
        a.paper.push_back(predictPaper(s, inputs));
        a.refined.push_back(predictRefined(s, inputs, terms, bytesPerTexelOf(m)));
        RefinedTerms parallel = terms;
        parallel.relay = RelayTopology::PerLink;
        a.parallelLinks.push_back(predictRefined(s, inputs, parallel, bytesPerTexelOf(m)));
    }
    return a;
}

// The node counts the report predicts for: the measured M, the benchmark's sweep, and the
// extrapolation points.
std::vector<int> predictionNodeCounts(int measured) {
    std::vector<int> counts{2, 4, 6, 8, 24, 96};
    if (std::find(counts.begin(), counts.end(), measured) == counts.end()) {
        counts.push_back(measured);
        std::sort(counts.begin(), counts.end());
    }
    return counts;
}

struct Summary {
    std::optional<double> computeMedianMs, computeP95Ms, exchangeMedianMs, exchangeP95Ms,
        workMedianMs;
};

Summary summarise(const RunMeasurement& m) {
    Summary s;
    if (!m.frameComputeMaxMs.empty()) {
        s.computeMedianMs = median(m.frameComputeMaxMs);
        s.computeP95Ms = quantile(m.frameComputeMaxMs, 0.95);
        s.workMedianMs = median(m.frameWorkMs);
    }
    if (!m.frameExchangeMaxMs.empty()) {
        s.exchangeMedianMs = median(m.frameExchangeMaxMs);
        s.exchangeP95Ms = quantile(m.frameExchangeMaxMs, 0.95);
    } else if (!display::exchangesFaces(m.strategy)) {
        s.exchangeMedianMs = s.exchangeP95Ms = 0.0; // nothing is exchanged by construction
    }
    return s;
}

const char* name(EnvStrategy s) {
    return display::envStrategyName(s);
}

} // namespace

void writeModelReport(const RunMeasurement& m, std::ostream& out) {
    out << "# Cost model (Koike §5.2) for this run\n\n"
        << "Strategy that ran: **" << name(m.strategy) << "**, " << m.nodeCount
        << " nodes, cube faces " << m.envResolution << "², medians over " << m.framesUsed
        << " frames (frame 0 left out when there are more). Times are the CPU times "
           "the nodes report (region pass + generation, + face readback / upload when the "
           "exchange reports them, which the refined model prices per face), communication "
           "what the exchange's wall time adds to the slowest node's computation (per frame, "
           "the most any node's compute + exchange took, less the slowest compute).\n\n";
    out << "## Inputs per node\n\n"
        << "| node | mirror | N B/s | P B/s | E B | s | e | mirror px | region faces | region "
           "ms | gen ms | exchange ms |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (size_t i = 0; i < m.nodes.size(); ++i) {
        const NodeMeasurement& n = m.nodes[i];
        out << "| " << i << " | " << (n.showsMirror ? "yes" : "no") << " | "
            << num(n.linkRate.value) << " | " << num(n.genRate.value) << " | "
            << num(n.faceBytes.value) << " | " << num(n.stencilRatio.value) << " | "
            << num(n.efficiency.value, 4) << " | " << num(n.mirrorPixels.value) << " | "
            << num(n.regionFaces.value) << " | " << num(n.regionMs.value) << " | "
            << num(n.genMs.value) << " | " << num(n.exchangeMs.value) << " |\n";
    }
    std::map<std::string, std::string> sources;
    for (const NodeMeasurement& n : m.nodes) {
        for (const auto& [key, meas] : {std::pair{"N", &n.linkRate},
                                        {"P", &n.genRate},
                                        {"E", &n.faceBytes},
                                        {"s", &n.stencilRatio},
                                        {"e", &n.efficiency},
                                        {"mirror px", &n.mirrorPixels},
                                        {"region ms", &n.regionMs},
                                        {"gen ms", &n.genMs},
                                        {"exchange ms", &n.exchangeMs}}) {
            if (!meas->source.empty()) {
                sources[key] = meas->source;
            }
        }
    }
    out << "\nSources:";
    for (const auto& [k, v] : sources) {
        out << " " << k << " = " << v << ";";
    }
    out << "\n";
    for (const std::string& a : m.assumptions) {
        out << "\n- Assumed: " << a;
    }
    out << "\n\n";
    if (!canPredict(m)) {
        out << "No predictions: P (face generation rate) was measured on no node.\n";
        return;
    }
    const RefinedTerms terms = fitRefinedTerms(m.samples, m.inputs.front(), bytesPerTexelOf(m));
    out << "## Refined model terms\n\n"
        << "- region pass = " << ms(terms.regionA) << " ms + " << terms.regionB * 1e6
        << " µs per mirror pixel: " << terms.regionNote << "\n"
        << "- generation = " << ms(terms.faceSec) << " ms per face + " << terms.texelSec * 1e9
        << " ns per texel: " << terms.genNote << "\n"
        << "- exchange: faces relayed through the master over unicast TCP, store-and-forward "
           "per face, one token bucket per link and direction at N; the master's copies go out "
           "one after another (its relay runs on one thread) at its measured egress rate: "
        << terms.relayNote
        << "; `refined_parallel_links` in model.csv: the copies in parallel, each link at N\n"
        << "- the exchange on the nodes' CPU: " << terms.exchangeCpuNote << "\n";
    {
        std::ostringstream shares;
        shares << std::fixed << std::setprecision(3);
        for (double v : m.inputs.front().faceShare) {
            shares << " " << v;
        }
        out << "- split: each producer at its faces' shares of a whole map's generation (node 0's "
               "env.face_share.*, faces +X..-Z:"
            << shares.str() << "; even, 0.167 each, where not measured)\n\n";
    }
    const Summary s = summarise(m);
    const AllPredictions at = predictAll(m, m.inputs, terms);
    const auto pick = cheapest(at.refined);
    out << "## Measured vs predicted (" << name(m.strategy) << ")\n\n";
    if (m.strategy == EnvStrategy::Auto) {
        out << "auto ran: measured below, predictions per strategy in the next table.\n\n";
    }
    out << "| | comm ms median | comm ms p95 | compute ms median (slowest node) | compute ms "
           "p95 | work ms (sum) |\n|---|---|---|---|---|---|\n"
        << "| measured | " << num(s.exchangeMedianMs) << " | " << num(s.exchangeP95Ms) << " | "
        << num(s.computeMedianMs) << " | " << num(s.computeP95Ms) << " | " << num(s.workMedianMs)
        << " |\n";
    if (m.strategy != EnvStrategy::Auto) {
        const auto idx = static_cast<size_t>(
            std::find(kCostedStrategies.begin(), kCostedStrategies.end(), m.strategy) -
            kCostedStrategies.begin());
        for (const auto& [label, p] :
             {std::pair{"paper", &at.paper[idx]}, {"refined", &at.refined[idx]}}) {
            out << "| " << label << " | " << ms(p->commSec) << " | | " << ms(p->computeMaxSec)
                << " | | " << ms(p->workSec) << " |\n";
        }
    }
    out << "\n## Predictions for every strategy (ms per frame; cluster = comm + slowest node's "
           "compute)\n\n"
        << "| nodes | strategy | paper comm | paper compute | paper cluster | refined comm | "
           "refined compute | refined cluster | refined work |\n"
        << "|---|---|---|---|---|---|---|---|---|\n";
    for (int count : predictionNodeCounts(m.nodeCount)) {
        const auto inputs = count == m.nodeCount ? m.inputs : extrapolateNodes(m.inputs, count);
        const AllPredictions a = predictAll(m, inputs, terms);
        for (size_t k = 0; k < kCostedStrategies.size(); ++k) {
            out << "| " << count << (count == m.nodeCount ? " (measured)" : "") << " | "
                << name(kCostedStrategies[k]) << " | " << ms(a.paper[k].commSec) << " | "
                << ms(a.paper[k].computeMaxSec) << " | " << ms(a.paper[k].clusterSec()) << " | "
                << ms(a.refined[k].commSec) << " | " << ms(a.refined[k].computeMaxSec) << " | "
                << ms(a.refined[k].clusterSec()) << " | " << ms(a.refined[k].workSec) << " |\n";
        }
    }
    out << "\nauto would run **" << name(pick)
        << "** (cheapest refined cluster time at the measured inputs).\n\n"
        << "What grows with M: broadcast's and split's relay (per-link shaping: constant in M "
           "up to M = 6, split's then 7E/N; one shared master egress: (M-1) 6E/N); split's "
           "per-node generation shrinks as ceil(6/M)·E and stays E for M > 6; local's work grows "
           "as M·6E/P while its time stays 6E/P; region and local_mirror_tiles work grow with "
           "the tiles that show the mirror, each tile's e and mirror pixels shrink as the tiles "
           "get smaller.\n";
}

void writeModelCsv(const RunMeasurement& m, std::ostream& out) {
    out << "kind,strategy,nodes,comm_ms,comm_p95_ms,compute_ms,compute_p95_ms,cluster_ms,"
           "work_ms,ran,auto_pick,fitted,e_max\n";
    const Summary s = summarise(m);
    const auto opt = [](std::optional<double> v) {
        if (!v) {
            return std::string();
        }
        std::ostringstream o;
        o << std::setprecision(6) << *v;
        return o.str();
    };
    const std::string ran = name(m.strategy);
    std::string autoPick;
    std::optional<RefinedTerms> terms;
    if (canPredict(m)) {
        terms = fitRefinedTerms(m.samples, m.inputs.front(), bytesPerTexelOf(m));
        autoPick = name(cheapest(predictAll(m, m.inputs, *terms).refined));
    }
    std::optional<double> eMax; // the largest e any node measured: what the e sweep varies
    for (const NodeMeasurement& n : m.nodes) {
        if (n.efficiency.value) {
            eMax = std::max(eMax.value_or(0.0), *n.efficiency.value);
        }
    }
    std::optional<double> cluster;
    if (s.computeMedianMs) {
        cluster = *s.computeMedianMs + s.exchangeMedianMs.value_or(0.0);
    }
    out << "measured," << ran << "," << m.nodeCount << "," << opt(s.exchangeMedianMs) << ","
        << opt(s.exchangeP95Ms) << "," << opt(s.computeMedianMs) << "," << opt(s.computeP95Ms)
        << "," << opt(cluster) << "," << opt(s.workMedianMs) << "," << ran << "," << autoPick
        << ",," << opt(eMax) << "\n";
    if (!terms) {
        return;
    }
    const std::string fitted =
        std::string(terms->regionFitted ? "region" : "") + (terms->genFitted ? "+gen" : "");
    for (int count : predictionNodeCounts(m.nodeCount)) {
        const auto inputs = count == m.nodeCount ? m.inputs : extrapolateNodes(m.inputs, count);
        const AllPredictions a = predictAll(m, inputs, *terms);
        for (size_t k = 0; k < kCostedStrategies.size(); ++k) {
            // refined_parallel_links: the same model with the relay's copies in parallel, for
            // the extrapolation plots (what direct links or a threaded relay would cost).
            for (const auto& [kind, p] : {std::pair{"paper", &a.paper[k]},
                                          {"refined", &a.refined[k]},
                                          {"refined_parallel_links", &a.parallelLinks[k]}}) {
                out << kind << "," << name(kCostedStrategies[k]) << "," << count << ","
                    << opt(p->commSec * 1e3) << ",," << opt(p->computeMaxSec * 1e3) << ",,"
                    << opt(p->clusterSec() * 1e3) << "," << opt(p->workSec * 1e3) << "," << ran
                    << "," << autoPick << "," << (std::string(kind) == "paper" ? "" : fitted)
                    << ",\n";
            }
        }
    }
}

} // namespace speculum::master

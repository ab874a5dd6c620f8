// The cost model (Koike §5.2): the paper's formulas against hand-computed values, the refined
// model's fits recovering known terms from noisy synthetic frames, the relay's topology, the
// inputs measured from synthetic FRAME_DONE metrics, and the `auto` chooser's hysteresis.
//
// Tolerances:
//  - kExact 1e-12 s: the formulas are a handful of double operations on values of order 1e-2 s
//    (~1e-17 error); 1e-12 catches any wrong factor while not depending on operation order.
//  - Fit recovery: the synthetic noise is Gaussian with sigma 50 µs over 200 points spread over
//    a 2e5-pixel range; the slope's standard error is then ~sigma / (range/sqrt(12) * sqrt(200))
//    ~ 6e-11 s/px, so 5e-10 s/px (~8 sigma) never fails by chance and still catches a fit 1 %
//    off the true 5e-8. The intercept's standard error is ~7 µs; 50 µs is ~7 sigma.

#include "speculum/common/check.h"
#include "speculum/common/statistics.h"
#include "speculum/master/cost_model.h"
#include "speculum/protocol/metric_names.h"

#include <gtest/gtest.h>

#include <functional>
#include <random>
#include <sstream>

using namespace speculum;
using namespace speculum::master;
namespace metric = speculum::protocol::metric;

namespace {

constexpr double kExact = 1e-12;

// The concrete inputs of the brief: a 256² RGBA16F face, 100 Mbit/s, 50 MB/s generation, s = 8.
ModelInputs paperInputs(double e) {
    ModelInputs in;
    in.faceBytes = 256.0 * 256.0 * 8.0; // 524288 B
    in.linkRate = 12.5e6;
    in.genRate = 50e6;
    in.stencilRatio = 8.0;
    in.efficiency = e;
    in.nodes = 6;
    return in;
}

// Six tiles of the paper's inputs, none showing the mirror (tests then put it on some).
std::vector<ModelInputs> sixTilesWithoutMirror() {
    std::vector<ModelInputs> six(6, paperInputs(0.0));
    for (ModelInputs& in : six) {
        in.showsMirror = false;
    }
    return six;
}

std::vector<Prediction> allRefined(const std::vector<ModelInputs>& nodes, const RefinedTerms& t) {
    std::vector<Prediction> ps;
    for (EnvStrategy s : kCostedStrategies) {
        ps.push_back(predictRefined(s, nodes, t, kEnvBytesPerTexel));
    }
    return ps;
}

} // namespace

TEST(CostModelTest, PaperFormulasMatchHandComputedValues) {
    const ModelInputs in = paperInputs(0.25);
    // 6E = 3145728 B: over N 0.25165824 s, over P 0.06291456 s; E/P = 0.01048576 s.
    EXPECT_NEAR(paperBroadcast(in).commSec, 0.25165824, kExact);
    EXPECT_NEAR(paperBroadcast(in).computeSec, 0.06291456, kExact);
    EXPECT_NEAR(paperSplit(in).commSec, 0.25165824, kExact);
    EXPECT_NEAR(paperSplit(in).computeSec, 0.01048576, kExact);
    EXPECT_EQ(paperLocal(in).commSec, 0.0);
    EXPECT_NEAR(paperLocal(in).computeSec, 0.06291456, kExact);
    // (6E/8 + 6E) / P * 0.25 = 3538944 / 50e6 * 0.25.
    EXPECT_EQ(paperRegion(in).commSec, 0.0);
    EXPECT_NEAR(paperRegion(in).computeSec, 0.01769472, kExact);
}

TEST(CostModelTest, RegionAtEfficiencyZeroIsFreeAndAtOneCostsMoreThanLocal) {
    EXPECT_EQ(paperRegion(paperInputs(0.0)).totalSec(), 0.0);
    const ModelInputs full = paperInputs(1.0);
    // (1/s + 1) 6E/P = 1.125 * 0.06291456.
    EXPECT_NEAR(paperRegion(full).computeSec, 0.07077888, kExact);
    EXPECT_GT(paperRegion(full).totalSec(), paperLocal(full).totalSec());
}

TEST(CostModelTest, LocalMirrorTilesCostsOnlyWhereTheMirrorShows) {
    ModelInputs in = paperInputs(0.5);
    EXPECT_NEAR(paperLocalMirrorTiles(in).computeSec, paperLocal(in).computeSec, kExact);
    in.showsMirror = false;
    EXPECT_EQ(paperLocalMirrorTiles(in).totalSec(), 0.0);
    // The paper's local counts every node, mirror or not.
    EXPECT_NEAR(paperLocal(in).computeSec, 0.06291456, kExact);
}

TEST(CostModelTest, ContractViolations) {
    ModelInputs in = paperInputs(0.5);
    EXPECT_THROW(paperCost(EnvStrategy::Auto, in), ContractViolation);
    in.linkRate = 0.0;
    EXPECT_THROW(paperBroadcast(in), ContractViolation);
    in = paperInputs(1.5);
    EXPECT_THROW(paperRegion(in), ContractViolation);
}

TEST(CostModelTest, PaperFormulasDoNotDependOnNodeCount) {
    // As printed: the cluster prediction is the slowest node's per-node cost, whatever M.
    std::vector<ModelInputs> two(2, paperInputs(0.5)), nine(9, paperInputs(0.5));
    for (auto* nodes : {&two, &nine}) {
        for (ModelInputs& in : *nodes) {
            in.nodes = static_cast<int>(nodes->size());
        }
        const Prediction p = predictPaper(EnvStrategy::Split, *nodes);
        EXPECT_NEAR(p.clusterSec(), 0.25165824 + 0.01048576, kExact);
    }
    // Work: every node under local, only six face owners under split.
    EXPECT_NEAR(predictPaper(EnvStrategy::Local, nine).workSec, 9 * 0.06291456, kExact);
    EXPECT_NEAR(predictPaper(EnvStrategy::Split, nine).workSec, 6 * 0.01048576, kExact);
}

TEST(CostModelTest, SplitFacesPerNode) {
    EXPECT_EQ(splitFaces(0, 2), 3);
    EXPECT_EQ(splitFaces(0, 4), 2);
    EXPECT_EQ(splitFaces(3, 4), 1);
    EXPECT_EQ(splitFaces(5, 6), 1);
    EXPECT_EQ(splitFaces(6, 8), 0);
    EXPECT_EQ(splitFaces(0, 1), 6);
    EXPECT_THROW(splitFaces(8, 8), ContractViolation);
}

TEST(CostModelTest, RefinedRelayFollowsTheTopology) {
    const ModelInputs in = paperInputs(0.5);
    const double face = in.faceBytes / in.linkRate;
    RefinedTerms t;
    t.texelSec = 1e-8;
    t.relay = RelayTopology::PerLink;
    std::vector<ModelInputs> six(6, in);
    // Per link, split at M = 6: the first face one hop, then five more on each downlink = 6E/N,
    // the paper's term.
    EXPECT_NEAR(predictRefined(EnvStrategy::Split, six, t, 8.0).commSec, 6 * face, kExact);
    // Broadcast: all six up through one link, the last one a face time later at the others.
    EXPECT_NEAR(predictRefined(EnvStrategy::Broadcast, six, t, 8.0).commSec, 7 * face, kExact);
    // Nine nodes, split: three own no face and receive all six.
    std::vector<ModelInputs> nine(9, in);
    EXPECT_NEAR(predictRefined(EnvStrategy::Split, nine, t, 8.0).commSec, 7 * face, kExact);
    // One shared master egress (the default: the relay forwards one node after another):
    // 6 (M-1) face copies one after another.
    t.relay = RefinedTerms{}.relay;
    EXPECT_EQ(t.relay, RelayTopology::SharedEgress);
    EXPECT_NEAR(predictRefined(EnvStrategy::Broadcast, six, t, 8.0).commSec, 31 * face, kExact);
    EXPECT_NEAR(predictRefined(EnvStrategy::Split, nine, t, 8.0).commSec, 49 * face, kExact);
    // Strategies that exchange nothing.
    EXPECT_EQ(predictRefined(EnvStrategy::Local, six, t, 8.0).commSec, 0.0);
    EXPECT_EQ(predictRefined(EnvStrategy::Region, six, t, 8.0).commSec, 0.0);
}

// On unshaped links the relay thread, not a link, bounds the exchange: with its measured egress
// the master's 6 (M-1) copies take 6 (M-1) E / R, after the first face's hop at N.
TEST(CostModelTest, RefinedRelayAtTheMastersMeasuredEgressRate) {
    const ModelInputs in = paperInputs(0.5); // E = 524288 B, N = 12.5 MB/s
    const double face = in.faceBytes / in.linkRate;
    RefinedTerms t;
    t.texelSec = 1e-8;
    t.relayRate = 4.0 * in.linkRate; // the relay writes four times faster than a link carries
    std::vector<ModelInputs> six(6, in);
    // Broadcast, shared egress: the uplink's six faces (6 face) against the hop plus 30 copies
    // at R (1 + 30 / 4 = 8.5 face): the relay bounds it.
    EXPECT_NEAR(predictRefined(EnvStrategy::Broadcast, six, t, 8.0).commSec, 8.5 * face, kExact);
    // Split: one face up per node, then the 30 copies at R.
    EXPECT_NEAR(predictRefined(EnvStrategy::Split, six, t, 8.0).commSec, 8.5 * face, kExact);
    // A relay faster than the uplink's backlog: broadcast's six faces up set the time.
    t.relayRate = 100.0 * in.linkRate;
    EXPECT_NEAR(predictRefined(EnvStrategy::Broadcast, six, t, 8.0).commSec, 6.0 * face, kExact);
    EXPECT_NEAR(predictRefined(EnvStrategy::Split, six, t, 8.0).commSec, 1.3 * face, kExact);
    // Parallel links (a writer per link): each downlink's five faces at N, whatever the one
    // relay thread was measured at.
    t.relay = RelayTopology::PerLink;
    t.relayRate = 2.0 * in.linkRate;
    EXPECT_NEAR(predictRefined(EnvStrategy::Split, six, t, 8.0).commSec, 6.0 * face, kExact);
    // Measured from the frames that relayed, as a median, and said so in the terms.
    FitSamples samples;
    samples.relayRate = {3e8, 1e8, 2e8};
    const RefinedTerms fitted = fitRefinedTerms(samples, in, 8.0);
    EXPECT_DOUBLE_EQ(fitted.relayRate, 2e8);
    EXPECT_NE(fitted.relayNote.find("200 MB/s over 3 frames"), std::string::npos)
        << fitted.relayNote;
    const RefinedTerms unmeasured = fitRefinedTerms(FitSamples{}, in, 8.0);
    EXPECT_EQ(unmeasured.relayRate, 0.0);
    EXPECT_NE(unmeasured.relayNote.find("not measured"), std::string::npos);
}

TEST(CostModelTest, RefinedComputeWithNodeCount) {
    ModelInputs in = paperInputs(0.5);
    RefinedTerms t;
    t.faceSec = 1e-3;
    t.texelSec = 2e-8;
    t.genFitted = true;
    const double texels = 256.0 * 256.0;
    const double oneFace = t.faceSec + t.texelSec * texels;
    for (int m : {2, 4, 6, 8}) {
        std::vector<ModelInputs> nodes(static_cast<size_t>(m), in);
        const Prediction split = predictRefined(EnvStrategy::Split, nodes, t, 8.0);
        const int maxFaces = (6 + m - 1) / m; // ceil(6 / M), 1 beyond six nodes
        EXPECT_NEAR(split.computeMaxSec, maxFaces * oneFace, kExact) << m << " nodes";
        EXPECT_NEAR(split.workSec, 6 * oneFace, kExact) << m << " nodes";
        const Prediction local = predictRefined(EnvStrategy::Local, nodes, t, 8.0);
        EXPECT_NEAR(local.computeMaxSec, 6 * oneFace, kExact);
        EXPECT_NEAR(local.workSec, m * 6 * oneFace, kExact);
    }
    // Region: a + b pixels + faces + e 6 res² texels, on mirror tiles only.
    t.regionA = 2e-3;
    t.regionB = 5e-8;
    t.regionFitted = true;
    in.mirrorPixels = 1e5;
    in.regionFaces = 3;
    std::vector<ModelInputs> nodes{in, in};
    nodes[1].showsMirror = false;
    const Prediction region = predictRefined(EnvStrategy::Region, nodes, t, 8.0);
    const double expected = 2e-3 + 5e-8 * 1e5 + 3 * 1e-3 + 2e-8 * 0.5 * 6 * texels;
    EXPECT_NEAR(region.computeMaxSec, expected, kExact);
    EXPECT_NEAR(region.workSec, expected, kExact);
}

TEST(CostModelTest, RegionFitRecoversKnownTermsFromNoisyPoints) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> pixels(1e4, 2e5);
    std::normal_distribution<double> noise(0.0, 50e-6);
    FitSamples samples;
    for (int i = 0; i < 200; ++i) {
        const double px = pixels(rng);
        samples.mirrorPixels.push_back(px);
        samples.regionSec.push_back(2e-3 + 5e-8 * px + noise(rng));
    }
    auto fit = fitLine(samples.mirrorPixels, samples.regionSec);
    ASSERT_TRUE(fit) << fit.error().message;
    EXPECT_NEAR(fit->b, 5e-8, 5e-10);
    EXPECT_NEAR(fit->a, 2e-3, 50e-6);
    EXPECT_NEAR(fit->rmsResidual, 50e-6, 10e-6);
    const RefinedTerms t = fitRefinedTerms(samples, paperInputs(0.5), 8.0);
    EXPECT_TRUE(t.regionFitted);
    EXPECT_NEAR(t.regionB, 5e-8, 5e-10);
}

TEST(CostModelTest, GenerationFitSeparatesPerFaceFromPerTexelCost) {
    std::mt19937 rng(11);
    std::uniform_int_distribution<int> faces(1, 6);
    std::uniform_real_distribution<double> fill(0.05, 1.0);
    std::normal_distribution<double> noise(0.0, 50e-6);
    FitSamples samples;
    for (int i = 0; i < 200; ++i) {
        const double f = faces(rng);
        const double texels = f * 65536.0 * fill(rng);
        samples.faces.push_back(f);
        samples.texels.push_back(texels);
        samples.genSec.push_back(1e-3 * f + 2e-8 * texels + noise(rng));
    }
    const RefinedTerms t = fitRefinedTerms(samples, paperInputs(0.5), 8.0);
    ASSERT_TRUE(t.genFitted) << t.genNote;
    // Per-face: standard error ~ sigma / sqrt(200 * var(faces)) ~ 2 µs; 30 µs is ~15 sigma.
    EXPECT_NEAR(t.faceSec, 1e-3, 30e-6);
    // Per-texel: ~ sigma / (texel spread ~2e4 * sqrt(200)) ~ 2e-10; 2e-9 is 10 % of 2e-8.
    EXPECT_NEAR(t.texelSec, 2e-8, 2e-9);
}

TEST(CostModelTest, GenerationWithOneFaceCountFitsTheInterceptAsPerFaceCost) {
    // Every node-frame rendered six faces (the usual region run): faces and texels cannot be
    // fitted apart, but a + b texels can, and a is six faces' fixed cost.
    FitSamples samples;
    for (int i = 0; i < 20; ++i) {
        const double texels = 5e3 + 2e4 * i;
        samples.faces.push_back(6.0);
        samples.texels.push_back(texels);
        samples.genSec.push_back(6 * 1e-3 + 2e-8 * texels);
    }
    const RefinedTerms t = fitRefinedTerms(samples, paperInputs(0.5), 8.0);
    ASSERT_TRUE(t.genFitted) << t.genNote;
    EXPECT_NEAR(t.faceSec, 1e-3, 1e-9); // noise-free: exact to rounding
    EXPECT_NEAR(t.texelSec, 2e-8, 1e-14);
}

TEST(CostModelTest, UnfittedRegionPassUsesTheNodesMeasuredMedian) {
    ModelInputs in = paperInputs(0.5);
    RefinedTerms t; // regionFitted false
    t.texelSec = 1e-8;
    t.genFitted = true;
    in.regionFaces = 6;
    std::vector<ModelInputs> nodes{in};
    const double gen = t.texelSec * 0.5 * 6 * 65536.0;
    // Nothing measured: the paper's stencil term 6E/s/P e.
    EXPECT_NEAR(predictRefined(EnvStrategy::Region, nodes, t, 8.0).computeMaxSec,
                6 * in.faceBytes / 8.0 / 50e6 * 0.5 + gen, kExact);
    nodes[0].regionSec = 4e-3;
    EXPECT_NEAR(predictRefined(EnvStrategy::Region, nodes, t, 8.0).computeMaxSec, 4e-3 + gen,
                kExact);
}

// No generation fit (a local_mirror_tiles run: one tile renders the same six faces every frame):
// each node at its own P, as the paper's formulas do, not node 0's for all.
TEST(CostModelTest, UnfittedGenerationPricesEachNodeAtItsOwnP) {
    std::vector<ModelInputs> nodes = sixTilesWithoutMirror();
    nodes[0].genRate = 80e6; // the node the fallback's report rate comes from
    nodes[4].showsMirror = true;
    nodes[4].genRate = 40e6;
    const RefinedTerms t = fitRefinedTerms(FitSamples{}, nodes[0], 8.0);
    ASSERT_FALSE(t.genFitted);
    const double sixFaces = 6 * 256.0 * 256.0 * 8.0;
    EXPECT_NEAR(predictRefined(EnvStrategy::LocalMirrorTiles, nodes, t, 8.0).computeMaxSec,
                sixFaces / 40e6, kExact);
    EXPECT_NEAR(predictRefined(EnvStrategy::LocalMirrorTiles, nodes, t, 8.0).computeMaxSec,
                predictPaper(EnvStrategy::LocalMirrorTiles, nodes).computeMaxSec, kExact);
    // Every node renders under local: the slowest P sets the cluster, the sum the work.
    const Prediction local = predictRefined(EnvStrategy::Local, nodes, t, 8.0);
    EXPECT_NEAR(local.computeMaxSec, sixFaces / 40e6, kExact);
    EXPECT_NEAR(local.workSec, sixFaces / 80e6 + sixFaces / 40e6 + 4 * sixFaces / 50e6, kExact);
}

TEST(CostModelTest, FitsFallBackToThePaperWithTooFewOrDegeneratePoints) {
    FitSamples two;
    two.mirrorPixels = {1e4, 2e4};
    two.regionSec = {1e-3, 2e-3};
    two.faces = {6, 6};
    two.texels = {3e5, 3e5};
    two.genSec = {0.01, 0.01};
    auto line = fitLine(two.mirrorPixels, two.regionSec);
    ASSERT_FALSE(line);
    EXPECT_NE(line.error().message.find("CostModel::fitLine"), std::string::npos);
    const ModelInputs in = paperInputs(0.5);
    const RefinedTerms t = fitRefinedTerms(two, in, 8.0);
    EXPECT_FALSE(t.regionFitted);
    EXPECT_FALSE(t.genFitted);
    EXPECT_NE(t.regionNote.find("paper"), std::string::npos) << t.regionNote;
    EXPECT_NE(t.genNote.find("paper"), std::string::npos) << t.genNote;
    // Paper fallback: 1/P per texel byte, no per-face cost.
    EXPECT_NEAR(t.texelSec, 8.0 / 50e6, kExact);
    EXPECT_EQ(t.faceSec, 0.0);
    // The fallback's region prediction is the paper's: (6E/s + 6E)/P e.
    std::vector<ModelInputs> one{in};
    EXPECT_NEAR(predictRefined(EnvStrategy::Region, one, t, 8.0).clusterSec(),
                paperRegion(in).totalSec(), kExact);

    // Many points but all at one x, or faces proportional to texels: nothing to separate.
    std::vector<double> x(10, 5e4), y(10, 3e-3), u(10), v(10), g(10, 0.01);
    for (int i = 0; i < 10; ++i) {
        u[static_cast<size_t>(i)] = 1 + i % 6;
        v[static_cast<size_t>(i)] = 65536.0 * (1 + i % 6);
    }
    EXPECT_FALSE(fitLine(x, y));
    auto degenerate = fitTwo(u, v, g);
    ASSERT_FALSE(degenerate);
    EXPECT_NE(degenerate.error().message.find("CostModel::fitTwo"), std::string::npos);
}

TEST(CostModelTest, ChooserPicksTheObviousWinner) {
    RefinedTerms t;
    t.faceSec = 1e-3;
    t.texelSec = 1e-7; // expensive environment: 6.5 ms a face
    t.regionFitted = true;
    t.regionA = 1e-3;
    t.regionB = 1e-8;
    // A thin disk: e 0.005 on one tile of six.
    std::vector<ModelInputs> nodes = sixTilesWithoutMirror();
    nodes[1].showsMirror = true;
    nodes[1].efficiency = 0.005;
    nodes[1].mirrorPixels = 2e4;
    nodes[1].regionFaces = 2;
    StrategyChooser chooser;
    EXPECT_EQ(chooseStrategy(nodes, t, kEnvBytesPerTexel, chooser), EnvStrategy::Region);

    // A mirror on every tile at e = 1 with an unlimited network: the six-way split wins.
    for (ModelInputs& in : nodes) {
        in.showsMirror = true;
        in.efficiency = 1.0;
        in.mirrorPixels = 3e5;
        in.regionFaces = 6;
        in.linkRate = 1e13;
    }
    EXPECT_EQ(cheapest(allRefined(nodes, t)), EnvStrategy::Split);
}

// A strategy measured while it ran is priced at its measurement: the region method measured at
// 5 ms beats local predicted at 9 ms although the model, from inputs that cannot show its
// incremental savings, predicts region at 50 ms; and a measured loser loses.
TEST(CostModelTest, CheapestBreaksATieInClusterTimeByWork) {
    // Only one tile shows the mirror: local and local_mirror_tiles wait for the same node, but
    // local makes five more nodes render six faces each.
    std::vector<ModelInputs> nodes = sixTilesWithoutMirror();
    nodes[4].showsMirror = true;
    nodes[4].efficiency = 1.0;
    RefinedTerms t;
    t.faceSec = 1e-3;
    t.texelSec = 2e-8;
    const std::vector<Prediction> ps = allRefined(nodes, t);
    auto of = [&](EnvStrategy s) {
        return *std::find_if(ps.begin(), ps.end(), [&](const auto& p) { return p.strategy == s; });
    };
    ASSERT_DOUBLE_EQ(of(EnvStrategy::Local).clusterSec(),
                     of(EnvStrategy::LocalMirrorTiles).clusterSec());
    ASSERT_GT(of(EnvStrategy::Local).workSec, of(EnvStrategy::LocalMirrorTiles).workSec);
    std::vector<Prediction> two{of(EnvStrategy::Local), of(EnvStrategy::LocalMirrorTiles)};
    EXPECT_EQ(cheapest(two), EnvStrategy::LocalMirrorTiles);
    std::swap(two[0], two[1]);
    EXPECT_EQ(cheapest(two), EnvStrategy::LocalMirrorTiles);
}

// auto measured local_mirror_tiles at 8.6 ms a frame and predicts local at 7.4 (the bench's gen
// sweep, links unlimited): local renders on the mirror tile what local_mirror_tiles does, so the
// prediction is noise, and local is never the pick over it.
TEST(CostModelTest, LocalNeverBeatsLocalMirrorTiles) {
    Prediction local, mirrorTiles, region;
    local.strategy = EnvStrategy::Local;
    local.computeMaxSec = 7.4e-3;
    local.workSec = 44e-3;
    mirrorTiles.strategy = EnvStrategy::LocalMirrorTiles;
    mirrorTiles.computeMaxSec = 8.6e-3; // measured: no work figure
    region.strategy = EnvStrategy::Region;
    region.computeMaxSec = 11.2e-3;
    EXPECT_EQ(cheapest({local, mirrorTiles, region}), EnvStrategy::LocalMirrorTiles);
    EXPECT_EQ(cheapest({region, local, mirrorTiles}), EnvStrategy::LocalMirrorTiles);
    // Both measured, equal to the digit: still not local.
    local.computeMaxSec = 8.6e-3;
    local.workSec = 0.0;
    EXPECT_EQ(cheapest({local, mirrorTiles}), EnvStrategy::LocalMirrorTiles);
    // Whatever else is cheaper still wins.
    region.computeMaxSec = 3e-3;
    EXPECT_EQ(cheapest({local, mirrorTiles, region}), EnvStrategy::Region);
    // Without local_mirror_tiles among the candidates local is priced as it is.
    EXPECT_EQ(cheapest({local, Prediction{EnvStrategy::Split, 0.0, 9e-3}}), EnvStrategy::Local);
}

TEST(CostModelTest, ChooserPrefersWhatItMeasuredToWhatItPredicts) {
    auto predictions = [](double regionSec, double mirrorTilesSec) {
        std::vector<Prediction> ps;
        for (EnvStrategy s : kCostedStrategies) {
            Prediction p;
            p.strategy = s;
            p.computeMaxSec = s == EnvStrategy::Region             ? regionSec
                              : s == EnvStrategy::LocalMirrorTiles ? mirrorTilesSec
                                                                   : 1.0;
            ps.push_back(p);
        }
        return ps;
    };
    StrategyChooser predicted;
    EXPECT_EQ(predicted.choose(predictions(0.050, 0.009)), EnvStrategy::LocalMirrorTiles);
    StrategyChooser measured;
    measured.remember(EnvStrategy::Region, 0.0, 0.005);
    EXPECT_EQ(measured.choose(predictions(0.050, 0.009)), EnvStrategy::Region);
    StrategyChooser slow;
    slow.remember(EnvStrategy::Region, 0.0, 0.020);
    EXPECT_EQ(slow.choose(predictions(0.004, 0.009)), EnvStrategy::LocalMirrorTiles);
}

TEST(CostModelTest, ChooserDoesNotFlipUnderOnePercentNoise) {
    // Region and local_mirror_tiles within 0.5 % of each other: the first decision stands under
    // 1 % noise.
    std::vector<Prediction> base;
    for (EnvStrategy s : kCostedStrategies) {
        Prediction p;
        p.strategy = s;
        p.computeMaxSec = s == EnvStrategy::Region             ? 0.0300
                          : s == EnvStrategy::LocalMirrorTiles ? 0.0301
                                                               : 0.2;
        base.push_back(p);
    }
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> jitter(-0.01, 0.01);
    StrategyChooser chooser;
    const EnvStrategy first = chooser.choose(base);
    for (int frame = 0; frame < 500; ++frame) {
        std::vector<Prediction> noisy = base;
        for (Prediction& p : noisy) {
            p.computeMaxSec *= 1.0 + jitter(rng);
        }
        EXPECT_EQ(chooser.choose(noisy), first) << "frame " << frame;
    }
    EXPECT_EQ(chooser.decisions(), 1);

    // A real change (region doubles) re-decides at once.
    std::vector<Prediction> changed = base;
    for (Prediction& p : changed) {
        if (p.strategy == EnvStrategy::Region) {
            p.computeMaxSec = 0.06;
        }
    }
    EXPECT_EQ(chooser.choose(changed), EnvStrategy::LocalMirrorTiles);
    EXPECT_EQ(chooser.decisions(), 2);
    EXPECT_THROW(chooser.choose({}), ContractViolation);
}

TEST(CostModelTest, ExtrapolationSpreadsTheMirrorOverMoreTiles) {
    std::vector<ModelInputs> six = sixTilesWithoutMirror();
    six[1].showsMirror = six[4].showsMirror = true;
    six[1].efficiency = 0.6;
    six[4].efficiency = 0.3;
    six[1].mirrorPixels = 2e5;
    six[4].mirrorPixels = 1e5;
    const auto big = extrapolateNodes(six, 24);
    ASSERT_EQ(big.size(), 24u);
    int mirrorTiles = 0;
    for (const ModelInputs& in : big) {
        mirrorTiles += in.showsMirror ? 1 : 0;
        EXPECT_EQ(in.nodes, 24);
        EXPECT_LE(in.mirrorPixels, 2e5 / 4 + 1e-9);
        EXPECT_GE(in.efficiency, in.showsMirror ? 0.3 : 0.0); // floored at the least measured e
    }
    EXPECT_EQ(mirrorTiles, 8); // a third of the tiles, as measured
}

TEST(CostModelTest, RegionPaysThePerFaceCostOnlyForTheFacesAFrameDraws) {
    // A region of 5 faces of which a frame redraws one (the others' texels still valid): a
    // fitted 1 ms per face and nothing per texel must price 1 ms of generation, not 5.
    ModelInputs in = paperInputs(0.3);
    in.regionFaces = 5;
    in.renewedFaceShare = 0.2;
    in.regionSec = 0.0;
    RefinedTerms terms;
    terms.faceSec = 1e-3;
    terms.texelSec = 0.0;
    terms.genFitted = true;
    const Prediction p = predictRefined(EnvStrategy::Region, {in}, terms, 8.0);
    EXPECT_NEAR(p.computeMaxSec, 1e-3, 1e-12);
    in.renewedFaceShare = 1.0; // a whole regeneration draws every region face
    EXPECT_NEAR(predictRefined(EnvStrategy::Region, {in}, terms, 8.0).computeMaxSec, 5e-3, 1e-12);
}

TEST(CostModelTest, ExtrapolationKeepsTheMirrorTilesOwnRegionMeasurements) {
    // Tile 4 shows the mirror and renews a tenth of its region a frame; tile 0, whose rates the
    // first extrapolated tile borrows, measured no region work at all.
    std::vector<ModelInputs> six = sixTilesWithoutMirror();
    ModelInputs& mirror = six[4];
    mirror.showsMirror = true;
    mirror.efficiency = 0.4;
    mirror.mirrorPixels = 3e5;
    mirror.renewedFraction = 0.1;
    mirror.renewedFaceShare = 0.4;
    mirror.regionSec = 0.002;
    mirror.regionGenSec = 0.001;
    for (int count : {2, 4, 12}) {
        const auto out = extrapolateNodes(six, count);
        ASSERT_FALSE(out.empty());
        const ModelInputs& first = out.front();
        ASSERT_TRUE(first.showsMirror) << count;
        EXPECT_DOUBLE_EQ(first.renewedFraction, 0.1) << count;
        EXPECT_DOUBLE_EQ(first.renewedFaceShare, 0.4) << count;
        ASSERT_TRUE(first.regionSec && first.regionGenSec) << count;
        const double shrink = std::min(1.0, 6.0 / count);
        EXPECT_NEAR(*first.regionSec, 0.002 * shrink, 1e-12) << count;
        EXPECT_NEAR(*first.regionGenSec, 0.001 * first.efficiency / 0.4, 1e-12) << count;
        for (size_t i = 1; i < out.size(); ++i) {
            if (!out[i].showsMirror) {
                EXPECT_FALSE(out[i].regionGenSec) << count;
                EXPECT_DOUBLE_EQ(out[i].renewedFraction, 1.0) << count;
            }
        }
    }
}

namespace {

NodeFrameStats nodeFrame(double e, double pixels, double regionMs, double texels, double genMs,
                         bool withFaceBytes) {
    NodeFrameStats n;
    n.metrics = {{metric::kEnvE, e},
                 {metric::kEnvFacesSkipped, 2.0},
                 {metric::kEnvMirrors, 1.0},
                 {metric::kRegionMirrorPixels, pixels},
                 {metric::kRegionCpuMs, regionMs},
                 {metric::kEnvRenderedTexels, texels},
                 {metric::kEnvCpuMs, genMs}};
    if (withFaceBytes) {
        n.metrics.emplace_back(metric::kEnvFaceBytes, 256.0 * 256.0 * 8.0);
    }
    return n;
}

// A run of `frames` frames numbered from 0, whose nodes report what `nodesOf(frame)` returns.
RunStats runOf(int nodeCount, int frames,
               const std::function<std::vector<NodeFrameStats>(int)>& nodesOf) {
    RunStats stats;
    stats.nodeCount = nodeCount;
    for (int f = 0; f < frames; ++f) {
        FrameStats fs;
        fs.frame = static_cast<std::uint64_t>(f);
        fs.nodes = nodesOf(f);
        stats.frames.push_back(fs);
    }
    return stats;
}

} // namespace

TEST(CostModelTest, MeasuresInputsFromFrameDoneMetrics) {
    RunStats stats;
    stats.nodeCount = 2;
    for (int f = 0; f < 4; ++f) {
        FrameStats fs;
        fs.frame = static_cast<std::uint64_t>(f);
        // Frame 0 is ten times slower (first map, compiles): left out of the medians.
        const double k = f == 0 ? 10.0 : 1.0;
        fs.nodes.push_back(nodeFrame(0.4, 1e5 + f * 1e4, k * (3.0 + f * 0.5), 1e5, k * 8.0, true));
        NodeFrameStats none; // a tile without mirror: no env metric at all
        none.passMs = {{"region", 0.0}, {"env", 0.0}};
        none.notes = {{"region", "no mirror in this tile"}};
        fs.nodes.push_back(none);
        stats.frames.push_back(fs);
    }
    const RunMeasurement m = measureModelInputs(stats, EnvStrategy::Region, 256);
    EXPECT_EQ(m.framesUsed, 3);
    ASSERT_EQ(m.nodes.size(), 2u);
    const NodeMeasurement& a = m.nodes[0];
    EXPECT_TRUE(a.showsMirror);
    EXPECT_DOUBLE_EQ(*a.efficiency.value, 0.4);
    EXPECT_DOUBLE_EQ(*a.regionMs.value, 4.0); // 3.5, 4.0, 4.5
    EXPECT_DOUBLE_EQ(*a.genMs.value, 8.0);
    EXPECT_DOUBLE_EQ(*a.regionFaces.value, 4.0);
    // P = 1e5 texels * 8 B / 8 ms = 1e8 B/s.
    EXPECT_NEAR(*a.genRate.value, 1e8, 1e-3);
    EXPECT_FALSE(a.linkRate.value) << "no exchange metric: not measured, not 0";
    EXPECT_FALSE(a.exchangeMs.value);
    EXPECT_FALSE(a.stencilRatio.value);
    const NodeMeasurement& b = m.nodes[1];
    EXPECT_FALSE(b.showsMirror);
    EXPECT_FALSE(b.efficiency.value);
    EXPECT_FALSE(b.mirrorPixels.value);
    EXPECT_DOUBLE_EQ(*b.regionMs.value, 0.0); // skipped pass: measured as costing nothing
    // Fallbacks are stated, not hidden.
    bool saysN = false;
    for (const std::string& s : m.assumptions) {
        saysN |= s.find("N not measured") != std::string::npos;
    }
    EXPECT_TRUE(saysN);
    EXPECT_EQ(m.samples.regionSec.size(), 3u);
    ASSERT_EQ(m.frameComputeMaxMs.size(), 3u);
    EXPECT_DOUBLE_EQ(m.frameComputeMaxMs[0], 3.5 + 8.0);

    std::ostringstream md, csv;
    writeModelReport(m, md);
    writeModelCsv(m, csv);
    EXPECT_NE(md.str().find("not measured"), std::string::npos);
    EXPECT_NE(md.str().find("| 96 | region |"), std::string::npos) << md.str();
    EXPECT_NE(csv.str().find("measured,region,2,0,0,"), std::string::npos) << csv.str();
    EXPECT_NE(csv.str().find("refined,split,24,"), std::string::npos);
}

TEST(CostModelTest, StrategyForFrameFollowsTheRunningMedians) {
    StrategyChooser chooser;
    RunStats stats;
    stats.nodeCount = 2;
    EXPECT_EQ(strategyForFrame(stats, 256, chooser), EnvStrategy::Region) << "nothing measured";
    // A thin-disk-like run: one mirror tile, e 0.005, the region pass and generation cheap.
    for (int f = 0; f < 40; ++f) {
        FrameStats fs;
        fs.frame = static_cast<std::uint64_t>(f);
        fs.nodes.push_back(nodeFrame(0.005, 2e4 + 100.0 * f, 2.0 + 0.01 * f, 2e3, 1.5, true));
        fs.nodes.push_back(NodeFrameStats{});
        stats.frames.push_back(fs);
        EXPECT_EQ(strategyForFrame(stats, 256, chooser), EnvStrategy::Region) << "frame " << f;
    }
    EXPECT_EQ(chooser.decisions(), 1) << "steady inputs: decided once";
}

namespace {

// Six nodes, the mirror on node 0 renewing half its map every frame (a moving mirror and a dear
// environment): under the region method 3 faces' texels in 300 ms there, nothing elsewhere; under
// split one face in 100 ms on each node, then an exchange of `exchangeMs` (one face of 512 KiB
// sent); under the whole-map strategies 600 ms on the nodes that render.
FrameStats autoFrame(std::uint64_t f, EnvStrategy ran, double exchangeMs) {
    FrameStats fs;
    fs.frame = f;
    fs.autoStrategy = ran;
    for (int n = 0; n < 6; ++n) {
        switch (ran) {
        case EnvStrategy::Region:
            fs.nodes.push_back(n == 0 ? nodeFrame(0.5, 3e5, 2.0, 3 * 65536.0, 300.0, true)
                                      : NodeFrameStats{});
            break;
        case EnvStrategy::Split:
        case EnvStrategy::Broadcast: {
            NodeFrameStats s = nodeFrame(0.5, 3e5, 0.0, 65536.0, 100.0, true);
            s.metrics.push_back({metric::kExchangeBytesSent, 256.0 * 256.0 * 8.0});
            s.metrics.push_back({metric::kExchangeSendMs, exchangeMs});
            s.metrics.push_back({metric::kExchangeWaitMs, 0.0});
            fs.nodes.push_back(s);
            break;
        }
        default:
            fs.nodes.push_back(n == 0 || ran == EnvStrategy::Local
                                   ? nodeFrame(0.5, 3e5, 0.0, 6 * 65536.0, 600.0, true)
                                   : NodeFrameStats{});
        }
    }
    return fs;
}

// The strategies auto runs over `frames` frames when split's exchange takes `exchangeMs`.
std::vector<EnvStrategy> autoRun(int frames, double exchangeMs, double linkRateBound) {
    StrategyChooser chooser;
    RunStats stats;
    stats.nodeCount = 6;
    std::vector<EnvStrategy> ran;
    for (int f = 0; f < frames; ++f) {
        const EnvStrategy s =
            strategyForFrame(stats, 256, chooser, display::EnvFormat::Rgba16F, linkRateBound);
        ran.push_back(s);
        stats.frames.push_back(autoFrame(static_cast<std::uint64_t>(f), s, exchangeMs));
    }
    return ran;
}

} // namespace

TEST(CostModelTest, AutoTriesAnUnmeasuredExchangeOnlyWhereItsComputationWouldWin) {
    // Unshaped links, nothing exchanged yet: split's 100 ms of computation beats the region's
    // 300, so auto tries it; a fast exchange (50 ms) keeps it.
    const auto fast = autoRun(30, 50.0, 0.0);
    EXPECT_EQ(fast.front(), EnvStrategy::Region);
    const auto firstSplit = std::find(fast.begin(), fast.end(), EnvStrategy::Split);
    ASSERT_NE(firstSplit, fast.end()) << "auto never tried split";
    EXPECT_LE(firstSplit - fast.begin(), 5) << "tried once the region's frames settled";
    EXPECT_TRUE(std::all_of(firstSplit, fast.end(), [](auto s) { return s == EnvStrategy::Split; }))
        << "a measured 150 ms against 302 ms: split stays";

    // A slow exchange (1 s): split is measured dearer on its first frame and auto goes back,
    // and does not try it again, its measurement standing for it.
    const auto slow = autoRun(40, 1000.0, 0.0);
    const auto tried = std::find(slow.begin(), slow.end(), EnvStrategy::Split);
    ASSERT_NE(tried, slow.end());
    const auto back = std::find(tried, slow.end(), EnvStrategy::Region);
    ASSERT_NE(back, slow.end()) << "auto stayed on a split measured at 1.1 s";
    EXPECT_EQ(back - tried, 1) << "split, its exchange alone 1 s against the region's measured "
                                  "302 ms, is left after its first frame";
    EXPECT_TRUE(std::all_of(back, slow.end(), [](auto s) { return s == EnvStrategy::Region; }))
        << "split tried again after its measurement";

    // Links shaped to 10 Mbit/s: relaying five faces to each node takes >= 2 s, so split is
    // never tried.
    const auto shaped = autoRun(30, 2500.0, 1.25e6);
    EXPECT_TRUE(
        std::all_of(shaped.begin(), shaped.end(), [](auto s) { return s == EnvStrategy::Region; }));
}

TEST(CostModelTest, FramesThatExchangeNothingCostNoCommunication) {
    // auto's run: three region frames, two of split (its trial), three of region again. The
    // run's communication is that of its frames: 0 in six of eight, not the trial's median.
    RunStats stats;
    stats.nodeCount = 6;
    const EnvStrategy ran[] = {EnvStrategy::Region, EnvStrategy::Region, EnvStrategy::Region,
                               EnvStrategy::Split,  EnvStrategy::Split,  EnvStrategy::Region,
                               EnvStrategy::Region, EnvStrategy::Region, EnvStrategy::Region};
    for (std::uint64_t f = 0; f < std::size(ran); ++f) {
        stats.frames.push_back(autoFrame(f, ran[f], 80.0));
    }
    const RunMeasurement m = measureModelInputs(stats, EnvStrategy::Auto, 256);
    ASSERT_EQ(m.frameExchangeMaxMs.size(), 8u) << "one per frame after the first";
    EXPECT_DOUBLE_EQ(median(m.frameExchangeMaxMs), 0.0);
    EXPECT_DOUBLE_EQ(*std::max_element(m.frameExchangeMaxMs.begin(), m.frameExchangeMaxMs.end()),
                     80.0);
}

TEST(CostModelTest, MeasuresTheExchangeWhenNodesReportIt) {
    RunStats stats;
    stats.nodeCount = 2;
    for (int f = 0; f < 3; ++f) {
        FrameStats fs;
        fs.frame = static_cast<std::uint64_t>(f);
        for (int n = 0; n < 2; ++n) {
            NodeFrameStats s = nodeFrame(1.0, 1e5, 3.0, 6 * 65536.0, 12.0, true);
            // 3 MB in 250 ms: N = 12.5e6 B/s; 250 + 50 ms exchange; 2 + 1 ms readback/upload.
            s.metrics.push_back({metric::kExchangeBytesSent, 3.125e6});
            s.metrics.push_back({metric::kExchangeSendMs, 250.0});
            s.metrics.push_back({metric::kExchangeWaitMs, 50.0});
            s.metrics.push_back({metric::kExchangeReadbackMs, 2.0});
            s.metrics.push_back({metric::kExchangeUploadMs, 1.0});
            fs.nodes.push_back(s);
        }
        // The master wrote 3 MB of copies in 100 ms (frame 1), 150 ms (frame 2); frame 0, left
        // out, at another rate.
        fs.relayBytes = 3000000;
        fs.relayMs = f == 0 ? 1000.0 : 50.0 + 50.0 * f;
        stats.frames.push_back(fs);
    }
    const RunMeasurement m = measureModelInputs(stats, EnvStrategy::Broadcast, 256);
    ASSERT_EQ(m.samples.relayRate.size(), 2u);
    EXPECT_DOUBLE_EQ(m.samples.relayRate[0], 3e7);
    EXPECT_DOUBLE_EQ(m.samples.relayRate[1], 2e7);
    ASSERT_EQ(m.nodes.size(), 2u);
    EXPECT_NEAR(*m.nodes[0].linkRate.value, 12.5e6, 1e-3);
    EXPECT_DOUBLE_EQ(*m.nodes[0].exchangeMs.value, 300.0);
    EXPECT_DOUBLE_EQ(*m.nodes[0].computeMsMedian, 3.0 + 12.0 + 2.0 + 1.0);
    EXPECT_DOUBLE_EQ(m.inputs[0].linkRate, 12.5e6);
    for (const std::string& a : m.assumptions) {
        EXPECT_EQ(a.find("N not measured"), std::string::npos) << a;
    }
    std::ostringstream csv;
    writeModelCsv(m, csv);
    EXPECT_NE(csv.str().find("measured,broadcast,2,300,300,18,18,318,36,"), std::string::npos)
        << csv.str();
}

// Broadcast: node 0 generates for 15 ms and sends for 5; node 1 generates nothing and waits 40 ms
// from the frame's start, through node 0's generation. The exchange adds 25 ms to the slowest
// node's 15, not 40.
TEST(CostModelTest, CommunicationIsWhatTheExchangeAddsToTheSlowestComputation) {
    const RunStats stats = runOf(2, 3, [](int) {
        NodeFrameStats producer = nodeFrame(1.0, 1e5, 0.0, 6 * 65536.0, 15.0, true);
        producer.metrics.push_back({metric::kExchangeBytesSent, 3.125e6});
        producer.metrics.push_back({metric::kExchangeSendMs, 5.0});
        NodeFrameStats receiver;
        receiver.metrics.push_back({metric::kExchangeWaitMs, 40.0});
        return std::vector<NodeFrameStats>{producer, receiver};
    });
    const RunMeasurement m = measureModelInputs(stats, EnvStrategy::Broadcast, 256);
    ASSERT_EQ(m.frameExchangeMaxMs.size(), 2u);
    EXPECT_DOUBLE_EQ(m.frameExchangeMaxMs[0], 25.0);
    EXPECT_DOUBLE_EQ(m.frameComputeMaxMs[0], 15.0);
    EXPECT_DOUBLE_EQ(*m.nodes[1].exchangeMs.value, 40.0); // per node: its own wall time
}

// The master's relay rate has one home: the stats line and the cost model read the same figure,
// and a run that relayed nothing prints no relay line.
TEST(CostModelTest, RelayRateIsPrintedOnlyForRunsThatRelayed) {
    RunStats stats;
    stats.nodeCount = 1;
    FrameStats quiet;
    quiet.nodes.resize(1);
    stats.frames = {quiet};
    EXPECT_FALSE(relayRate(quiet));
    std::ostringstream none;
    printTable(stats, none);
    EXPECT_EQ(none.str().find("master relay:"), std::string::npos) << none.str();
    FrameStats relayed = quiet;
    relayed.frame = 1;
    relayed.relayBytes = 2000000;
    relayed.relayMs = 4.0;
    ASSERT_TRUE(relayRate(relayed));
    EXPECT_DOUBLE_EQ(*relayRate(relayed), 5e8);
    stats.frames.push_back(relayed);
    std::ostringstream some;
    printTable(stats, some);
    EXPECT_NE(some.str().find("master relay: 1 frames relayed faces, median 2.00 MB of copies in "
                              "4.00 ms of the relay thread's wall time, 500.00 MB/s"),
              std::string::npos)
        << some.str();
}

// A region run whose pass was skipped in every frame (a static view: only a moving object's cells
// are renewed) measured the pass at 0: the refined model prices it at 0, not at the paper's
// stencil term; a run of another strategy, where the pass never runs, leaves it unmeasured.
TEST(CostModelTest, ARegionPassSkippedInEveryFrameCostsNothing) {
    const RunStats stats = runOf(1, 4, [](int) {
        return std::vector<NodeFrameStats>{nodeFrame(1.0, 0.0, 0.0, 10752.0, 15.0, true)};
    });
    const RunMeasurement region = measureModelInputs(stats, EnvStrategy::Region, 256);
    ASSERT_EQ(region.inputs.size(), 1u);
    ASSERT_TRUE(region.inputs[0].regionSec);
    EXPECT_DOUBLE_EQ(*region.inputs[0].regionSec, 0.0);
    const RefinedTerms terms = fitRefinedTerms(region.samples, region.inputs[0], 8.0);
    const Prediction p = predictRefined(EnvStrategy::Region, region.inputs, terms, 8.0);
    EXPECT_NEAR(p.computeMaxSec, 15e-3, 1e-12) << "the measured generation alone";
    const RunMeasurement local = measureModelInputs(stats, EnvStrategy::Local, 256);
    ASSERT_EQ(local.inputs.size(), 1u);
    EXPECT_FALSE(local.inputs[0].regionSec);
}

// Faces do not cost alike (one holding a dense mesh took 0.725 of the assets scene's map): under
// split the producer of the dearest face is the slowest node. The shares come from the nodes'
// env.face_share.* metrics, normalised; incomplete or invalid ones leave the paper's even split.
TEST(CostModelTest, SplitsSlowestProducerDrawsTheDearestFace) {
    std::vector<ModelInputs> nodes(6, paperInputs(0.0));
    const RefinedTerms t = fitRefinedTerms(FitSamples{}, nodes[0], 8.0);
    const double wholeMap = 6 * 256.0 * 256.0 * 8.0 / 50e6;
    const Prediction even = predictRefined(EnvStrategy::Split, nodes, t, 8.0);
    EXPECT_NEAR(even.computeMaxSec, wholeMap / 6, kExact);
    EXPECT_NEAR(even.computeMaxSec, predictPaper(EnvStrategy::Split, nodes).computeMaxSec, kExact);
    for (ModelInputs& in : nodes) {
        in.faceShare = {0.05, 0.75, 0.05, 0.05, 0.05, 0.05};
    }
    const Prediction uneven = predictRefined(EnvStrategy::Split, nodes, t, 8.0);
    EXPECT_NEAR(uneven.computeMaxSec, 0.75 * wholeMap, kExact);
    EXPECT_NEAR(uneven.workSec, wholeMap, kExact) << "the six faces are one map";
    // Three nodes: node 1 draws faces 1 and 4.
    nodes.resize(3);
    EXPECT_NEAR(predictRefined(EnvStrategy::Split, nodes, t, 8.0).computeMaxSec, 0.8 * wholeMap,
                kExact);
    // Strategies that draw whole maps do not depend on the shares.
    EXPECT_NEAR(predictRefined(EnvStrategy::Local, nodes, t, 8.0).computeMaxSec, wholeMap, kExact);

    // From the metrics: shares summing to 2 are normalised; a NaN or a missing face leaves even.
    const auto runWith = [](const std::vector<std::pair<int, double>>& shares) {
        const RunStats stats = runOf(1, 3, [&](int) {
            NodeFrameStats n = nodeFrame(0.4, 1e5, 3.0, 1e5, 8.0, true);
            for (const auto& [face, v] : shares) {
                n.metrics.emplace_back(metric::kEnvFaceShare[static_cast<size_t>(face)], v);
            }
            return std::vector<NodeFrameStats>{n};
        });
        return measureModelInputs(stats, EnvStrategy::Split, 256).inputs.at(0).faceShare;
    };
    const auto measured = runWith({{0, 0.2}, {1, 1.0}, {2, 0.2}, {3, 0.2}, {4, 0.2}, {5, 0.2}});
    EXPECT_NEAR(measured[1], 0.5, 1e-12);
    EXPECT_NEAR(measured[0], 0.1, 1e-12);
    for (const auto& bad :
         {std::vector<std::pair<int, double>>{{0, 0.5}, {1, 0.5}},
          std::vector<std::pair<int, double>>{
              {0, std::nan("")}, {1, 0.2}, {2, 0.2}, {3, 0.2}, {4, 0.2}, {5, 0.2}}}) {
        for (double v : runWith(bad)) {
            EXPECT_DOUBLE_EQ(v, 1.0 / 6);
        }
    }
}

// The exchange costs the nodes CPU besides the wire: a producer reads back each face it sends, a
// receiver uploads each face it did not make. Both are measured per face
// (exchange.readback_cpu_ms over exchange.bytes_sent / E, upload likewise) and priced for the
// exchanging strategies only.
TEST(CostModelTest, ExchangesPayTheNodesReadBackAndUploadPerFace) {
    const double face = 256.0 * 256.0 * 8.0;
    const RunStats stats = runOf(2, 3, [&](int) {
        NodeFrameStats producer = nodeFrame(1.0, 1e5, 0.0, 6 * 65536.0, 15.0, true);
        producer.metrics.push_back({metric::kExchangeBytesSent, 6 * face + 600.0}); // + headers
        producer.metrics.push_back({metric::kExchangeSendMs, 5.0});
        producer.metrics.push_back({metric::kExchangeReadbackMs, 3.0});
        NodeFrameStats receiver = nodeFrame(1.0, 1e5, 0.0, 0.0, 0.0, true);
        receiver.metrics.push_back({metric::kExchangeBytesReceived, 6 * face});
        receiver.metrics.push_back({metric::kExchangeWaitMs, 40.0});
        receiver.metrics.push_back({metric::kExchangeUploadMs, 1.2});
        return std::vector<NodeFrameStats>{producer, receiver};
    });
    const RunMeasurement m = measureModelInputs(stats, EnvStrategy::Broadcast, 256);
    const RefinedTerms t = fitRefinedTerms(m.samples, m.inputs.at(0), 8.0);
    EXPECT_NEAR(t.readbackSecPerFace, 0.5e-3, 1e-12);
    EXPECT_NEAR(t.uploadSecPerFace, 0.2e-3, 1e-12);

    std::vector<ModelInputs> nodes(6, paperInputs(0.0));
    RefinedTerms none = fitRefinedTerms(FitSamples{}, nodes[0], 8.0);
    RefinedTerms with = none;
    with.readbackSecPerFace = 0.5e-3;
    with.uploadSecPerFace = 0.2e-3;
    const double oneFace = face / 50e6;
    // Split: every node sends its face and uploads the other five.
    EXPECT_NEAR(predictRefined(EnvStrategy::Split, nodes, with, 8.0).computeMaxSec,
                oneFace + 0.5e-3 + 5 * 0.2e-3, kExact);
    // Broadcast: the producer reads back six; the others upload six.
    const Prediction b = predictRefined(EnvStrategy::Broadcast, nodes, with, 8.0);
    EXPECT_NEAR(b.computeMaxSec, 6 * oneFace + 6 * 0.5e-3, kExact);
    EXPECT_NEAR(b.workSec - predictRefined(EnvStrategy::Broadcast, nodes, none, 8.0).workSec,
                6 * 0.5e-3 + 5 * 6 * 0.2e-3, kExact);
    // Nothing travels under the others.
    for (EnvStrategy s : {EnvStrategy::Local, EnvStrategy::LocalMirrorTiles}) {
        EXPECT_NEAR(predictRefined(s, nodes, with, 8.0).workSec,
                    predictRefined(s, nodes, none, 8.0).workSec, kExact);
    }
}

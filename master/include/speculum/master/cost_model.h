#pragma once
// The cost of keeping every node's cube environment map current (Koike §5.2), in two forms:
//   - the paper's four formulas exactly as printed (plus strategy 3 restricted to the tiles
//     that show the mirror), per node, communication and computation apart;
//   - a refined model of this implementation: region pass a + b * mirror pixels and generation
//     f * faces + t * texels, both fitted by least squares over a run's measured frames; faces
//     relayed through the master over unicast TCP links; cluster time = slowest node (the swap
//     barrier waits for it), cluster work = the sum over nodes.
// The master measures the inputs from FRAME_DONE metrics (measureModelInputs), writes model.md /
// model.csv next to stats.txt, and `auto` asks StrategyChooser which strategy to run. The
// formulas live only here: the benchmark script reads model.csv and never re-derives them.
//
// Threads: pure functions and value types; a StrategyChooser belongs to the thread that calls it.

#include "speculum/common/expected.h"
#include "speculum/display/render_settings.h"
#include "speculum/master/stats.h"

#include <array>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace speculum::master {

using display::EnvStrategy;

constexpr int kCubeFaces = 6;
// The strategies a cost is predicted for (Auto is a choice among these, not a cost).
constexpr std::array<EnvStrategy, 5> kCostedStrategies{
    EnvStrategy::Broadcast, EnvStrategy::Split, EnvStrategy::Local, EnvStrategy::LocalMirrorTiles,
    EnvStrategy::Region};

// One node's inputs, in SI units (bytes, bytes/s, seconds).
struct ModelInputs {
    double linkRate = 0.0;     // N: bytes/s of one link, per direction (node <-> master)
    double genRate = 0.0;      // P: bytes/s of face generation on this node
    double faceBytes = 0.0;    // E: bytes of one cube face
    double stencilRatio = 1.0; // s: pixel size / stencil size
    double efficiency = 0.0;   // e: region texels / (6 res^2), 0..1
    int nodes = 6;             // M
    // What the refined model needs besides the paper's symbols.
    double mirrorPixels = 0.0;    // mirror pixels the region pass examined on this tile
    int regionFaces = kCubeFaces; // faces holding region texels (6 - faces skipped)
    bool showsMirror = true;      // whether this node's tile shows a mirror
    // The region pass's measured median on this node, when measured: the refined model's
    // stand-in when the a + b * pixels fit has too few distinct points.
    std::optional<double> regionSec;
    // Share of the region's texels the region method renders in a frame (1: all of it, as the
    // paper's model assumes; measured: env.rendered_texels / env.marked_texels).
    double renewedFraction = 1.0;
    // Share of the region's faces drawn in a frame (1: every one, as a whole regeneration
    // draws them; measured: env.faces_rendered / (6 - env.faces_skipped)). A frame that renews a
    // few cells draws only their faces, and pays the per-face cost only for those.
    double renewedFaceShare = 1.0;
    // The region method's measured generation median on this node (region runs only): the
    // stand-in when the generation fit has too few distinct points.
    std::optional<double> regionGenSec;
    // Each face's share of a whole map's generation (env.face_share.*, timed at scene load;
    // even where not measured): split's producer of the dearest face is its slowest node.
    std::array<double, kCubeFaces> faceShare{1.0 / 6, 1.0 / 6, 1.0 / 6, 1.0 / 6, 1.0 / 6, 1.0 / 6};
};

// Seconds per frame for one node or the cluster: communication and computation apart, as the
// paper writes its formulas (first term, second term).
struct Cost {
    double commSec = 0.0;
    double computeSec = 0.0;
    double totalSec() const { return commSec + computeSec; }
};

// ---- The paper's formulas, exactly as printed (one node's cost) -------------------------------
Cost paperBroadcast(const ModelInputs& in);        // 6E/N + 6E/P
Cost paperSplit(const ModelInputs& in);            // 6E/N + E/P
Cost paperLocal(const ModelInputs& in);            // 0 + 6E/P
Cost paperLocalMirrorTiles(const ModelInputs& in); // 0 + 6E/P on mirror tiles, else 0
Cost paperRegion(const ModelInputs& in);           // 0 + (6E/s + 6E)/P * e
// One of the above by strategy; Auto is a contract violation.
Cost paperCost(EnvStrategy strategy, const ModelInputs& in);

// ---- Least squares ------------------------------------------------------------------------------
// y ~ a + b x over the points. Errors (CostModel::fitLine) when fewer than kMinFitPoints points
// or fewer than two distinct x: the caller then falls back to the paper's term and says so.
struct LineFit {
    double a = 0.0;
    double b = 0.0;
    int points = 0;
    double rmsResidual = 0.0;
};
constexpr int kMinFitPoints = 3;
Expected<LineFit> fitLine(const std::vector<double>& x, const std::vector<double>& y);
// y ~ f u + t v (no intercept: no faces and no texels cost nothing). Errors
// (CostModel::fitTwo) when fewer than kMinFitPoints points or (u, v) do not span two directions.
struct TwoFit {
    double f = 0.0;
    double t = 0.0;
    int points = 0;
    double rmsResidual = 0.0;
};
Expected<TwoFit> fitTwo(const std::vector<double>& u, const std::vector<double>& v,
                        const std::vector<double>& y);

// How the master's relay is shaped. Each link has its own token bucket per direction, but the
// master forwards on one thread, one node after another, so its M-1 copies of a face go out one
// after another at N (SharedEgress: as through one NIC; what the implementation does, and the
// default). PerLink: the M-1 copies in parallel, each at N (direct links, a threaded relay).
enum class RelayTopology { PerLink, SharedEgress };

// The refined model's fitted terms. Each says whether it came from a fit or fell back.
struct RefinedTerms {
    // Region pass seconds = regionA + regionB * mirror pixels.
    double regionA = 0.0;
    double regionB = 0.0;
    bool regionFitted = false;
    std::string regionNote; // why the fit fell back, or the fit's quality
    // Generation seconds = faceSec * faces + texelSec * texels.
    double faceSec = 0.0;
    double texelSec = 0.0;
    bool genFitted = false;
    std::string genNote;
    RelayTopology relay = RelayTopology::SharedEgress;
    // The master's measured egress, bytes/s of face copies (median over the frames that relayed):
    // whatever bounds it, the links' shaping or the relay thread's CPU (on localhost's unshaped
    // links the nodes' N measures the master's backlog, not a link). 0: not measured, the
    // copies go out at N.
    double relayRate = 0.0;
    std::string relayNote;
    // CPU seconds a node spends per face it reads back to send and per face it uploads from the
    // exchange (medians over the frames and nodes that did; 0 where none did): the exchange's
    // cost on the nodes' computation, besides the wire.
    double readbackSecPerFace = 0.0;
    double uploadSecPerFace = 0.0;
    std::string exchangeCpuNote;
};

// Samples the fits run over: one per node and frame in which the pass ran.
struct FitSamples {
    std::vector<double> mirrorPixels, regionSec; // region pass
    std::vector<double> faces, texels, genSec;   // generation
    std::vector<double> relayRate;               // per frame that relayed: master egress B/s
    // Per node and frame that sent / received faces: CPU seconds per face read back / uploaded.
    std::vector<double> readbackSecPerFace, uploadSecPerFace;
};

// Fits the terms; a fit without enough distinct points falls back and says so in the note:
// region pass: each node's measured median (ModelInputs::regionSec), else the paper's stencil
// term 6E/s/P * e; generation: when every frame rendered the same number of faces F (so faces
// and texels cannot be told apart), gen = a + b texels with a / F per face; else the paper's
// 1/P per texel byte, each node at its own P in predictions (texelSec = bytesPerTexel / P of
// `fallback` for the report, faceSec = 0); relay rate:
// the median of its samples, else 0 (the links' N); read-back and upload per face: the medians
// of theirs, else 0.
RefinedTerms fitRefinedTerms(const FitSamples& samples, const ModelInputs& fallback,
                             double bytesPerTexel);

// A predicted cost of one strategy for the whole cluster.
struct Prediction {
    EnvStrategy strategy = EnvStrategy::Local;
    double commSec = 0.0;       // the exchange, after generation (0 when nothing is sent)
    double computeMaxSec = 0.0; // the slowest node's region + generation
    double workSec = 0.0;       // region + generation summed over nodes
    double clusterSec() const { return commSec + computeMaxSec; } // what the barrier waits for
};

// The paper's formulas per node, cluster time = the slowest node's comm + compute.
Prediction predictPaper(EnvStrategy strategy, const std::vector<ModelInputs>& nodes);
// The refined model; `bytesPerTexel` turns E into texels per face.
Prediction predictRefined(EnvStrategy strategy, const std::vector<ModelInputs>& nodes,
                          const RefinedTerms& terms, double bytesPerTexel);

// The faces node `node` of `nodeCount` renders under split: faces j with j mod M == node, so a
// node beyond the sixth renders none and the slowest renders ceil(6 / M).
int splitFaces(int node, int nodeCount);

// The measured nodes re-spread over `nodeCount` tiles for extrapolation (M = 24, 96): the wall's
// pixels stay the same, so a mirror tile's mirror pixels and e shrink by measured M / new M
// (e floored at the smallest measured e: a region never shrinks below what one reflection needs),
// and the share of tiles showing a mirror stays as measured (at least one). N, P, E, s stay.
std::vector<ModelInputs> extrapolateNodes(const std::vector<ModelInputs>& measured, int nodeCount);

// ---- Choosing a strategy for `auto` ----------------------------------------------------------
// Picks the cheapest predicted strategy and keeps it until the predictions move: it re-decides
// only when some strategy's predicted cluster time changed by more than kRedecideFraction since
// the last decision, and then switches only if the new winner is cheaper than the current pick
// by more than kSwitchMargin. Frame-to-frame timing noise on llvmpipe is a few percent; 10 % and
// 5 % keep it from flipping on noise while a real change of scene or view (region doubling,
// mirror leaving a tile) still re-decides within a frame.
constexpr double kRedecideFraction = 0.10;
constexpr double kSwitchMargin = 0.05;
class StrategyChooser {
public:
    // `predictions` must hold every strategy of kCostedStrategies once (contract). A strategy
    // measured while it ran (remember()) is priced at that measurement instead: inputs taken
    // under one strategy cannot show another's savings (e.g. the region method's texels kept
    // from frame to frame), and a measurement beats a prediction.
    EnvStrategy choose(std::vector<Prediction> predictions);
    void remember(EnvStrategy strategy, double commSec, double computeMaxSec);
    // The cheapest cluster time measured for a strategy other than `strategy`, if any ran.
    std::optional<double> cheapestMeasuredBesides(EnvStrategy strategy) const;
    std::optional<EnvStrategy> current() const { return mCurrent; }
    int decisions() const { return mDecisions; }

private:
    std::optional<EnvStrategy> mCurrent;
    std::vector<Prediction> mAtDecision;
    std::vector<Prediction> mMeasured; // the last measurement of each strategy that ran
    int mDecisions = 0;
};
// The cheapest of `predictions` by cluster time, then by work; no hysteresis.
EnvStrategy cheapest(const std::vector<Prediction>& predictions);
// `auto`'s choice from the nodes' inputs: every strategy's refined prediction through `chooser`.
EnvStrategy chooseStrategy(const std::vector<ModelInputs>& nodes, const RefinedTerms& terms,
                           double bytesPerTexel, StrategyChooser& chooser);

// ---- Measured inputs from a run -----------------------------------------------------------------
// A per-node median over frames, or nothing when no frame reported it (never a 0 that pretends).
struct Measured {
    std::optional<double> value;
    std::string source; // the metric or pass it came from, for the report
};

struct NodeMeasurement {
    Measured linkRate;     // N = exchange.bytes_sent / exchange.send_ms
    Measured genRate;      // P = rendered texels * bytes/texel / env.cpu_ms
    Measured faceBytes;    // E = env.face_bytes
    Measured stencilRatio; // s = env.s
    Measured efficiency;   // e = env.e
    Measured mirrorPixels; // region.mirror_pixels
    Measured regionFaces;  // 6 - env.faces_skipped
    Measured regionMs;     // region.cpu_ms
    Measured genMs;        // env.cpu_ms
    Measured exchangeMs;   // exchange.send_ms + exchange.wait_ms
    bool showsMirror = false;
    // Over frames (medians and p95 of each frame's value), for measured vs predicted.
    std::optional<double> computeMsP95, exchangeMsP95;
    std::optional<double> computeMsMedian; // region + generation per frame
};

// Everything the model reads from a run: per node, the fits' samples, and the inputs a
// prediction needs (missing N, P, E, s fall back to stated assumptions, listed in `assumptions`).
struct RunMeasurement {
    int nodeCount = 0;
    int envResolution = 0;
    EnvStrategy strategy = EnvStrategy::Region; // what ran
    int framesUsed = 0;
    std::vector<NodeMeasurement> nodes;
    FitSamples samples;
    std::vector<ModelInputs> inputs; // for predictions, one per node
    std::vector<std::string> assumptions;
    // Cluster, per frame: max over nodes of region + generation ms; the exchange's share of the
    // critical path, max over nodes of (compute + exchange ms) less that maximum; the sum of
    // the nodes' compute.
    std::vector<double> frameComputeMaxMs, frameExchangeMaxMs, frameWorkMs;
};

// Bytes of one cube texel in the default format (RGBA16F), where a run's format is not known.
constexpr double kEnvBytesPerTexel = display::envTexelBytes(display::RenderSettings{}.envFormat);
// Assumed link rate when no exchange ran (nothing measured it): 100 Mbit/s, the base of the
// benchmark's sweep and the order of the paper's network.
constexpr double kAssumedLinkRate = 12.5e6;

// Medians over the run's frames after frame 0 (it carries uploads, compiles and the first full
// map), or over the one frame there is. `format`: the run's cube format, for E and s where no
// node reported them.
RunMeasurement measureModelInputs(const RunStats& stats, EnvStrategy strategy, int envResolution,
                                  display::EnvFormat format = display::EnvFormat::Rgba16F);

// The strategy `auto` runs next, from the running medians of the last kAutoWindowFrames frames
// (a window, so a change of view or scene shows in the medians within half a window instead of
// being outvoted by the whole history; 30 frames is a second at the default 30 fps). Refined
// predictions, whose terms fall back to the paper's until the fits have enough points; Region
// before anything is measured.
constexpr size_t kAutoWindowFrames = 30;
// Frames of a strategy (after its first) measured before auto decides again: a single frame's
// medians are noise.
constexpr size_t kAutoSettleFrames = 3;
// A strategy whose first measured frame costs more than this many times what another strategy
// was measured at is left at once, not after kAutoSettleFrames, and an exchange whose first
// frame's communication alone does so after that frame: no noise on llvmpipe (a few percent)
// makes a strategy twice as dear as it is, and a trial of one that loses (an exchange over a
// link slower than hoped) costs frames of a show.
constexpr double kAutoAbandonRatio = 2.0;
// What auto has not measured it does not assume against a strategy: while no frame has
// measured N (nothing was exchanged yet), a link is priced at `linkRateBound` (bytes/s, the
// links' configured shaping rate, which N cannot exceed) or, with none configured (0), as free.
// So an exchanging strategy is tried where its computation alone, over the fastest the links
// can be, would win; its own frames then measure N and its cost, and that measurement stands
// (StrategyChooser::remember), so a strategy is tried at most once for nothing.
EnvStrategy strategyForFrame(const RunStats& soFar, int envResolution, StrategyChooser& chooser,
                             display::EnvFormat format = display::EnvFormat::Rgba16F,
                             double linkRateBound = 0.0);

// model.md: inputs per node (measured or not), the fits, measured vs predicted for what ran,
// predictions for every strategy at the measured M and extrapolated to 24 and 96 nodes.
void writeModelReport(const RunMeasurement& m, std::ostream& out);
// model.csv: one row per (kind, strategy, nodes) with the numbers the report shows; the
// benchmark plots read it instead of re-deriving any formula.
void writeModelCsv(const RunMeasurement& m, std::ostream& out);

} // namespace speculum::master

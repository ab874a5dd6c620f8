#include "env_supply.h"

#include "speculum/common/check.h"
#include "speculum/protocol/auth.h"
#include "speculum/protocol/metric_names.h"
#include "speculum/protocol/wire.h"

#include <spdlog/spdlog.h>

#include <cstdlib>
#include <ctime>
#include <map>
#include <set>
#include <thread>
#include <utility>

namespace speculum::node {

namespace {

using namespace speculum::protocol;
using display::EnvStrategy;
using Clock = std::chrono::steady_clock;

constexpr std::uint32_t kAllFaces = 0x3F;

double cpuMs() {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) / 1e6;
}

double msSince(Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Every frame whose maps come from here reports these, in this order (0 where a figure does
// not apply), so the master's per-node medians line up frame by frame.
void normaliseMetrics(std::vector<MetricMsg>& metrics) {
    namespace mn = protocol::metric;
    static const char* const kOrder[] = {mn::kEnvFaceBytes,       mn::kEnvCpuMs,
                                         mn::kEnvFacesRendered,   mn::kEnvRenderedTexels,
                                         mn::kExchangeBytesSent,  mn::kExchangeBytesReceived,
                                         mn::kExchangeSendMs,     mn::kExchangeWaitMs,
                                         mn::kExchangeReadbackMs, mn::kExchangeUploadMs};
    std::vector<MetricMsg> ordered;
    for (const char* name : kOrder) {
        double value = 0.0;
        for (const MetricMsg& m : metrics) {
            if (m.name == name) {
                value = m.value;
            }
        }
        ordered.push_back({name, value});
    }
    metrics = std::move(ordered);
}

std::string where(std::uint64_t frame) {
    return "EnvSupply::prepare: frame " + std::to_string(frame);
}

} // namespace

EnvSupply::EnvSupply(Renderer& renderer, Channel& channel, Options options)
    : mRenderer(renderer), mChannel(channel), mOptions(std::move(options)),
      mClusterKey(renderer.mirrorCount()), mLocalKey(renderer.mirrorCount()) {
    SPECULUM_CHECK(mOptions.nodeCount > 0 && mOptions.nodeId >= 0 &&
                   mOptions.nodeId < mOptions.nodeCount)
        << "EnvSupply: node " << mOptions.nodeId << " of " << mOptions.nodeCount;
}

int EnvSupply::producerOf(EnvStrategy strategy, int face, int nodeCount) {
    SPECULUM_CHECK(display::exchangesFaces(strategy))
        << "EnvSupply::producerOf: strategy " << display::envStrategyName(strategy);
    // The lowest id is node 0: ids cover 0..N-1 (the master admits nothing else).
    return display::faceProducer(strategy, face, nodeCount);
}

Expected<EnvSupplyResult> EnvSupply::prepare(const FrameMsg& frame, const Frustum& tileFrustum) {
    EnvSupplyResult result;
    const std::size_t mirrors = mRenderer.mirrorCount();
    const EnvStrategy strategy = frame.envStrategy;
    if (mirrors == 0 || strategy == EnvStrategy::Region) {
        mRenderer.setEnvMapsSupplied("");
        // The region method rewrites part of each map it regenerates: complete no more unless
        // the environment is the one it was complete for.
        const std::uint64_t key = mRenderer.envKey();
        for (std::size_t m = 0; m < mirrors; ++m) {
            if (mClusterKey[m] != key) {
                mClusterKey[m].reset();
            }
            if (mLocalKey[m] != key) {
                mLocalKey[m].reset();
            }
        }
        return result;
    }
    SPECULUM_CHECK(strategy != EnvStrategy::Auto) << where(frame.frameNumber) << ": auto in FRAME";
    const std::uint64_t key = mRenderer.envKey();
    const std::string note =
        std::string("maps made outside: strategy ") + display::envStrategyName(strategy);
    namespace mn = protocol::metric;
    result.supplied = true;
    result.metrics.push_back({mn::kEnvFaceBytes, static_cast<double>(mRenderer.envResolution()) *
                                                     mRenderer.envResolution() *
                                                     envFaceBytesPerTexel(faceFormat())});

    if (strategy == EnvStrategy::Local || strategy == EnvStrategy::LocalMirrorTiles) {
        std::vector<std::size_t> which;
        if (strategy == EnvStrategy::Local) {
            for (std::size_t m = 0; m < mirrors; ++m) {
                which.push_back(m);
            }
        } else {
            which = mRenderer.mirrorsInView(tileFrustum);
        }
        std::vector<std::size_t> redo;
        for (std::size_t m : which) {
            if (mOptions.forceUpdate || mLocalKey[m] != key) {
                redo.push_back(m);
            }
        }
        EnvFaceRenderStats stats;
        if (!redo.empty()) {
            stats = mRenderer.renderEnvFaces(kAllFaces, tileFrustum.nearPlane, tileFrustum.farPlane,
                                             redo);
        }
        for (std::size_t m : redo) {
            mRenderer.markEnvMapComplete(m);
            mLocalKey[m] = key;
        }
        for (std::size_t m = 0; m < mirrors; ++m) {
            // Local: every node did the same, so every map is complete. Mirror tiles: only
            // the nodes that show a mirror redid it.
            if (strategy == EnvStrategy::Local) {
                mClusterKey[m] = key;
            } else if (mClusterKey[m] != key) {
                mClusterKey[m].reset();
            }
        }
        result.metrics.push_back({mn::kEnvCpuMs, static_cast<double>(stats.cpuMicros) / 1e3});
        result.metrics.push_back({mn::kEnvFacesRendered, static_cast<double>(stats.facesRendered)});
        result.metrics.push_back({mn::kEnvRenderedTexels, static_cast<double>(stats.facesRendered) *
                                                              mRenderer.envResolution() *
                                                              mRenderer.envResolution()});
        result.env = {"env", stats.cpuMicros,
                      redo.empty() ? "maps complete, environment unchanged" : ""};
        mRenderer.setEnvMapsSupplied(note);
        normaliseMetrics(result.metrics);
        return result;
    }

    std::vector<std::size_t> exchanged;
    for (std::size_t m = 0; m < mirrors; ++m) {
        if (mOptions.forceUpdate || mClusterKey[m] != key) {
            exchanged.push_back(m);
        }
    }
    if (!exchanged.empty()) {
        if (auto s = exchange(frame, tileFrustum, exchanged, result); !s) {
            return s.error();
        }
    } else {
        result.env = {"env", 0, "maps complete, environment unchanged"};
    }
    for (std::size_t m : exchanged) {
        mRenderer.markEnvMapComplete(m);
        mClusterKey[m] = key;
        mLocalKey[m] = key;
    }
    mRenderer.setEnvMapsSupplied(note);
    normaliseMetrics(result.metrics);
    return result;
}

void EnvSupply::stallIfAsked(std::uint64_t frame) const {
    const char* hook = std::getenv("SPECULUM_TEST_STALL_FACES");
    if (!hook) {
        return;
    }
    const std::string text = hook;
    const auto colon = text.find(':');
    if (colon == std::string::npos || std::atoi(text.substr(0, colon).c_str()) != mOptions.nodeId) {
        return;
    }
    const int ms = std::atoi(text.substr(colon + 1).c_str());
    spdlog::warn("node {}: test hook SPECULUM_TEST_STALL_FACES: frame {}: sleeping {} ms instead "
                 "of sending faces",
                 mOptions.nodeId, frame, ms);
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
}

Status EnvSupply::exchange(const FrameMsg& frame, const Frustum& tileFrustum,
                           const std::vector<std::size_t>& mirrors, EnvSupplyResult& result) {
    namespace mn = protocol::metric;
    std::uint32_t ownMask = 0;
    for (int f = 0; f < 6; ++f) {
        if (producerOf(frame.envStrategy, f, mOptions.nodeCount) == mOptions.nodeId) {
            ownMask |= 1u << f;
        }
    }
    const EnvFaceRenderStats stats =
        mRenderer.renderEnvFaces(ownMask, tileFrustum.nearPlane, tileFrustum.farPlane, mirrors);
    result.metrics.push_back({mn::kEnvCpuMs, static_cast<double>(stats.cpuMicros) / 1e3});
    result.metrics.push_back({mn::kEnvFacesRendered, static_cast<double>(stats.facesRendered)});
    result.metrics.push_back({mn::kEnvRenderedTexels, static_cast<double>(stats.facesRendered) *
                                                          mRenderer.envResolution() *
                                                          mRenderer.envResolution()});
    result.env = {"env", stats.cpuMicros, ownMask ? "" : "no face of this node"};

    double readbackMs = 0.0;
    double sendMs = 0.0;
    const std::uint64_t sentBefore = mChannel.bytesSent();
    if (ownMask != 0) {
        stallIfAsked(frame.frameNumber);
    }
    const auto res = static_cast<std::uint32_t>(mRenderer.envResolution());
    for (std::size_t m : mirrors) {
        for (int f = 0; f < 6; ++f) {
            if (!((ownMask >> f) & 1u)) {
                continue;
            }
            const double c0 = cpuMs();
            EnvFaceMsg face;
            face.frameNumber = frame.frameNumber;
            face.mirror = static_cast<std::uint32_t>(m);
            face.face = static_cast<std::uint32_t>(f);
            face.resolution = res;
            face.format = faceFormat();
            face.producer = mOptions.nodeId;
            face.texels = mRenderer.readEnvFace(m, f);
            face.mac = envFaceMac(mOptions.sessionKey, face);
            readbackMs += cpuMs() - c0;
            const auto t0 = Clock::now();
            if (auto s = mChannel.send(face); !s) {
                return makeError(where(frame.frameNumber) + ": sending mirror " +
                                 std::to_string(m) + " face " + std::to_string(f) + ": " +
                                 s.error().message);
            }
            sendMs += msSince(t0);
        }
    }
    result.metrics.push_back(
        {mn::kExchangeBytesSent, static_cast<double>(mChannel.bytesSent() - sentBefore)});
    result.metrics.push_back({mn::kExchangeSendMs, sendMs});
    result.metrics.push_back({mn::kExchangeReadbackMs, readbackMs});
    return awaitFaces(frame, tileFrustum, mirrors, ownMask, result);
}

EnvFaceFormat EnvSupply::faceFormat() const {
    const EnvFaceFormat format =
        mRenderer.envTexelBytes() == 4 ? EnvFaceFormat::Rgba8 : EnvFaceFormat::Rgba16F;
    SPECULUM_CHECK(envFaceBytesPerTexel(format) ==
                   static_cast<std::size_t>(mRenderer.envTexelBytes()))
        << "EnvSupply::faceFormat: " << mRenderer.envTexelBytes() << " bytes a texel";
    return format;
}

void EnvSupply::renderMissingHere(const std::set<std::pair<std::size_t, int>>& missing,
                                  const Frustum& tileFrustum, EnvSupplyResult& result) {
    // One renderEnvFaces per mirror, with the mask of that mirror's missing faces: the same
    // faces the producer would have sent, from the same planes.
    std::map<std::size_t, std::uint32_t> masks;
    for (const auto& [m, f] : missing) {
        masks[m] |= 1u << f;
    }
    std::uint64_t cpu = 0;
    int faces = 0;
    for (const auto& [m, mask] : masks) {
        const EnvFaceRenderStats stats = mRenderer.renderEnvFaces(
            mask, tileFrustum.nearPlane, tileFrustum.farPlane, std::vector<std::size_t>{m});
        cpu += stats.cpuMicros;
        faces += stats.facesRendered;
    }
    result.env.micros += cpu;
    result.metrics.push_back({protocol::metric::kEnvFacesFallback, static_cast<double>(faces)});
}

Status EnvSupply::awaitFaces(const FrameMsg& frame, const Frustum& tileFrustum,
                             const std::vector<std::size_t>& mirrors, std::uint32_t ownMask,
                             EnvSupplyResult& result) {
    namespace mn = protocol::metric;
    std::set<std::pair<std::size_t, int>> missing;
    for (std::size_t m : mirrors) {
        for (int f = 0; f < 6; ++f) {
            if (!((ownMask >> f) & 1u)) {
                missing.insert({m, f});
            }
        }
    }
    const std::uint64_t receivedBefore = mChannel.bytesReceived();
    const auto t0 = Clock::now();
    const auto res = static_cast<std::uint32_t>(mRenderer.envResolution());
    // The timeout guards against a stalled peer, not a slow link: on a shaped link the relay
    // of every face of the frame (through the master to every other node, one after another)
    // is allowed for on top, twice over.
    std::chrono::milliseconds timeout = mOptions.timeout;
    if (mOptions.linkRateBitsPerSec > 0) {
        const double bytes = static_cast<double>(mirrors.size()) * 6.0 * static_cast<double>(res) *
                             res * envFaceBytesPerTexel(faceFormat()) *
                             std::max(1, mOptions.nodeCount - 1);
        timeout += std::chrono::milliseconds(static_cast<std::int64_t>(
            2.0 * bytes * 8.0 / static_cast<double>(mOptions.linkRateBitsPerSec) * 1000.0));
    }
    const auto deadline = t0 + timeout;
    double uploadMs = 0.0;
    const std::string at = where(frame.frameNumber);
    while (!missing.empty()) {
        const auto left =
            std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
        if (left.count() <= 0) {
            // A stalled or lost producer must not take this node's frame with it: the faces are
            // made here, as strategy local would (the same image), and the frame goes on.
            const auto [m, f] = *missing.begin();
            spdlog::error("{}: timed out after {} ms waiting for mirror {} face {} from node {} "
                          "({} faces missing, strategy {}); rendering them here",
                          at, timeout.count(), m, f,
                          producerOf(frame.envStrategy, f, mOptions.nodeCount), missing.size(),
                          display::envStrategyName(frame.envStrategy));
            renderMissingHere(missing, tileFrustum, result);
            missing.clear();
            break;
        }
        auto msg = mChannel.receiveWithin(left);
        if (!msg) {
            return makeError(at +
                             ": lost the master while waiting for faces: " + msg.error().message);
        }
        if (!msg->has_value()) {
            continue;
        }
        const Message& m = **msg;
        if (const auto* bye = std::get_if<ByeMsg>(&m)) {
            return makeError(
                at + ": the master said bye while this node waited for faces: " + bye->reason);
        }
        if (const auto* err = std::get_if<ErrorMsg>(&m)) {
            if (err->code == ErrorCode::Timeout) {
                spdlog::warn("{}: master: {}; rendering the {} missing faces here", at,
                             err->message, missing.size());
                renderMissingHere(missing, tileFrustum, result);
                missing.clear();
                break;
            }
            return makeError(at + ": master error while waiting for faces: " + err->message);
        }
        const auto* face = std::get_if<EnvFaceMsg>(&m);
        if (!face) {
            return makeError(at + ": unexpected " + messageTypeName(typeOf(m)) +
                             " while waiting for faces");
        }
        // The face's own MAC is not checked again here: the master checked it, under the same
        // run key, before relaying, and the frame it came in is tagged under this channel's
        // key. A second check could catch only an altered face from the master, which holds
        // the key and could re-MAC it, and would hash every face once more on every node.
        const auto key =
            std::make_pair(static_cast<std::size_t>(face->mirror), static_cast<int>(face->face));
        const bool fromProducer =
            face->face < 6 &&
            face->producer ==
                producerOf(frame.envStrategy, static_cast<int>(face->face), mOptions.nodeCount);
        if (face->frameNumber != frame.frameNumber || !missing.count(key) || !fromProducer ||
            face->resolution != res || face->format != faceFormat()) {
            return makeError(
                at + ": unexpected ENV_FACE: frame " + std::to_string(face->frameNumber) +
                " mirror " + std::to_string(face->mirror) + " face " + std::to_string(face->face) +
                " from node " + std::to_string(face->producer) + ", " +
                std::to_string(face->resolution) + "^2 " + envFaceFormatName(face->format) +
                " (this node wants " + std::to_string(res) + "^2 " +
                envFaceFormatName(faceFormat()) + " faces it has not got yet)");
        }
        const double c0 = cpuMs();
        mRenderer.uploadEnvFace(key.first, key.second, face->texels);
        uploadMs += cpuMs() - c0;
        missing.erase(key);
    }
    result.metrics.push_back({mn::kExchangeBytesReceived,
                              static_cast<double>(mChannel.bytesReceived() - receivedBefore)});
    result.metrics.push_back({mn::kExchangeWaitMs, msSince(t0)});
    result.metrics.push_back({mn::kExchangeUploadMs, uploadMs});
    return {};
}

} // namespace speculum::node

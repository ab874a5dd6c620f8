#pragma once
// Names of the per-frame numbers a node reports in FRAME_DONE (MetricMsg), defined once for the
// node that measures them, the master that tabulates them and the cost model that reads its
// inputs from them (Koike §5.2: N, P, E, s, e). Times are process CPU milliseconds.

#include <array>

namespace speculum::protocol::metric {

// Environment maps, summed over the mirrors this tile shows.
inline constexpr const char* kEnvMirrors = "env.mirrors";
inline constexpr const char* kEnvE = "env.e"; // region texels / (6 res^2): the paper's e
inline constexpr const char* kEnvFacesSkipped = "env.faces_skipped";
inline constexpr const char* kEnvMarkedTexels = "env.marked_texels";
inline constexpr const char* kEnvShadedTexels = "env.shaded_texels"; // fragments shaded
// Texels rendered this frame (restricted generation: new or invalidated region texels only).
inline constexpr const char* kEnvRenderedTexels = "env.rendered_texels";
inline constexpr const char* kEnvFacesRendered = "env.faces_rendered"; // face renders this frame
inline constexpr const char* kEnvFaceBytes = "env.face_bytes";         // E: bytes of one face
inline constexpr const char* kEnvStencilRatio = "env.s";               // s: pixel / stencil bits
// P: bytes/s of whole-face generation, timed once at scene load (six whole faces).
inline constexpr const char* kEnvWholeFaceRate = "env.p_whole_faces";
// Face f's share of one whole map's generation (the six faces timed one by one at scene load,
// each over their sum): faces differ (one holding a dense mesh can cost most of the map), and
// split's slowest producer is the one that draws the dearest face, which E/P per face misses.
inline constexpr std::array<const char*, 6> kEnvFaceShare = {
    "env.face_share.0", "env.face_share.1", "env.face_share.2",
    "env.face_share.3", "env.face_share.4", "env.face_share.5"};
// Mirror pixels the region pass examined (the refined model's per-pixel term).
inline constexpr const char* kRegionMirrorPixels = "region.mirror_pixels";
inline constexpr const char* kRegionCpuMs = "region.cpu_ms"; // whole region pass
inline constexpr const char* kEnvCpuMs = "env.cpu_ms";       // generation (incl. stencil set-up)

// Face exchange (strategies broadcast and split).
inline constexpr const char* kExchangeBytesSent = "exchange.bytes_sent";
inline constexpr const char* kExchangeBytesReceived = "exchange.bytes_received";
inline constexpr const char* kExchangeSendMs = "exchange.send_ms"; // wall time to send faces
inline constexpr const char* kExchangeWaitMs = "exchange.wait_ms"; // wall time waiting for faces
inline constexpr const char* kExchangeReadbackMs = "exchange.readback_cpu_ms";
inline constexpr const char* kExchangeUploadMs = "exchange.upload_cpu_ms";
// Faces this node rendered itself because their producer was lost or stalled.
inline constexpr const char* kEnvFacesFallback = "exchange.faces_made_here";

} // namespace speculum::protocol::metric

// Wire format: round trips for every message type, and rejection (with a reason) of every kind of
// bad frame a peer could send.

#include "speculum/protocol/wire.h"
#include "wire_bytes.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace speculum::protocol {
namespace {

using test::Bytes;
using test::doubleBytes;
using test::fixCrc;
using test::frameOf;
using test::le32;
using test::le64;
using test::patchPayload;

Nonce pattern(std::uint8_t start) {
    Nonce n{};
    for (std::size_t i = 0; i < n.size(); ++i) {
        n[i] = static_cast<std::uint8_t>(start + i);
    }
    return n;
}

std::vector<Message> sampleMessages() {
    std::vector<Message> out;
    out.push_back(ChallengeMsg{pattern(0xA0), "wall-7"});
    HelloMsg hello;
    hello.nodeId = 5;
    hello.caps = {"Mesa",
                  "llvmpipe (LLVM 15.0.6, 256 bits)",
                  "4.5 (Core Profile) Mesa 22.3.6",
                  16384,
                  8192,
                  true,
                  false,
                  true};
    hello.clientNonce = pattern(0x10);
    hello.mac = pattern(0x40);
    out.push_back(hello);
    ConfigMsg config;
    config.nodeId = 5;
    config.wallToml = "[wall]\nname = \"test\"\n";
    config.sceneHash = pattern(0x70);
    config.sceneSize = 123456789012ull;
    config.mac = pattern(0x90);
    config.renderToml = "[render]\nregion = \"texel\"\nenv_resolution = 256\n";
    out.push_back(config);
    out.push_back(SceneRequestMsg{false});
    out.push_back(SceneRequestMsg{true});
    SceneChunkMsg chunk;
    chunk.sceneHash = pattern(0x33);
    chunk.offset = 1000;
    chunk.totalSize = 2000;
    chunk.data = {1, 2, 3, 4, 5, 0, 255};
    out.push_back(chunk);
    out.push_back(SceneReadyMsg{pattern(0x01), 42, 987654});
    FrameMsg frame;
    frame.frameNumber = 77;
    frame.timeSec = 1.25;
    frame.camera = {{1.5, -2.25, 3.0}, 90.0, -10.5, 0.125};
    ObjectTransformMsg t1;
    t1.objectIndex = 3;
    for (int i = 0; i < 16; ++i) {
        t1.matrix[i] = i * 0.5 - 3;
    }
    frame.transforms = {t1, ObjectTransformMsg{9, {}}};
    frame.captureTile = true;
    out.push_back(frame);
    FrameDoneMsg done;
    done.frameNumber = 77;
    done.renderMicros = 16000;
    done.passes = {{"shadow", 1200, ""}, {"main", 9000, "timer query"}, {"", 0, "skipped"}};
    done.metrics = {{"env.e", 0.3125},
                    {"env.faces_skipped", 2.0},
                    {"env.shaded_texels", 98304.0},
                    {"", -0.0},
                    {"tiny", std::numeric_limits<double>::denorm_min()}};
    out.push_back(done);
    TileMsg tile;
    tile.frameNumber = 77;
    tile.width = 3;
    tile.height = 2;
    tile.rgba.resize(3 * 2 * 4);
    for (std::size_t i = 0; i < tile.rgba.size(); ++i) {
        tile.rgba[i] = static_cast<std::uint8_t>(i * 7);
    }
    out.push_back(tile);
    out.push_back(SwapMsg{77});
    out.push_back(ErrorMsg{ErrorCode::AuthFailed, "bad mac"});
    out.push_back(ByeMsg{"shutdown"});
    // Defaults everywhere: empty strings and vectors must survive too.
    out.push_back(ChallengeMsg{});
    out.push_back(HelloMsg{});
    out.push_back(ConfigMsg{});
    out.push_back(SceneChunkMsg{});
    out.push_back(FrameMsg{});
    out.push_back(FrameDoneMsg{});
    out.push_back(TileMsg{});
    out.push_back(ErrorMsg{});
    out.push_back(ByeMsg{});
    return out;
}

Bytes concat(Bytes a, const Bytes& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
}

std::string decodeError(const Bytes& frame) {
    auto result = decodeMessage(frame);
    if (result) {
        return "<decoded fine>";
    }
    return result.error().message;
}

TEST(ProtocolWire, Crc32KnownAnswer) {
    const std::string s = "123456789";
    EXPECT_EQ(crc32(std::span(reinterpret_cast<const std::uint8_t*>(s.data()), s.size())),
              0xCBF43926u);
    EXPECT_EQ(crc32({}), 0u);
}

TEST(ProtocolWire, HeaderIsLittleEndianByteByByte) {
    FrameHeader h;
    h.type = MessageType::Tile;
    h.payloadLength = 0x01020304;
    h.payloadCrc = 0xA1B2C3D4;
    const auto bytes = encodeHeader(h);
    const Bytes expected = {
        0x4C, 0x43, 0x50, 0x53, kProtocolVersion, 0x00, 0x09, 0x00, 0x04, 0x03, 0x02, 0x01,
        0xD4, 0xC3, 0xB2, 0xA1};
    EXPECT_EQ(Bytes(bytes.begin(), bytes.end()), expected);
    auto parsed = parseHeader(bytes);
    ASSERT_TRUE(parsed) << parsed.error().message;
    EXPECT_EQ(parsed->type, MessageType::Tile);
    EXPECT_EQ(parsed->payloadLength, 0x01020304u);
    EXPECT_EQ(parsed->payloadCrc, 0xA1B2C3D4u);
}

TEST(ProtocolWire, EveryMessageTypeRoundTrips) {
    std::vector<bool> seen(13, false);
    for (const Message& original : sampleMessages()) {
        const Bytes frame = encodeMessage(original);
        auto header = parseHeader(std::span(frame).first(kFrameHeaderBytes));
        ASSERT_TRUE(header) << header.error().message;
        EXPECT_EQ(header->type, typeOf(original));
        EXPECT_EQ(header->payloadLength, frame.size() - kFrameHeaderBytes);
        auto decoded = decodeMessage(frame);
        ASSERT_TRUE(decoded) << messageTypeName(typeOf(original)) << ": "
                             << decoded.error().message;
        EXPECT_EQ(decoded->index(), original.index());
        EXPECT_TRUE(*decoded == original) << messageTypeName(typeOf(original));
        seen[static_cast<std::size_t>(typeOf(original))] = true;
    }
    for (std::size_t t = 1; t <= 12; ++t) {
        EXPECT_TRUE(seen[t]) << "no sample for type " << t;
    }
}

TEST(ProtocolWire, MessageTypeNames) {
    EXPECT_STREQ(messageTypeName(MessageType::SceneChunk), "SCENE_CHUNK");
    EXPECT_STREQ(messageTypeName(MessageType::FrameDone), "FRAME_DONE");
    EXPECT_STREQ(messageTypeName(static_cast<MessageType>(99)), "UNKNOWN");
}

TEST(ProtocolWire, MaxSizeMessagesRoundTrip) {
    std::vector<Message> big;
    big.push_back(ChallengeMsg{pattern(0), std::string(kMaxStringChars, 'c')});
    big.push_back(ByeMsg{std::string(kMaxStringChars, 'b')});
    big.push_back(ErrorMsg{ErrorCode::Timeout, std::string(kMaxStringChars, 'e')});
    ConfigMsg config;
    config.wallToml = std::string(kMaxWallTomlChars, 't');
    big.push_back(config);
    // Separate: a max wallToml plus a max renderToml do not fit the CONFIG payload limit.
    ConfigMsg render;
    render.renderToml = std::string(kMaxRenderTomlChars, 'r');
    big.push_back(render);
    SceneChunkMsg chunk;
    chunk.data.assign(kSceneChunkBytes, 0x5A);
    chunk.offset = kMaxSceneBytes - kSceneChunkBytes;
    chunk.totalSize = kMaxSceneBytes;
    big.push_back(chunk);
    FrameMsg frame;
    frame.transforms.resize(kMaxFrameTransforms);
    for (std::size_t i = 0; i < frame.transforms.size(); ++i) {
        frame.transforms[i].objectIndex = static_cast<std::uint32_t>(i);
        frame.transforms[i].matrix.fill(static_cast<double>(i));
    }
    big.push_back(frame);
    FrameDoneMsg done;
    done.passes.resize(kMaxFramePasses, PassTimingMsg{"pass", 1, "note"});
    done.metrics.resize(kMaxFrameMetrics, MetricMsg{"env.metric", 0.5});
    big.push_back(done);
    FrameDoneMsg longName;
    longName.metrics = {{std::string(kMaxStringChars, 'm'), 1.0}};
    big.push_back(longName);
    TileMsg tile{1, 1024, 1024, Bytes(1024 * 1024 * 4, 0x7F)};
    big.push_back(tile);
    for (const Message& original : big) {
        auto frameBytes = tryEncodeMessage(original);
        ASSERT_TRUE(frameBytes) << frameBytes.error().message;
        auto decoded = decodeMessage(*frameBytes);
        ASSERT_TRUE(decoded) << decoded.error().message;
        EXPECT_TRUE(*decoded == original) << messageTypeName(typeOf(original));
    }
}

TEST(ProtocolWire, EncodeRefusesMessagesOverTheLimits) {
    EXPECT_ERROR_HAS(
        tryEncodeMessage(ByeMsg{std::string(kMaxStringChars + 1, 'x')}).error().message,
        "BYE reason has 4097 chars");
    FrameMsg frame;
    frame.transforms.resize(kMaxFrameTransforms + 1);
    EXPECT_ERROR_HAS(tryEncodeMessage(frame).error().message, "4097 transforms");
    FrameMsg nan;
    nan.camera.yawDeg = std::numeric_limits<double>::quiet_NaN();
    EXPECT_ERROR_HAS(tryEncodeMessage(nan).error().message, "camera.yawDeg is not finite");
    FrameDoneMsg done;
    done.passes.resize(kMaxFramePasses + 1);
    EXPECT_ERROR_HAS(validateMessage(done).error().message, "65 passes");
    FrameDoneMsg manyMetrics;
    manyMetrics.metrics.resize(kMaxFrameMetrics + 1);
    EXPECT_ERROR_HAS(validateMessage(manyMetrics).error().message, "65 metrics, limit 64");
    EXPECT_ERROR_HAS(tryEncodeMessage(manyMetrics).error().message, "65 metrics");
    for (double bad :
         {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
          -std::numeric_limits<double>::infinity()}) {
        FrameDoneMsg nanMetric;
        nanMetric.metrics = {{"env.e", 0.5}, {"env.shaded_texels", bad}};
        const std::string error = tryEncodeMessage(nanMetric).error().message;
        EXPECT_ERROR_HAS(error, "FRAME_DONE metric 'env.shaded_texels' is not finite");
        EXPECT_ERROR_HAS(validateMessage(nanMetric).error().message, "env.shaded_texels");
    }
    FrameDoneMsg longMetricName;
    longMetricName.metrics = {{std::string(kMaxStringChars + 1, 'm'), 1.0}};
    EXPECT_ERROR_HAS(validateMessage(longMetricName).error().message,
                     "FRAME_DONE metric name has 4097 chars");
    ConfigMsg bigRender;
    bigRender.renderToml = std::string(kMaxRenderTomlChars + 1, 'r');
    EXPECT_ERROR_HAS(tryEncodeMessage(bigRender).error().message,
                     "CONFIG renderToml has 16385 chars, limit 16384");
    EXPECT_ERROR_HAS(validateMessage(bigRender).error().message, "CONFIG renderToml");
    // Each string within its limit, but 64 of them do not fit the 64 KiB FRAME_DONE payload.
    FrameDoneMsg fat;
    fat.passes.resize(kMaxFramePasses, PassTimingMsg{std::string(kMaxStringChars, 'n'), 0, ""});
    EXPECT_ERROR_HAS(tryEncodeMessage(fat).error().message, "byte limit");
    EXPECT_ERROR_HAS(validateMessage(TileMsg{0, 16385, 1, Bytes(16385 * 4)}).error().message,
                     "exceeds 16384");
    EXPECT_ERROR_HAS(validateMessage(TileMsg{0, 2, 2, Bytes(15)}).error().message,
                     "rgba has 15 bytes, expected 16");
    SceneChunkMsg chunk;
    chunk.offset = 10;
    chunk.totalSize = 12;
    chunk.data.resize(3);
    EXPECT_ERROR_HAS(validateMessage(chunk).error().message, "exceeds totalSize");
    chunk.offset = std::numeric_limits<std::uint64_t>::max();
    EXPECT_ERROR_HAS(validateMessage(chunk).error().message, "exceeds totalSize");
    chunk.offset = 0;
    chunk.totalSize = kMaxSceneBytes + 1;
    EXPECT_ERROR_HAS(validateMessage(chunk).error().message, "totalSize");
    EXPECT_THROW((void)encodeMessage(ByeMsg{std::string(5000, 'x')}), ContractViolation);
}

TEST(ProtocolWire, TruncatedFramesAreRejected) {
    for (const Message& m : sampleMessages()) {
        const Bytes frame = encodeMessage(m);
        for (std::size_t n = 0; n < frame.size(); ++n) {
            const std::string error = decodeError(Bytes(frame.begin(), frame.begin() + n));
            EXPECT_ERROR_HAS(error, "truncated");
        }
    }
    const Bytes frame = encodeMessage(SwapMsg{1});
    EXPECT_ERROR_HAS(decodeError(concat(frame, {0})), "trailing");
}

TEST(ProtocolWire, OversizedLengthIsRejectedFromTheHeader) {
    FrameHeader h;
    h.type = MessageType::Tile;
    h.payloadLength = 0xFFFFFFFFu;
    auto parsed = parseHeader(encodeHeader(h));
    ASSERT_FALSE(parsed);
    EXPECT_ERROR_HAS(parsed.error().message, "payload length 4294967295 exceeds");
    EXPECT_ERROR_HAS(parsed.error().message, "TILE");

    struct Case {
        MessageType type;
        std::size_t limit;
    };
    for (Case c : {Case{MessageType::Tile, 64u << 20},
                   Case{MessageType::SceneChunk, kSceneChunkBytes + 4096},
                   Case{MessageType::Config, (1u << 20) + 4096}, Case{MessageType::Frame, 1u << 20},
                   Case{MessageType::Hello, 64u << 10}, Case{MessageType::Bye, 64u << 10}}) {
        h.type = c.type;
        h.payloadLength = static_cast<std::uint32_t>(c.limit);
        EXPECT_TRUE(parseHeader(encodeHeader(h))) << messageTypeName(c.type);
        h.payloadLength = static_cast<std::uint32_t>(c.limit + 1);
        auto over = parseHeader(encodeHeader(h));
        ASSERT_FALSE(over) << messageTypeName(c.type);
        EXPECT_ERROR_HAS(over.error().message, "exceeds");
    }

    // A reader fed only the header fails at once: it never waits for (or allocates) 4 GiB.
    h.type = MessageType::Tile;
    h.payloadLength = 0xFFFFFFFFu;
    FrameReader reader;
    const auto head = encodeHeader(h);
    reader.feed(head);
    auto next = reader.next();
    ASSERT_FALSE(next);
    EXPECT_ERROR_HAS(next.error().message, "exceeds");
    EXPECT_TRUE(reader.failed());
}

TEST(ProtocolWire, BadHeadersAreRejected) {
    const Bytes good = encodeMessage(ByeMsg{"x"});

    Bytes badMagic = good;
    badMagic[0] = 'X';
    EXPECT_ERROR_HAS(decodeError(badMagic), "bad magic");

    Bytes badVersion = good;
    badVersion[4] = kProtocolVersion + 1;
    const std::string versionError = decodeError(badVersion);
    EXPECT_ERROR_HAS(versionError, "version mismatch");
    EXPECT_ERROR_HAS(versionError, "version " + std::to_string(kProtocolVersion + 1));
    EXPECT_ERROR_HAS(versionError, "version " + std::to_string(kProtocolVersion));

    for (std::uint16_t type : {0, 16, 99, 0xFFFF}) {
        Bytes unknown = good;
        unknown[6] = static_cast<std::uint8_t>(type);
        unknown[7] = static_cast<std::uint8_t>(type >> 8);
        EXPECT_ERROR_HAS(decodeError(unknown), "unknown message type " + std::to_string(type));
    }

    Bytes badCrc = good;
    badCrc.back() ^= 0x01;
    EXPECT_ERROR_HAS(decodeError(badCrc), "checksum mismatch");

    EXPECT_ERROR_HAS(parseHeader(std::span(good).first(15)).error().message, "needs 16 bytes");
}

TEST(ProtocolWire, PayloadFailingTheVerifierIsRejected) {
    // Header and CRC are valid; offsets point outside the payload, or it is too short.
    const std::vector<Bytes> payloads = {
        {0xFF, 0xFF, 0xFF, 0x7F, 0, 0, 0, 0},
        {},
        {1, 2, 3},
        {4, 0, 0, 0, 0x00, 0x00, 0x00, 0x80}, // vtable offset far out of the buffer
    };
    for (MessageType type : {MessageType::Challenge, MessageType::Frame, MessageType::Tile}) {
        for (const Bytes& payload : payloads) {
            const std::string error = decodeError(frameOf(type, payload));
            EXPECT_ERROR_HAS(error, "FlatBuffers verifier");
        }
    }
}

TEST(ProtocolWire, PayloadOfTheWrongTypeIsRejected) {
    // A CHALLENGE payload relabelled as HELLO: HELLO's tables do not line up with it.
    Bytes frame = encodeMessage(ChallengeMsg{pattern(0xA0), "c"});
    frame[6] = static_cast<std::uint8_t>(MessageType::Hello);
    EXPECT_EQ(decodeError(frame).rfind("decodePayload: HELLO", 0), 0u) << decodeError(frame);
}

TEST(ProtocolWire, WrongLengthNonceIsRejected) {
    Bytes frame = encodeMessage(ChallengeMsg{pattern(0xA0), "c"});
    // The nonce vector: u32 length 32, then the bytes A0 A1 ...; claim 31 instead.
    patchPayload(frame, concat(le32(32), {0xA0, 0xA1}), concat(le32(31), {0xA0, 0xA1}));
    EXPECT_ERROR_HAS(decodeError(frame), "CHALLENGE serverNonce has 31 bytes, expected 32");

    HelloMsg hello;
    hello.mac = pattern(0x40);
    Bytes helloFrame = encodeMessage(hello);
    patchPayload(helloFrame, concat(le32(32), {0x40, 0x41}), concat(le32(1), {0x40, 0x41}));
    EXPECT_ERROR_HAS(decodeError(helloFrame), "HELLO mac has 1 bytes, expected 32");
}

TEST(ProtocolWire, NonFiniteDoublesInFrameAreRejected) {
    FrameMsg frame;
    frame.timeSec = 1234.5678;
    frame.camera.position = {11.125, 22.25, 33.5};
    ObjectTransformMsg t;
    t.matrix.fill(0.0);
    t.matrix[5] = 777.0625;
    frame.transforms = {t};
    const Bytes good = encodeMessage(frame);
    ASSERT_TRUE(decodeMessage(good));

    struct Case {
        double value;
        const char* field;
    };
    for (double bad :
         {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
          -std::numeric_limits<double>::infinity()}) {
        for (Case c : {Case{1234.5678, "FRAME timeSec"}, Case{22.25, "FRAME camera.position[1]"},
                       Case{777.0625, "FRAME transforms[0].matrix[5]"}}) {
            Bytes f = good;
            patchPayload(f, doubleBytes(c.value), doubleBytes(bad));
            const std::string error = decodeError(f);
            EXPECT_ERROR_HAS(error, c.field);
            EXPECT_ERROR_HAS(error, "not finite");
        }
    }
}

TEST(ProtocolWire, NonFiniteMetricInFrameDoneIsRejected) {
    FrameDoneMsg done;
    done.metrics = {{"env.e", 0.4375}, {"env.faces_skipped", 3.0}};
    const Bytes good = encodeMessage(done);
    ASSERT_TRUE(decodeMessage(good));
    for (double bad :
         {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
          -std::numeric_limits<double>::infinity()}) {
        Bytes f = good;
        patchPayload(f, doubleBytes(0.4375), doubleBytes(bad));
        const std::string error = decodeError(f);
        EXPECT_ERROR_HAS(error, "FRAME_DONE metric 'env.e' is not finite");
    }
}

// A payload holding one table whose only field, at vtable slot `slot`, is an offset to `object`
// (a position-independent blob placed right after the table, 4-aligned). Lets a test send what
// encodeMessage refuses to write.
Bytes payloadWithOneOffsetField(std::uint16_t slot, const Bytes& object) {
    const std::uint16_t vtableBytes = static_cast<std::uint16_t>(4 + 2 * (slot + 1));
    const std::uint32_t table = 4 + ((vtableBytes + 3u) & ~3u);
    Bytes out = le32(table); // root offset
    auto put16 = [&out](std::uint16_t v) {
        out.push_back(static_cast<std::uint8_t>(v));
        out.push_back(static_cast<std::uint8_t>(v >> 8));
    };
    put16(vtableBytes);
    put16(8); // table: soffset to the vtable, then the one field
    for (std::uint16_t i = 0; i < slot; ++i) {
        put16(0);
    }
    put16(4);
    out.resize(table, 0);
    out = concat(out, le32(table - 4)); // soffset: vtable = table - 4
    out = concat(out, le32(4));         // the field: object starts right after it
    return concat(out, object);
}

Bytes flatString(std::size_t chars, char fill) {
    Bytes out = le32(static_cast<std::uint32_t>(chars));
    out.resize(out.size() + chars, static_cast<std::uint8_t>(fill));
    out.push_back(0); // NUL terminator
    return out;
}

TEST(ProtocolWire, OverLimitNewFieldsAreRejectedOnDecode) {
    // FRAME_DONE slot 3 = metrics: 65 offsets, all to one empty Metric table.
    const std::uint32_t count = kMaxFrameMetrics + 1;
    const std::uint32_t metricTable = 4 + 4 * count + 4; // after length, elements and its vtable
    Bytes metrics = le32(count);
    for (std::uint32_t i = 0; i < count; ++i) {
        metrics = concat(metrics, le32(metricTable - (4 + 4 * i)));
    }
    metrics = concat(metrics, {4, 0, 4, 0}); // Metric vtable: 4 bytes, table of 4 bytes, no fields
    metrics = concat(metrics, le32(4));      // Metric table: soffset to the vtable
    EXPECT_ERROR_HAS(
        decodeError(frameOf(MessageType::FrameDone, payloadWithOneOffsetField(3, metrics))),
        "FRAME_DONE has 65 metrics, limit 64");

    // CONFIG slot 5 = render_toml: one char over the limit.
    EXPECT_ERROR_HAS(
        decodeError(frameOf(MessageType::Config, payloadWithOneOffsetField(
                                                     5, flatString(kMaxRenderTomlChars + 1, 'r')))),
        "CONFIG renderToml has 16385 chars, limit 16384");
    // Control: at the limit it gets past renderToml and stops at the (absent) scene hash.
    EXPECT_ERROR_HAS(
        decodeError(frameOf(MessageType::Config,
                            payloadWithOneOffsetField(5, flatString(kMaxRenderTomlChars, 'r')))),
        "CONFIG sceneHash has 0 bytes");
}

TEST(ProtocolWire, SemanticChecksRunOnDecode) {
    TileMsg tile{9, 7, 5, Bytes(7 * 5 * 4, 0xEE)};
    Bytes tileFrame = encodeMessage(tile);
    patchPayload(tileFrame, concat(le32(140), {0xEE}), concat(le32(136), {0xEE}));
    EXPECT_ERROR_HAS(decodeError(tileFrame), "TILE rgba has 136 bytes, expected 140 for 7x5");

    SceneChunkMsg chunk;
    chunk.offset = 0x11223344;
    chunk.totalSize = 0x3A3B3C3D;
    chunk.data.resize(16);
    Bytes chunkFrame = encodeMessage(chunk);
    patchPayload(chunkFrame, le64(0x11223344), le64(0x3A3B3C3D));
    EXPECT_ERROR_HAS(decodeError(chunkFrame), "exceeds totalSize");

    Bytes bigScene = encodeMessage(chunk);
    patchPayload(bigScene, le64(0x3A3B3C3D), le64(0x4A3B3C3D));
    EXPECT_ERROR_HAS(decodeError(bigScene), "SCENE_CHUNK totalSize");

    ByeMsg bye{std::string(kMaxStringChars, 'q')};
    Bytes byeFrame = encodeMessage(bye);
    patchPayload(byeFrame, concat(le32(kMaxStringChars), {'q'}),
                 concat(le32(kMaxStringChars + 1), {'q'}));
    // The string's NUL terminator now counts as a char: either check may catch it, never a pass.
    EXPECT_FALSE(decodeMessage(byeFrame));
}

TEST(ProtocolWire, FrameReaderHandlesByteByByteFeeding) {
    const auto messages = sampleMessages();
    Bytes stream;
    for (const auto& m : messages) {
        const Bytes f = encodeMessage(m);
        stream.insert(stream.end(), f.begin(), f.end());
    }
    FrameReader reader;
    std::vector<Message> got;
    for (std::uint8_t b : stream) {
        reader.feed(std::span(&b, 1));
        auto next = reader.next();
        ASSERT_TRUE(next) << next.error().message;
        if (*next) {
            got.push_back(std::move(**next));
        }
    }
    ASSERT_EQ(got.size(), messages.size());
    for (std::size_t i = 0; i < got.size(); ++i) {
        EXPECT_TRUE(got[i] == messages[i]) << i;
    }
    EXPECT_EQ(reader.bufferedBytes(), 0u);
}

TEST(ProtocolWire, FrameReaderHandlesRandomSplits) {
    const auto messages = sampleMessages();
    Bytes stream;
    for (const auto& m : messages) {
        const Bytes f = encodeMessage(m);
        stream.insert(stream.end(), f.begin(), f.end());
    }
    std::mt19937 rng(1234);
    for (int round = 0; round < 200; ++round) {
        FrameReader reader;
        std::size_t pos = 0;
        std::size_t count = 0;
        while (pos < stream.size()) {
            const std::size_t n = std::min<std::size_t>(stream.size() - pos, 1 + rng() % 97);
            reader.feed(std::span(stream).subspan(pos, n));
            pos += n;
            for (;;) {
                auto next = reader.next();
                ASSERT_TRUE(next) << next.error().message;
                if (!*next) {
                    break;
                }
                EXPECT_TRUE(**next == messages[count]) << count;
                ++count;
            }
        }
        EXPECT_EQ(count, messages.size());
    }
}

TEST(ProtocolWire, FrameReaderStaysFailedAfterABadFrame) {
    Bytes bad = encodeMessage(SwapMsg{1});
    bad[12] ^= 0xFF;
    FrameReader reader;
    reader.feed(bad);
    const Bytes good = encodeMessage(SwapMsg{2});
    reader.feed(good);
    auto first = reader.next();
    ASSERT_FALSE(first);
    EXPECT_ERROR_HAS(first.error().message, "checksum");
    EXPECT_FALSE(reader.next());
    EXPECT_TRUE(reader.failed());
}

TEST(ProtocolWire, RandomByteStreamsAreRejected) {
    std::mt19937 rng(20240601);
    for (int round = 0; round < 5000; ++round) {
        Bytes bytes(rng() % 200);
        for (auto& b : bytes) {
            b = static_cast<std::uint8_t>(rng());
        }
        // Half the cases start with a valid magic and version so the later checks are reached.
        if (round % 2 == 0 && bytes.size() >= 8) {
            const auto head = encodeHeader(FrameHeader{});
            std::copy(head.begin(), head.begin() + 6, bytes.begin());
        }
        EXPECT_FALSE(decodeMessage(bytes)) << "round " << round;
        FrameReader reader;
        reader.feed(bytes);
        auto next = reader.next();
        EXPECT_TRUE(!next || !*next) << "round " << round;
    }
}

TEST(ProtocolWire, RandomPayloadsBehindValidHeadersNeverCrash) {
    // Valid header and CRC, so every case reaches the verifier; mutations of real payloads reach
    // the semantic checks too. Anything that decodes must satisfy the limits.
    std::mt19937 rng(77);
    const auto messages = sampleMessages();
    int rejected = 0;
    int total = 0;
    for (int round = 0; round < 3000; ++round) {
        Bytes frame;
        if (round % 2 == 0) {
            const auto type = static_cast<MessageType>(1 + rng() % 12);
            Bytes payload(rng() % 300);
            for (auto& b : payload) {
                b = static_cast<std::uint8_t>(rng());
            }
            frame = frameOf(type, payload);
        } else {
            frame = encodeMessage(messages[rng() % messages.size()]);
            const int flips = 1 + static_cast<int>(rng() % 4);
            for (int i = 0; i < flips && frame.size() > kFrameHeaderBytes; ++i) {
                const std::size_t at =
                    kFrameHeaderBytes + rng() % (frame.size() - kFrameHeaderBytes);
                frame[at] = static_cast<std::uint8_t>(rng());
            }
            fixCrc(frame);
        }
        ++total;
        auto result = decodeMessage(frame);
        if (!result) {
            ++rejected;
            EXPECT_FALSE(result.error().message.empty());
        } else {
            EXPECT_TRUE(validateMessage(*result));
        }
    }
    EXPECT_GT(rejected, total / 4);
}

TEST(ProtocolWire, DecodePayloadCopesWithMisalignedInput) {
    const Bytes frame = encodeMessage(sampleMessages()[7]); // FRAME: doubles need alignment
    Bytes shifted(frame.size() + 1);
    std::copy(frame.begin(), frame.end(), shifted.begin() + 1);
    auto decoded =
        decodePayload(MessageType::Frame, std::span(shifted).subspan(1 + kFrameHeaderBytes));
    ASSERT_TRUE(decoded) << decoded.error().message;
    EXPECT_TRUE(*decoded == sampleMessages()[7]);
}

} // namespace
} // namespace speculum::protocol

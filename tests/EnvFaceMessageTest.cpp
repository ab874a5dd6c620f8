// ENV_FACE on the wire: round trip, and every way a face can be wrong (truncated, over the
// limit, a resolution that disagrees with its texels, a bad MAC) refused with a message that
// names it, before anything of the claimed size is allocated. Also the FRAME's strategy and the
// CONFIG's session nonce the faces' MAC key comes from.
#include "speculum/protocol/auth.h"
#include "speculum/protocol/wire.h"
#include "wire_bytes.h"

#include <gtest/gtest.h>

#include <string>

using namespace speculum;
using namespace speculum::protocol;
using test::Bytes;
using test::le32;
using test::patchPayload;

namespace {

// Odd, so its four bytes appear nowhere else in the payload (FlatBuffers offsets are even).
constexpr std::uint32_t kRes = 113;
const std::string kSessionKey = sessionKey("speculum-test-secret-0123456789", Nonce{1, 2, 3});

EnvFaceMsg sampleFace() {
    EnvFaceMsg face;
    face.frameNumber = 7;
    face.mirror = 3;
    face.face = 2;
    face.resolution = kRes;
    face.format = EnvFaceFormat::Rgba16F;
    face.producer = 4;
    face.texels.assign(std::size_t{kRes} * kRes * 8, 0x11);
    face.texels[5] = 0x3C; // a half-float 1.0's high byte somewhere, for variety
    face.mac = envFaceMac(kSessionKey, face);
    return face;
}

std::string decodeError(const Bytes& frame) {
    auto m = decodeMessage(frame);
    EXPECT_FALSE(m.ok()) << "decoded a frame that should fail";
    return m.ok() ? std::string() : m.error().message;
}

} // namespace

TEST(EnvFaceMessageTest, RoundTripsEveryField) {
    const EnvFaceMsg face = sampleFace();
    auto decoded = decodeMessage(encodeMessage(face));
    ASSERT_TRUE(decoded) << decoded.error().message;
    ASSERT_TRUE(std::holds_alternative<EnvFaceMsg>(*decoded));
    EXPECT_EQ(std::get<EnvFaceMsg>(*decoded), face);
    EXPECT_EQ(std::string(messageTypeName(MessageType::EnvFace)), "ENV_FACE");
    EXPECT_EQ(envFaceBytesPerTexel(EnvFaceFormat::Rgba16F), 8u);
    EXPECT_EQ(envFaceBytesPerTexel(EnvFaceFormat::Rgba8), 4u);
}

TEST(EnvFaceMessageTest, TruncatedFaceIsRefused) {
    Bytes frame = encodeMessage(sampleFace());
    frame.resize(frame.size() - 100);
    const std::string error = decodeError(frame);
    EXPECT_NE(error.find("truncated"), std::string::npos) << error;
    EXPECT_NE(error.find("ENV_FACE"), std::string::npos) << error;
}

TEST(EnvFaceMessageTest, HeaderOverTheLimitIsRefusedBeforeThePayloadArrives) {
    FrameHeader h;
    h.type = MessageType::EnvFace;
    h.payloadLength = static_cast<std::uint32_t>(kMaxEnvFacePayloadBytes + 1);
    const auto head = encodeHeader(h);
    // Only the header is fed: the reader must refuse it from the header alone, so it never
    // waits for (or buffers) the claimed 128 MiB.
    FrameReader reader;
    reader.feed(head);
    auto next = reader.next();
    ASSERT_FALSE(next.ok());
    EXPECT_NE(next.error().message.find("exceeds"), std::string::npos) << next.error().message;
    EXPECT_NE(next.error().message.find("ENV_FACE"), std::string::npos) << next.error().message;
    EXPECT_TRUE(reader.failed());
}

TEST(EnvFaceMessageTest, ResolutionThatDisagreesWithTheTexelsIsRefusedBeforeTheCopy) {
    // Claims the largest face (4096^2 RGBA16F = 128 MiB) over 100 KiB of texels: refused by the
    // size check that runs before any texel is copied, naming both sizes.
    Bytes frame = encodeMessage(sampleFace());
    patchPayload(frame, le32(kRes), le32(4096), test::Occurrence::Only);
    std::string error = decodeError(frame);
    EXPECT_NE(error.find("ENV_FACE texels have 102152 bytes, expected 134217728"),
              std::string::npos)
        << error;

    Bytes small = encodeMessage(sampleFace());
    patchPayload(small, le32(kRes), le32(8), test::Occurrence::Only);
    error = decodeError(small);
    EXPECT_NE(error.find("ENV_FACE resolution 8 outside [16, 4096]"), std::string::npos) << error;

    Bytes big = encodeMessage(sampleFace());
    patchPayload(big, le32(kRes), le32(8192), test::Occurrence::Only);
    error = decodeError(big);
    EXPECT_NE(error.find("ENV_FACE resolution 8192 outside"), std::string::npos) << error;
}

TEST(EnvFaceMessageTest, LimitsAreCheckedOnEncodeToo) {
    EnvFaceMsg face = sampleFace();
    face.texels.pop_back();
    auto encoded = tryEncodeMessage(face);
    ASSERT_FALSE(encoded.ok());
    EXPECT_NE(encoded.error().message.find("ENV_FACE texels have 102151 bytes"), std::string::npos)
        << encoded.error().message;
    face = sampleFace();
    face.face = 6;
    encoded = tryEncodeMessage(face);
    ASSERT_FALSE(encoded.ok());
    EXPECT_NE(encoded.error().message.find("ENV_FACE face 6"), std::string::npos);
    face = sampleFace();
    face.format = static_cast<EnvFaceFormat>(7);
    encoded = tryEncodeMessage(face);
    ASSERT_FALSE(encoded.ok());
    EXPECT_NE(encoded.error().message.find("ENV_FACE format 7"), std::string::npos);
}

TEST(EnvFaceMessageTest, MacBindsEveryFieldAndTheSessionKey) {
    const EnvFaceMsg face = sampleFace();
    EXPECT_TRUE(digestEqual(face.mac, envFaceMac(kSessionKey, face)));
    const std::string otherRun =
        sessionKey("speculum-test-secret-0123456789", Nonce{9, 9, 9}); // a recorded run's key
    EXPECT_FALSE(digestEqual(face.mac, envFaceMac(otherRun, face)));
    const std::string otherSecret = sessionKey("another-secret-0123456789", Nonce{1, 2, 3});
    EXPECT_FALSE(digestEqual(face.mac, envFaceMac(otherSecret, face)));
    auto altered = [&](auto change) {
        EnvFaceMsg copy = face;
        change(copy);
        return !digestEqual(face.mac, envFaceMac(kSessionKey, copy));
    };
    EXPECT_TRUE(altered([](EnvFaceMsg& m) { m.frameNumber = 8; }));
    EXPECT_TRUE(altered([](EnvFaceMsg& m) { m.mirror = 0; }));
    EXPECT_TRUE(altered([](EnvFaceMsg& m) { m.face = 1; }));
    EXPECT_TRUE(altered([](EnvFaceMsg& m) { m.producer = 0; }));
    EXPECT_TRUE(altered([](EnvFaceMsg& m) { m.format = EnvFaceFormat::Rgba8; }));
    EXPECT_TRUE(altered([](EnvFaceMsg& m) { m.texels[100] ^= 1; }));
    // A MAC altered on the wire decodes (the wire checks sizes, not keys): the receiver's
    // envFaceMac check is what refuses it.
    EnvFaceMsg badMac = face;
    badMac.mac[0] ^= 1;
    auto decoded = decodeMessage(encodeMessage(badMac));
    ASSERT_TRUE(decoded) << decoded.error().message;
    EXPECT_FALSE(digestEqual(std::get<EnvFaceMsg>(*decoded).mac,
                             envFaceMac(kSessionKey, std::get<EnvFaceMsg>(*decoded))));
}

TEST(EnvFaceMessageTest, FrameCarriesAConcreteStrategy) {
    FrameMsg frame;
    frame.frameNumber = 3;
    frame.envStrategy = display::EnvStrategy::Split;
    auto decoded = decodeMessage(encodeMessage(frame));
    ASSERT_TRUE(decoded) << decoded.error().message;
    EXPECT_EQ(std::get<FrameMsg>(*decoded).envStrategy, display::EnvStrategy::Split);
    frame.envStrategy = display::EnvStrategy::Auto; // the master's to resolve, never sent
    auto encoded = tryEncodeMessage(frame);
    ASSERT_FALSE(encoded.ok());
    EXPECT_NE(encoded.error().message.find("FRAME envStrategy 5 is not a concrete strategy"),
              std::string::npos)
        << encoded.error().message;
}

TEST(EnvFaceMessageTest, ConfigCarriesTheSessionNonceUnderItsMac) {
    ConfigMsg config;
    config.nodeId = 2;
    config.wallToml = "x";
    config.sessionNonce = Nonce{5, 6, 7};
    auto decoded = decodeMessage(encodeMessage(config));
    ASSERT_TRUE(decoded) << decoded.error().message;
    EXPECT_EQ(std::get<ConfigMsg>(*decoded).sessionNonce, config.sessionNonce);
    const std::string secret = "speculum-test-secret-0123456789";
    ConfigMsg other = config;
    other.sessionNonce[0] = 6;
    EXPECT_FALSE(
        digestEqual(configMac(secret, Nonce{}, config), configMac(secret, Nonce{}, other)));
}

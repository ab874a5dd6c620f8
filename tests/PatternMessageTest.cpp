// PATTERN / PATTERN_DONE on the wire (round trips, every out-of-range field refused with its
// name, on encode and on decode), and the description <-> sequence mapping the node uses to
// build the same images OpenCV's GrayCodePattern sequence holds (test::generatePatterns).
#include "speculum/calibration/calibrate.h"
#include "speculum/calibration/structured_light.h"
#include "speculum/protocol/wire.h"
#include "opencv_gray_code.h"
#include "wire_bytes.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

using namespace speculum;
using namespace speculum::protocol;

namespace {

using test::Bytes;
using test::doubleBytes;
using test::fixCrc;
using test::le32;

std::string decodeError(const Bytes& frame) {
    auto result = decodeMessage(frame);
    return result ? "<decoded fine>" : result.error().message;
}

// Distinctive values so each can be found (once) in the encoded payload.
PatternMsg distinctivePattern() {
    PatternMsg m;
    m.sequence = 0x1122334455667788ull;
    m.spec.kind = display::PatternKind::PhaseShift;
    m.spec.axis = display::PatternAxis::Rows;
    m.spec.plane = 11;
    m.spec.inverse = true;
    m.spec.step = 29;
    m.period = 4096;
    m.steps = 37;
    m.level = 0.7109375;
    m.readback = true;
    return m;
}

} // namespace

TEST(PatternMessageTest, PatternAndAckRoundTrip) {
    std::vector<Message> messages;
    messages.push_back(PatternMsg{});
    messages.push_back(distinctivePattern());
    PatternMsg gray;
    gray.spec.kind = display::PatternKind::GrayCode;
    gray.spec.plane = 3;
    gray.spec.inverse = true;
    messages.push_back(gray);
    messages.push_back(PatternDoneMsg{});
    PatternDoneMsg done;
    done.sequence = 99;
    done.showMicros = 1234;
    done.width = 3;
    done.height = 2;
    done.rgba.assign(24, 7);
    done.rgba[5] = 200;
    done.note = "raw projector pixels, warp bypassed";
    messages.push_back(done);
    for (const Message& m : messages) {
        const Bytes frame = encodeMessage(m);
        auto decoded = decodeMessage(frame);
        ASSERT_TRUE(decoded) << decoded.error().message;
        EXPECT_TRUE(*decoded == m) << messageTypeName(typeOf(m));
    }
    EXPECT_EQ(typeOf(PatternMsg{}), MessageType::Pattern);
    EXPECT_EQ(typeOf(PatternDoneMsg{}), MessageType::PatternDone);
    EXPECT_STREQ(messageTypeName(MessageType::Pattern), "PATTERN");
    EXPECT_STREQ(messageTypeName(MessageType::PatternDone), "PATTERN_DONE");
    // A description, not pixels: any projector size costs the same few bytes.
    EXPECT_LT(encodeMessage(distinctivePattern()).size(), 100u);
    EXPECT_EQ(maxPayloadBytes(MessageType::PatternDone), kMaxTilePayloadBytes);
}

TEST(PatternMessageTest, OutOfRangeFieldsAreRefusedByName) {
    struct Case {
        PatternMsg message;
        std::string needle;
    };
    std::vector<Case> cases;
    auto with = [](auto change) {
        PatternMsg m;
        change(m);
        return m;
    };
    cases.push_back(
        {with([](PatternMsg& m) { m.spec.kind = static_cast<display::PatternKind>(5); }),
         "PATTERN kind 5"});
    cases.push_back({with([](PatternMsg& m) {
                         m.spec.kind = display::PatternKind::Flat;
                         m.spec.drive = {0.5, 1.25, 0.0};
                     }),
                     "PATTERN: flat drive green 1.25 outside [0, 1]"});
    cases.push_back({with([](PatternMsg& m) {
                         m.spec.kind = display::PatternKind::Flat;
                         m.spec.drive = {0.5, 0.5, std::nan("")};
                     }),
                     "flat drive blue nan"});
    cases.push_back({with([](PatternMsg& m) {
                         m.spec.kind = display::PatternKind::Flat;
                         m.level = 0.8;
                     }),
                     "PATTERN level 0.8 with kind 4 flat"});
    cases.push_back({with([](PatternMsg& m) {
                         m.spec.kind = display::PatternKind::White;
                         m.spec.drive = {0.0, 0.1, 0.0};
                     }),
                     "PATTERN drive given with kind 1: only kind 4 flat has one"});
    cases.push_back(
        {with([](PatternMsg& m) { m.spec.axis = static_cast<display::PatternAxis>(2); }),
         "PATTERN axis 2"});
    cases.push_back({with([](PatternMsg& m) { m.period = 12; }), "PATTERN period 12"});
    cases.push_back({with([](PatternMsg& m) { m.period = 2; }), "PATTERN period 2"});
    cases.push_back({with([](PatternMsg& m) { m.period = 32768; }), "PATTERN period 32768"});
    cases.push_back({with([](PatternMsg& m) { m.steps = 3; }), "PATTERN steps 3"});
    cases.push_back({with([](PatternMsg& m) { m.steps = 65; }), "PATTERN steps 65"});
    cases.push_back({with([](PatternMsg& m) { m.spec.step = 4; }), "PATTERN step 4"});
    cases.push_back({with([](PatternMsg& m) { m.spec.plane = 14; }), "PATTERN plane 14"});
    cases.push_back({with([](PatternMsg& m) { m.level = 0.0; }), "PATTERN level 0"});
    cases.push_back({with([](PatternMsg& m) { m.level = 1.5; }), "PATTERN level 1.5"});
    cases.push_back({with([](PatternMsg& m) { m.level = std::nan(""); }), "PATTERN level"});
    for (const Case& c : cases) {
        auto v = validateMessage(c.message);
        ASSERT_FALSE(v) << c.needle;
        EXPECT_ERROR_HAS(v.error().message, c.needle);
        auto e = tryEncodeMessage(c.message);
        ASSERT_FALSE(e) << c.needle;
        EXPECT_ERROR_HAS(e.error().message, c.needle);
    }
    PatternDoneMsg done;
    done.width = 4;
    done.height = 4;
    done.rgba.resize(63);
    auto v = validateMessage(done);
    ASSERT_FALSE(v);
    EXPECT_ERROR_HAS(v.error().message, "PATTERN_DONE rgba has 63 bytes, expected 64 for 4x4");
    done.width = 16385;
    done.height = 1;
    done.rgba.resize(16385 * 4);
    EXPECT_ERROR_HAS(validateMessage(done).error().message, "PATTERN_DONE size 16385x1 exceeds");
}

// A flat (photometric calibration): its drive round-trips exactly, the other kinds' frames are
// byte for byte what they were before the field existed (an older node reads them), and a
// drive of the wrong length, or on another kind, is refused on decode by name.
TEST(PatternMessageTest, FlatDriveRoundTripsAndIsCheckedOnDecode) {
    PatternMsg flat;
    flat.sequence = 42;
    flat.spec.kind = display::PatternKind::Flat;
    flat.spec.drive = {0.1171875, 0.6015625, 0.9921875};
    flat.readback = true;
    const Bytes frame = encodeMessage(flat);
    auto decoded = decodeMessage(frame);
    ASSERT_TRUE(decoded) << decoded.error().message;
    EXPECT_TRUE(*decoded == Message{flat});
    EXPECT_LT(frame.size(), 120u);
    EXPECT_EQ(display::describePattern(flat.spec), "flat 0.117188 0.601562 0.992188");
    // Drive values are found once each in the payload: replace blue by 1.5 and it is refused.
    Bytes bad = frame;
    test::patchPayload(bad, doubleBytes(0.9921875), doubleBytes(1.5), test::Occurrence::Only);
    EXPECT_ERROR_HAS(decodeError(bad), "PATTERN: flat drive blue 1.5 outside [0, 1]");
    // The kind byte turned to white: a drive on another kind.
    PatternMsg white = flat;
    white.spec.kind = display::PatternKind::White;
    white.spec.drive = {0.0, 0.0, 0.0};
    const Bytes whiteFrame = encodeMessage(white);
    EXPECT_LT(whiteFrame.size(), frame.size()); // no drive vector written
    // The kind byte: the one byte 4 whose change to 1 (white) gives the drive-on-another-kind
    // error.
    size_t kindByte = 0;
    int found = 0;
    for (size_t i = kFrameHeaderBytes; i < frame.size(); ++i) {
        if (frame[i] == 4) {
            Bytes probe = frame;
            probe[i] = 1; // white
            fixCrc(probe);
            const std::string e = decodeError(probe);
            if (e.find("only kind 4 flat has one") != std::string::npos) {
                kindByte = i;
                ++found;
            }
        }
    }
    ASSERT_EQ(found, 1) << "the kind byte";
    Bytes asWhite = frame;
    asWhite[kindByte] = 1;
    fixCrc(asWhite);
    EXPECT_ERROR_HAS(decodeError(asWhite), "PATTERN drive has 3 values with kind 1");
    // A flat without its drive (kind 4 on a frame that has none): refused, not shown as black.
    Bytes noDrive = whiteFrame;
    bool patched = false;
    for (size_t i = kFrameHeaderBytes; i < noDrive.size() && !patched; ++i) {
        if (noDrive[i] == 1) {
            Bytes probe = noDrive;
            probe[i] = 4;
            fixCrc(probe);
            if (decodeError(probe).find("PATTERN drive has 0 values with kind 4 flat") !=
                std::string::npos) {
                patched = true;
            }
        }
    }
    EXPECT_TRUE(patched) << "kind 4 without a drive was not refused by name";
}

TEST(PatternMessageTest, MalformedPatternFramesAreRejectedOnDecode) {
    const Bytes good = encodeMessage(distinctivePattern());
    ASSERT_TRUE(decodeMessage(good));
    struct Patch {
        Bytes from, to;
        std::string needle;
    };
    const std::vector<Patch> patches = {
        {doubleBytes(0.7109375), doubleBytes(std::numeric_limits<double>::quiet_NaN()),
         "PATTERN level"},
        {doubleBytes(0.7109375), doubleBytes(1.0000001), "PATTERN level 1"},
        {le32(4096), le32(4097), "PATTERN period 4097"},
        {le32(37), le32(3), "PATTERN steps 3"},
        {le32(29), le32(37), "PATTERN step 37 is not below steps 37"},
        {le32(11), le32(14), "PATTERN plane 14"},
    };
    for (const Patch& p : patches) {
        Bytes bad = good;
        // Only the one occurrence: a patch can never hit the wrong field.
        test::patchPayload(bad, p.from, p.to, test::Occurrence::Only);
        const std::string error = decodeError(bad);
        EXPECT_ERROR_HAS(error, p.needle);
        EXPECT_ERROR_HAS(error, "decodePayload");
    }
    // The kind byte: the only byte that differs between two otherwise equal messages.
    PatternMsg other = distinctivePattern();
    other.spec.kind = display::PatternKind::GrayCode;
    const Bytes gray = encodeMessage(other);
    ASSERT_EQ(gray.size(), good.size());
    std::vector<size_t> differ;
    for (size_t i = kFrameHeaderBytes; i < good.size(); ++i) {
        if (good[i] != gray[i]) {
            differ.push_back(i);
        }
    }
    ASSERT_EQ(differ.size(), 1u);
    Bytes badKind = good;
    badKind[differ[0]] = 9;
    fixCrc(badKind);
    EXPECT_ERROR_HAS(decodeError(badKind), "PATTERN kind 9");
    // Truncated and oversized PATTERN frames fail like every other type.
    EXPECT_ERROR_HAS(decodeError(Bytes(good.begin(), good.end() - 1)), "truncated");
    FrameHeader h;
    h.type = MessageType::Pattern;
    h.payloadLength = static_cast<std::uint32_t>(kMaxSmallPayloadBytes + 1);
    auto over = parseHeader(encodeHeader(h));
    ASSERT_FALSE(over);
    EXPECT_ERROR_HAS(over.error().message, "PATTERN");
}

TEST(PatternMessageTest, DescriptionsMapOneToOneOntoTheSequence) {
    using namespace speculum::display;
    const PatternConfig config{128, 96, 16, 4};
    auto layout = patternLayout(config);
    ASSERT_TRUE(layout);
    auto frames = test::generatePatterns(config);
    ASSERT_TRUE(frames);
    auto set = PatternSet::create(config);
    ASSERT_TRUE(set) << set.error().message;
    ASSERT_EQ(static_cast<int>(frames->size()), layout->count());
    for (int k = 0; k < layout->count(); ++k) {
        const PatternSpec spec = patternSpecAt(*layout, k);
        auto index = patternIndexOf(*layout, spec);
        ASSERT_TRUE(index) << index.error().message;
        EXPECT_EQ(index.value(), k) << describePattern(spec);
        auto image = set->image(spec, 1.0);
        ASSERT_TRUE(image) << image.error().message;
        const GreyImage& expected = (*frames)[static_cast<size_t>(k)];
        ASSERT_EQ(image->size(), expected.pixels.size());
        long differ = 0;
        for (size_t i = 0; i < image->size(); ++i) {
            differ += float((*image)[i]) != expected.pixels[i];
        }
        EXPECT_EQ(differ, 0) << "frame " << k << " (" << describePattern(spec) << ")";
        // At a level the value is round(level * value).
        auto dim = set->image(spec, 0.8);
        ASSERT_TRUE(dim);
        for (size_t i = 0; i < dim->size(); i += 97) {
            EXPECT_EQ((*dim)[i], std::lround(0.8 * expected.pixels[i]));
        }
    }
    EXPECT_EQ(patternSpecAt(*layout, layout->white()).kind, display::PatternKind::White);
    EXPECT_EQ(patternSpecAt(*layout, layout->black()).kind, display::PatternKind::Black);
    EXPECT_EQ(
        patternSpecAt(*layout, layout->grayRow(2, true)),
        (PatternSpec{display::PatternKind::GrayCode, display::PatternAxis::Rows, 2, true, 0}));
    EXPECT_EQ(
        patternSpecAt(*layout, layout->phaseRow(3)),
        (PatternSpec{display::PatternKind::PhaseShift, display::PatternAxis::Rows, 0, false, 3}));

    // What a node answers for a description its projector cannot show.
    auto plane = set->image(
        PatternSpec{display::PatternKind::GrayCode, display::PatternAxis::Columns, 7, false, 0},
        1.0);
    ASSERT_FALSE(plane);
    EXPECT_ERROR_HAS(plane.error().message, "plane 7 outside the 7 Gray-code planes");
    auto step = set->image(
        PatternSpec{display::PatternKind::PhaseShift, display::PatternAxis::Rows, 0, false, 4},
        1.0);
    ASSERT_FALSE(step);
    EXPECT_ERROR_HAS(step.error().message, "step 4 outside the 4 phase steps");
    auto axis = set->image(PatternSpec{display::PatternKind::PhaseShift,
                                       static_cast<display::PatternAxis>(2), 0, false, 0},
                           1.0);
    ASSERT_FALSE(axis);
    EXPECT_ERROR_HAS(axis.error().message, "axis 2");
    // A flat: the same drive on every pixel, round(255 d) per channel; not in the sequence.
    PatternSpec flat;
    flat.kind = display::PatternKind::Flat;
    flat.drive = {0.5, 0.1, 1.0};
    auto rgb = set->rgb(flat, 1.0);
    ASSERT_TRUE(rgb) << rgb.error().message;
    ASSERT_EQ(rgb->size(), size_t{128} * 96 * 3);
    for (size_t i = 0; i < rgb->size(); i += 3 * 131) {
        EXPECT_EQ((*rgb)[i], 128);
        EXPECT_EQ((*rgb)[i + 1], 26);
        EXPECT_EQ((*rgb)[i + 2], 255);
    }
    EXPECT_ERROR_HAS(set->rgb(flat, 0.8).error().message, "PatternSet::rgb: level 0.8 with a flat");
    EXPECT_ERROR_HAS(patternIndexOf(*layout, flat).error().message,
                     "a flat is not part of the structured-light sequence");
    auto greyRgb = set->rgb(patternSpecAt(*layout, layout->grayColumn(1, false)), 1.0);
    auto grey = set->image(patternSpecAt(*layout, layout->grayColumn(1, false)), 1.0);
    ASSERT_TRUE(greyRgb && grey);
    for (size_t i = 0; i < grey->size(); ++i) {
        ASSERT_EQ((*greyRgb)[3 * i + 1], (*grey)[i]);
    }
    auto level = set->image(PatternSpec{}, 0.0);
    ASSERT_FALSE(level);
    EXPECT_ERROR_HAS(level.error().message, "PatternSet::image: level 0");
    EXPECT_THROW((void)patternSpecAt(*layout, layout->count()), ContractViolation);
}

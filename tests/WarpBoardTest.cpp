// The warp board protocol against the device model, without USB: the wire format's encodings
// and CRC, a full upload verified byte for byte, and every failure the node must survive.
#include "warp_board_model.h"

#include "speculum/warpboard/board_output.h"
#include "speculum/warpboard/warp_board.h"
#include "speculum/warpboard/wire_format.h"

#include <gtest/gtest.h>

#include <cmath>
#include <sstream>
#include <string>

namespace speculum::test {
namespace {

using namespace speculum::warpboard;

display::WarpLut sampleWarp(int w, int h, float shift) {
    display::WarpLut lut = display::WarpLut::identity(w, h);
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            float* p = lut.at(x, y);
            p[0] += shift * static_cast<float>(y) / static_cast<float>(h);
            p[2] = 0.5f + 0.5f * static_cast<float>(x) / static_cast<float>(w);
        }
    }
    lut.at(0, 0)[0] = std::nanf(""); // off the screen: NaN must cross the wire unchanged
    return lut;
}

display::ColourCorrection sampleColour(int w, int h) {
    display::ColourCorrection c;
    c.width = w;
    c.height = h;
    c.alpha.assign(static_cast<size_t>(w) * h, 0.75f);
    c.beta.assign(static_cast<size_t>(w) * h, 0.02f);
    c.matrix = {0.9f, 0.1f, 0.0f, 0.0f, 1.0f, 0.0f, 0.05f, 0.0f, 0.95f};
    for (auto& lut : c.inverseTransfer) {
        for (int i = 0; i < display::ColourCorrection::kTransferSize; ++i) {
            lut.push_back(std::pow(i / 1023.0f, 1.0f / 2.4f));
        }
    }
    return c;
}

std::vector<BoardTable> tablesFor(float shift) {
    const display::WarpLut warp = sampleWarp(64, 48, shift);
    const display::ColourCorrection colour = sampleColour(64, 48);
    auto tables = makeBoardTables(warp, &colour);
    EXPECT_TRUE(tables.ok());
    return tables.value();
}

// Every table the board shows is the one the node meant to send, byte for byte.
void expectActive(const WarpBoardModel& model, const std::vector<BoardTable>& tables) {
    for (const BoardTable& t : tables) {
        auto active = model.active(t.kind);
        ASSERT_TRUE(active.has_value()) << tableKindName(t.kind);
        EXPECT_EQ(active->bytes, t.bytes) << tableKindName(t.kind);
        EXPECT_EQ(active->header.width, t.width);
        EXPECT_EQ(active->header.height, t.height);
        EXPECT_EQ(active->header.sha256, t.sha256());
    }
}

TEST(WarpBoardWireTest, Crc32IsTheZlibCrc) {
    const std::string check = "123456789";
    EXPECT_EQ(crc32({reinterpret_cast<const std::uint8_t*>(check.data()), check.size()}),
              0xCBF43926u);
    EXPECT_EQ(crc32({}), 0u);
}

TEST(WarpBoardWireTest, Sha256OfAbc) {
    const std::string abc = "abc";
    EXPECT_EQ(hexOf(sha256({reinterpret_cast<const std::uint8_t*>(abc.data()), abc.size()})),
              "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(WarpBoardWireTest, LayoutsAreLittleEndianAtTheDocumentedOffsets) {
    Capabilities caps{0x0800, 0x0600, 0x01020304, 0x0400, 0x001F, 0x1000};
    const std::vector<std::uint8_t> c = encode(caps);
    ASSERT_EQ(c.size(), Capabilities::kSize);
    EXPECT_EQ(c, (std::vector<std::uint8_t>{0x00, 0x08, 0x00, 0x06, 0x04, 0x03, 0x02, 0x01, 0x00,
                                            0x04, 0x1F, 0x00, 0x00, 0x10, 0x00, 0x00}));
    const std::vector<std::uint8_t> id = encode(Identify{1, "ABC123", "PA99"});
    ASSERT_EQ(id.size(), Identify::kSize);
    EXPECT_EQ(std::string(id.begin(), id.begin() + 4), "SPWB");
    EXPECT_EQ(id[4], 1);
    EXPECT_EQ(std::string(reinterpret_cast<const char*>(&id[8])), "ABC123");
    EXPECT_EQ(std::string(reinterpret_cast<const char*>(&id[40])), "PA99");

    // The document's worked example: chunk 0 of a matrix table, 36 payload bytes.
    std::vector<std::uint8_t> payload(36, 0);
    const std::vector<std::uint8_t> chunk = encodeChunk({TableKind::Matrix, 0, 36}, payload);
    ASSERT_EQ(chunk.size(), 16u + 36u + 4u);
    EXPECT_EQ(std::string(chunk.begin(), chunk.begin() + 4), "SPCK");
    EXPECT_EQ(chunk[4], 5);
    EXPECT_EQ(chunk[12], 36);
    const std::uint32_t crc = crc32(std::span(chunk).first(52));
    EXPECT_EQ(chunk[52], crc & 0xFF);
    EXPECT_EQ(chunk[55], crc >> 24);
    std::span<const std::uint8_t> back;
    bool crcOk = false;
    auto h = decodeChunk(chunk, back, crcOk, "test");
    ASSERT_TRUE(h.ok());
    EXPECT_TRUE(crcOk);
    EXPECT_EQ(back.size(), 36u);
}

std::vector<std::uint8_t> hexBytes(const std::string& text) {
    std::vector<std::uint8_t> out;
    std::istringstream in(text);
    std::string b;
    while (in >> b) {
        out.push_back(static_cast<std::uint8_t>(std::stoul(b, nullptr, 16)));
    }
    return out;
}

// docs/usb-warp-board.md section 9, byte for byte.
TEST(WarpBoardWireTest, WorkedExampleOfTheDocument) {
    const display::WarpLut warp = display::WarpLut::identity(2, 2);
    auto tables = makeBoardTables(warp, nullptr);
    ASSERT_TRUE(tables.ok());
    const BoardTable& matrix = tables->back();
    ASSERT_EQ(matrix.kind, TableKind::Matrix);
    EXPECT_EQ(matrix.bytes, hexBytes("00 00 80 3f 00 00 00 00 00 00 00 00 00 00 00 00 00 00 80 3f "
                                     "00 00 00 00 00 00 00 00 00 00 00 00 00 00 80 3f"));
    EXPECT_EQ(hexOf(matrix.sha256()),
              "64eec129c8d3f58ee6b7ca145b25e312fa82d3d276db5adaedb59aaebb824885");
    TableHeader h{TableKind::Matrix, 1, 3, 3, 1, 36, 36, 1, matrix.sha256()};
    EXPECT_EQ(encode(h),
              hexBytes("05 01 00 00 03 00 03 00 01 00 00 00 24 00 00 00 24 00 00 00 01 00 00 00 "
                       "64 ee c1 29 c8 d3 f5 8e e6 b7 ca 14 5b 25 e3 12 fa 82 d3 d2 76 db 5a da "
                       "ed b5 9a ae bb 82 48 85"));
    const std::vector<std::uint8_t> chunk = encodeChunk({TableKind::Matrix, 0, 36}, matrix.bytes);
    EXPECT_EQ(chunk,
              hexBytes("53 50 43 4b 05 00 00 00 00 00 00 00 24 00 00 00 00 00 80 3f 00 00 00 00 "
                       "00 00 00 00 00 00 00 00 00 00 80 3f 00 00 00 00 00 00 00 00 00 00 00 00 "
                       "00 00 80 3f af 44 2a e2"));
    BoardStatus staged{StatusCode::Ok, BoardState::Staged, 5, 1, 0, 0};
    EXPECT_EQ(encode(staged), hexBytes("00 02 05 00 01 00 00 00 00 00 00 00 00 00 00 00"));
    EXPECT_EQ(encode(FirmwareVersion{1, 2, 0, 1}), hexBytes("01 00 02 00 00 00 01 00"));
}

TEST(WarpBoardWireTest, ShortRepliesAreRefusedBeforeUse) {
    std::vector<std::uint8_t> shortCaps(Capabilities::kSize - 1, 0);
    auto caps = decodeCapabilities(shortCaps, "WarpBoard::connect");
    ASSERT_FALSE(caps.ok());
    EXPECT_NE(caps.error().message.find("15 bytes"), std::string::npos) << caps.error().message;
}

TEST(WarpBoardTest, TablesCarryWarpAndColourAsFloat32LittleEndian) {
    const std::vector<BoardTable> tables = tablesFor(0.01f);
    ASSERT_EQ(tables.size(), 5u);
    EXPECT_EQ(tables[0].kind, TableKind::Warp);
    EXPECT_EQ(tables[0].bytes.size(), 64u * 48u * 3u * 4u);
    EXPECT_EQ(tables[3].kind, TableKind::Transfer);
    EXPECT_EQ(tables[3].width, display::ColourCorrection::kTransferSize);
    EXPECT_EQ(tables[3].height, 3);
    EXPECT_EQ(tables[4].bytes.size(), 36u);
    // 0.9f = 0x3F666666, little-endian.
    EXPECT_EQ(tables[4].bytes[0], 0x66);
    EXPECT_EQ(tables[4].bytes[3], 0x3F);
}

TEST(WarpBoardTest, FullUploadIsStoredByteForByteAndVerified) {
    auto model = std::make_shared<WarpBoardModel>();
    auto board = WarpBoard::connect(std::make_unique<ModelTransport>(model));
    ASSERT_TRUE(board.ok()) << board.error().message;
    EXPECT_EQ(board->identity().serial, "ABC123");
    const std::vector<BoardTable> tables = tablesFor(0.01f);
    auto report = board->upload(tables);
    ASSERT_TRUE(report.ok()) << report.error().message;
    EXPECT_FALSE(report->unchanged);
    EXPECT_EQ(report->generation, 1u);
    EXPECT_EQ(model->chunksAccepted(), report->chunks);
    expectActive(*model, tables);

    // The same tables again: the stored hashes match, nothing is sent.
    auto again = board->upload(tables);
    ASSERT_TRUE(again.ok()) << again.error().message;
    EXPECT_TRUE(again->unchanged);
    EXPECT_EQ(again->chunks, 0);
    EXPECT_EQ(model->generation(), 1u);
}

TEST(WarpBoardTest, CorruptedChunkIsCaughtByTheCrcAndNothingIsCommitted) {
    auto model = std::make_shared<WarpBoardModel>();
    auto transport = std::make_unique<ModelTransport>(model);
    ModelTransport* link = transport.get();
    auto board = WarpBoard::connect(std::move(transport));
    ASSERT_TRUE(board.ok());
    const std::vector<BoardTable> before = tablesFor(0.01f);
    ASSERT_TRUE(board->upload(before).ok());
    link->corruptBulk(3);
    auto report = board->upload(tablesFor(0.02f));
    ASSERT_FALSE(report.ok());
    EXPECT_NE(report.error().message.find("chunk 3"), std::string::npos) << report.error().message;
    EXPECT_EQ(model->badCrcChunks(), 1);
    expectActive(*model, before);
    EXPECT_EQ(model->generation(), 1u);
}

TEST(WarpBoardTest, WrongFirmwareVersionIsRefused) {
    WarpBoardModel::Config config;
    config.firmware.wireVersion = 2;
    auto model = std::make_shared<WarpBoardModel>(config);
    auto board = WarpBoard::connect(std::make_unique<ModelTransport>(model));
    ASSERT_FALSE(board.ok());
    EXPECT_NE(board.error().message.find("wrong firmware version"), std::string::npos)
        << board.error().message;
    EXPECT_NE(board.error().message.find("WarpBoard::connect"), std::string::npos);
}

TEST(WarpBoardTest, TableLargerThanTheBoardIsRefusedBeforeSending) {
    WarpBoardModel::Config config;
    config.caps.maxWidth = 32;
    auto model = std::make_shared<WarpBoardModel>(config);
    auto board = WarpBoard::connect(std::make_unique<ModelTransport>(model));
    ASSERT_TRUE(board.ok());
    auto report = board->upload(tablesFor(0.01f));
    ASSERT_FALSE(report.ok());
    EXPECT_NE(report.error().message.find("larger than the board can hold"), std::string::npos)
        << report.error().message;
    for (std::uint8_t r : model->requests()) {
        EXPECT_NE(r, static_cast<std::uint8_t>(Request::BeginTable));
    }
}

TEST(WarpBoardTest, UnplugMidUploadKeepsThePreviousTablesAndFallsBack) {
    auto model = std::make_shared<WarpBoardModel>();
    const std::vector<BoardTable> before = tablesFor(0.01f);
    {
        auto first = BoardOutput::attach(std::make_unique<ModelTransport>(model), before);
        ASSERT_TRUE(first.ok()) << first.error().message;
        EXPECT_EQ((*first)->note(), "warp on USB board ABC123");
    }
    auto transport = std::make_unique<ModelTransport>(model);
    transport->unplugAfterBulk(4);
    auto second = BoardOutput::attach(std::move(transport), tablesFor(0.02f));
    ASSERT_FALSE(second.ok());
    EXPECT_NE(second.error().message.find("unplugged during the upload"), std::string::npos)
        << second.error().message;
    expectActive(*model, before);
    EXPECT_EQ(model->generation(), 1u);
}

} // namespace
} // namespace speculum::test

// The file readers refuse hostile and broken files with an error naming the file and the
// problem, before they allocate what the file claims: OBJ (size, non-finite or absurd vertices,
// face indices out of range), Radiance HDR and PFM headers (pixels against a limit and against
// the file's size), warp tables (infinite or absurd coordinates) and the scene and wall TOML
// (size, scale, transforms). The "huge" files are sparse: they cost the disk nothing, and a
// reader that read or allocated what they claim would show in resident memory.

#include "speculum/calibration/camera_source.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/common/dome.h"
#include "speculum/common/image.h"
#include "speculum/common/mesh.h"
#include "speculum/common/pfm.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/display/colour_correction.h"
#include "speculum/display/warp_lut.h"
#include "speculum/protocol/auth.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace speculum {
namespace {

std::filesystem::path dir() {
    static const std::filesystem::path d = test::outputDir("FileLimitsTest");
    return d;
}

std::filesystem::path writeText(const std::string& name, const std::string& text) {
    const auto path = dir() / name;
    std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
    return path;
}

// `header` followed by zeros up to `size` bytes, as a sparse file.
std::filesystem::path writeSparse(const std::string& name, const std::string& header,
                                  std::uintmax_t size) {
    const auto path = writeText(name, header);
    std::filesystem::resize_file(path, size);
    return path;
}

std::size_t residentBytes() {
    std::ifstream statm("/proc/self/statm");
    std::size_t size = 0;
    std::size_t resident = 0;
    statm >> size >> resident;
    return resident * static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
}

// Runs `read` and checks resident memory grew by less than 32 MiB across it (what a header's
// claim would have cost is hundreds of MiB to GB).
template <typename F> void expectNoBigAllocation(F read) {
    const std::size_t before = residentBytes();
    read();
    const std::size_t after = residentBytes();
    EXPECT_LT(after, before + (std::size_t{32} << 20))
        << "RSS grew from " << before << " to " << after << " bytes";
}

const char* kTriangle = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";

TEST(FileLimitsTest, ObjValidFileLoads) {
    auto mesh =
        loadObj(writeText("ok.obj", std::string(kTriangle) + "vn 0 0 1\nf 1//1 2//1 -1//1\n"));
    ASSERT_TRUE(mesh) << mesh.error().message;
    EXPECT_EQ(mesh->indices.size(), 3u);
}

TEST(FileLimitsTest, ObjMaterialLibrariesAreNeverOpened) {
    // The scene sets every material; an mtllib naming a device or a huge file beside the mesh
    // must cost nothing (tinyobjloader would read either unbounded).
    const auto huge = writeSparse("huge.mtl", "newmtl a\n", std::uintmax_t{2} << 30);
    expectNoBigAllocation([&] {
        auto mesh = loadObj(writeText("mtllib.obj", "mtllib /dev/zero\nmtllib huge.mtl\n" +
                                                        std::string(kTriangle) + "f 1 2 3\n"));
        ASSERT_TRUE(mesh) << mesh.error().message;
        EXPECT_EQ(mesh->indices.size(), 3u);
    });
    std::filesystem::remove(huge);
}

TEST(FileLimitsTest, ObjNonFiniteAndAbsurdVerticesAreRejectedWithFileAndLine) {
    for (const auto& [name, line, needle] :
         std::vector<std::tuple<std::string, std::string, std::string>>{
             {"nan.obj", "v nan 0 0", "vertex coordinate 'nan' is not finite"},
             {"inf.obj", "v 0 -inf 0", "vertex coordinate '-inf' is not finite"},
             {"huge.obj", "v 0 0 1e30", "vertex coordinate 1e30 is beyond the 1e6 limit"},
             {"overflow.obj", "v 1e400 0 0", "is not finite"},
             {"word.obj", "v 0 zero 0", "'zero' is not a number"},
             {"short.obj", "v 0 0", "'v' needs 3 numbers"},
         }) {
        const auto file = writeText(name, std::string(kTriangle) + line + "\nf 1 2 3\n");
        auto mesh = loadObj(file);
        ASSERT_FALSE(mesh) << name;
        EXPECT_ERROR_HAS(mesh.error().message, "loadObj: '" + file.string() + "' line 4");
        EXPECT_ERROR_HAS(mesh.error().message, needle);
    }
}

TEST(FileLimitsTest, ObjFaceIndicesOutOfRangeAreRejected) {
    for (const auto& [name, face, needle] :
         std::vector<std::tuple<std::string, std::string, std::string>>{
             {"f-vertex.obj", "f 1 2 9", "face vertex index 9 is out of range (3 vertices so far)"},
             {"f-zero.obj", "f 0 1 2", "face vertex index 0 is out of range"},
             {"f-relative.obj", "f -1 -2 -4", "face vertex index -4 is out of range"},
             {"f-normal.obj", "f 1//1 2//1 3//2", "face normal index 1 is out of range"},
             {"f-texture.obj", "f 1/5 2/5 3/5", "face texture index 5 is out of range"},
             {"f-two.obj", "f 1 2", "a face needs at least 3 corners"},
         }) {
        const auto file = writeText(name, std::string(kTriangle) + face + "\n");
        auto mesh = loadObj(file);
        ASSERT_FALSE(mesh) << name;
        EXPECT_ERROR_HAS(mesh.error().message, "'" + file.string() + "' line 4");
        EXPECT_ERROR_HAS(mesh.error().message, needle);
    }
}

TEST(FileLimitsTest, ObjHugeIndicesAreOutOfRangeNotOverflow) {
    // strtoll saturates these at LLONG_MIN / LLONG_MAX (found by fuzz_obj).
    for (const char* index : {"-44444444444444444444444", "99999999999999999999999"}) {
        const auto file =
            writeText("huge-index.obj", std::string(kTriangle) + "f 1 2 " + index + "\n");
        auto mesh = loadObj(file);
        ASSERT_FALSE(mesh) << index;
        EXPECT_ERROR_HAS(mesh.error().message, "is out of range");
    }
}

TEST(FileLimitsTest, ObjOverTheLimitIsRefusedBeforeReading) {
    const auto file = writeSparse("big.obj", kTriangle, kMaxObjFileBytes + 1);
    expectNoBigAllocation([&] {
        auto mesh = loadObj(file);
        ASSERT_FALSE(mesh);
        EXPECT_ERROR_HAS(mesh.error().message, "loadObj: mesh file '" + file.string() + "'");
        EXPECT_ERROR_HAS(mesh.error().message, "more than the 512 MiB limit");
    });
    std::filesystem::remove(file);
}

TEST(FileLimitsTest, ObjLineWithoutEndIsRefused) {
    const auto file = writeText("longline.obj", "v " + std::string(200000, '1'));
    auto mesh = loadObj(file);
    ASSERT_FALSE(mesh);
    EXPECT_ERROR_HAS(mesh.error().message, "line 1 is longer than 64 KiB");
}

TEST(FileLimitsTest, HdrHeaderClaimingMoreThanItsBytesIsRefusedBeforeAllocating) {
    const std::string header = "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 16384 +X 16384\n";
    // 84 bytes in all: what a tiny hostile probe looks like.
    const auto small = writeText("claims.hdr", header + std::string(84 - header.size(), '\x02'));
    expectNoBigAllocation([&] {
        auto image = readImageRGBF(small);
        ASSERT_FALSE(image);
        EXPECT_ERROR_HAS(image.error().message, small.string());
        EXPECT_ERROR_HAS(image.error().message, "pixel limit");
    });
    const std::string fits = "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 8192 +X 8192\n";
    const auto sparse = writeSparse("claims-sparse.hdr", fits + std::string(8, '\x02'), 1u << 20);
    expectNoBigAllocation([&] {
        auto image = readImageRGBF(sparse);
        ASSERT_FALSE(image);
        EXPECT_ERROR_HAS(image.error().message, "cannot encode the 8192x8192 pixels");
    });
    const auto huge = writeSparse("huge.hdr", header, std::uintmax_t{1} << 30);
    expectNoBigAllocation([&] {
        auto image = readImageRGBF(huge);
        ASSERT_FALSE(image);
        EXPECT_ERROR_HAS(image.error().message, "1073741824 bytes");
    });
    std::filesystem::remove(huge);
}

TEST(FileLimitsTest, CorruptHdrNamesTheFile) {
    const auto file = writeText("corrupt.hdr", "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 2 +X 8\n" +
                                                   std::string("\x02\x02\x00\x08\xff\x01", 6) +
                                                   std::string(200, '\x01'));
    auto image = readImageRGBF(file);
    ASSERT_FALSE(image);
    EXPECT_ERROR_HAS(image.error().message, "'" + file.string() + "'");
    EXPECT_ERROR_HAS(image.error().message, "corrupt");
}

TEST(FileLimitsTest, PfmHeaderIsCheckedAgainstTheLimitAndTheFileSize) {
    // The 84-byte header claiming 16384^2, as a file of 84 bytes and as a sparse one
    // of the 3 GiB the raster needs.
    const std::string header = "PF\n16384 16384\n-1.0\n";
    const auto small = writeText("claims.pfm", header + std::string(84 - header.size(), '\0'));
    expectNoBigAllocation([&] {
        PfmRead r = readPfmFile(small);
        EXPECT_EQ(r.failure, PfmFailure::Header);
        EXPECT_ERROR_HAS(r.reason, "more than 67108864 pixels");
    });
    const auto sparse =
        writeSparse("claims-sparse.pfm", header, std::uintmax_t{16384} * 16384 * 12 + 64);
    expectNoBigAllocation([&] {
        auto warp = display::readPfm(sparse);
        ASSERT_FALSE(warp);
        EXPECT_ERROR_HAS(warp.error().message, sparse.string());
        EXPECT_ERROR_HAS(warp.error().message, "more than 67108864 pixels");
    });
    std::filesystem::remove(sparse);
    // Within the pixel limit but more than the file holds.
    const auto truncated =
        writeText("truncated.pfm", "PF\n4096 4096\n-1.0\n" + std::string(100, 0));
    expectNoBigAllocation([&] {
        PfmRead r = readPfmFile(truncated);
        EXPECT_EQ(r.failure, PfmFailure::Truncated);
    });
}

std::filesystem::path writeWarp(const std::string& name, int w, int h, float u0, float v0) {
    display::WarpLut lut = display::WarpLut::identity(w, h);
    lut.at(1, 0)[0] = u0;
    lut.at(1, 0)[1] = v0;
    const auto path = dir() / name;
    EXPECT_TRUE(display::writePfm(lut, path));
    return path;
}

TEST(FileLimitsTest, WarpTableSizeIsCheckedFromTheHeader) {
    const auto file =
        writeSparse("warp-big.pfm", "PF\n4096 4096\n-1.0\n", std::uintmax_t{4096} * 4096 * 12 + 64);
    expectNoBigAllocation([&] {
        auto warp = display::readPfm(file, display::RowOrder::BottomUp, 128, 96);
        ASSERT_FALSE(warp);
        EXPECT_ERROR_HAS(warp.error().message, "has the wrong size 4096x4096, 128x96 needed");
    });
    std::filesystem::remove(file);
}

TEST(FileLimitsTest, WarpTableNaNMarksOffScreenInfAndAbsurdAreRejected) {
    const float inf = std::numeric_limits<float>::infinity();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    auto ok = display::readPfm(writeWarp("warp-nan.pfm", 8, 4, nan, nan));
    ASSERT_TRUE(ok) << "NaN is the format's 'off the screen': " << ok.error().message;
    EXPECT_TRUE(std::isnan(ok->at(1, 0)[0]));
    for (const auto& [name, u, v, needle] :
         std::vector<std::tuple<std::string, float, float, std::string>>{
             {"warp-inf.pfm", inf, 0.5f, "u = inf at pixel (1, 0)"},
             {"warp-minf.pfm", 0.5f, -inf, "v = -inf at pixel (1, 0)"},
             {"warp-huge.pfm", 1e30f, 0.5f, "at pixel (1, 0)"},
         }) {
        const auto file = writeWarp(name, 8, 4, u, v);
        auto warp = display::readPfm(file);
        ASSERT_FALSE(warp) << name;
        EXPECT_ERROR_HAS(warp.error().message, file.string());
        EXPECT_ERROR_HAS(warp.error().message, needle);
        EXPECT_ERROR_HAS(warp.error().message, "not a finite value within 1000 tiles");
    }
}

std::string sceneWithObject(const std::string& objectLines) {
    return "[scene]\nname = \"t\"\n[[material]]\nname = \"m\"\ntype = \"diffuse\"\n"
           "[[object]]\nname = \"o\"\nmesh = \"sphere\"\nmaterial = \"m\"\n" +
           objectLines + "\n";
}

TEST(FileLimitsTest, SceneScaleAndTransformsAreChecked) {
    ASSERT_TRUE(parseScene(sceneWithObject("scale = [1.0, 2.0, 0.5]"), "ok", "."));
    for (const auto& [line, needle] : std::vector<std::pair<std::string, std::string>>{
             {"scale = [-1.0, 1.0, 1.0]", "scale"},
             {"scale = [0.0, 1.0, 1.0]", "scale"},
             {"scale = [1.0, nan, 1.0]", "must be finite"},
             {"scale = [1.0, inf, 1.0]", "must be finite"},
             {"position = [1e30, 0.0, 0.0]", "position"},
             {"position = [0.0, -inf, 0.0]", "must be finite"},
             {"rotation_deg = [1e30, 0.0, 0.0]", "rotation_deg"},
             {"bob_amplitude = [0.0, 1e9, 0.0]", "bob_amplitude"},
         }) {
        auto scene = parseScene(sceneWithObject(line), "scene.toml", ".");
        ASSERT_FALSE(scene) << line;
        EXPECT_ERROR_HAS(scene.error().message, "scene.toml");
        EXPECT_ERROR_HAS(scene.error().message, needle);
    }
}

TEST(FileLimitsTest, TomlFilesOverTheirLimitAreRefusedBeforeReading) {
    const auto scene = writeSparse("big-scene.toml", "[scene]\n", std::uintmax_t{2} << 30);
    const auto wall = writeSparse("big-wall.toml", "[wall]\n", std::uintmax_t{2} << 30);
    expectNoBigAllocation([&] {
        auto s = loadScene(scene);
        ASSERT_FALSE(s);
        EXPECT_ERROR_HAS(s.error().message, "loadScene: scene file '" + scene.string() + "'");
        EXPECT_ERROR_HAS(s.error().message, "more than the 1 MiB limit");
        auto w = loadWallConfig(wall);
        ASSERT_FALSE(w);
        EXPECT_ERROR_HAS(w.error().message, "loadWallConfig: wall config file");
        EXPECT_ERROR_HAS(w.error().message, "more than the 1 MiB limit");
    });
    // The calibration and colour files, and the shared secret: small by nature, bounded too.
    const auto big = writeSparse("big.toml", "[rig]\n", std::uintmax_t{2} << 30);
    expectNoBigAllocation([&] {
        auto rig = calibration::loadRig(big, defaultWall());
        ASSERT_FALSE(rig);
        EXPECT_ERROR_HAS(rig.error().message, "SimRig::load: rig file '" + big.string() + "'");
        auto camera = calibration::loadCameraModel(big, makeDomeModel(defaultWall().dome));
        ASSERT_FALSE(camera);
        EXPECT_ERROR_HAS(camera.error().message, "CameraModel::load: camera model file");
        auto colour = display::readColourCorrection(big, 64, 48);
        ASSERT_FALSE(colour);
        EXPECT_ERROR_HAS(colour.error().message, "readColourCorrection: colour file");
        auto secret = protocol::readSecretFile(big);
        ASSERT_FALSE(secret);
        EXPECT_ERROR_HAS(secret.error().message, "readSecretFile: secret file");
    });
    std::filesystem::remove(big);
    auto notFile = loadScene(dir());
    ASSERT_FALSE(notFile);
    EXPECT_ERROR_HAS(notFile.error().message, "is not a regular file");
    std::filesystem::remove(scene);
    std::filesystem::remove(wall);
}

} // namespace
} // namespace speculum

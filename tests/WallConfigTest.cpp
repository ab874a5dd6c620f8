// Wall configuration: defaults, strict TOML parsing (every malformed input names its key),
// canonical round-trip, the shipped deploy/config/paper-wall.toml, scaledDown().

#include "speculum/common/check.h"
#include "speculum/common/wall.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace speculum {
namespace {

// SPECULUM_SOURCE_DIR comes from speculum_testsupport's compile definitions; used directly so
// this test does not pull in the image helpers of test_support.cpp.
std::filesystem::path shippedWallFile() {
    return std::filesystem::path(SPECULUM_SOURCE_DIR) / "deploy" / "config" / "paper-wall.toml";
}

bool contains(const std::string& haystack, const std::string& needle) {
    return haystack.find(needle) != std::string::npos;
}

std::string projectorEntries(const std::vector<int>& ids) {
    std::string s;
    for (int id : ids) {
        s += "[[projector]]\nid = " + std::to_string(id) + "\n";
    }
    return s;
}

// A temp folder per test, removed at the end.
class TempDir {
public:
    explicit TempDir(const std::string& name)
        : mPath(std::filesystem::temp_directory_path() /
                ("speculum-wallconfig-" + name + "-" + std::to_string(::getpid()))) {
        std::filesystem::create_directories(mPath);
    }
    ~TempDir() {
        std::error_code ec;
        std::filesystem::remove_all(mPath, ec);
    }
    const std::filesystem::path& path() const { return mPath; }

private:
    std::filesystem::path mPath;
};

TEST(WallConfigTest, DefaultIsThePaperDome) {
    WallConfig w = defaultWall();
    EXPECT_EQ(w.screenType, ScreenType::Dome);
    EXPECT_EQ(w.name, "paper-3x2-dome");
    EXPECT_EQ(w.eye, glm::dvec3(0.0, 0.1, 0.0));
    EXPECT_EQ(w.dome.radius, 2.0);
    EXPECT_EQ(w.totalWidth(), 2868);
    EXPECT_EQ(w.totalHeight(), 1460);
    // The dome and its planar variant differ in the screen and the eye only.
    WallConfig p = planarWall();
    p.screenType = w.screenType;
    p.eye = w.eye;
    p.name = w.name;
    EXPECT_EQ(p, w);
}

TEST(WallConfigTest, PlanarIsThePaperGridOnAFlatScreen) {
    WallConfig w = planarWall();
    EXPECT_EQ(w.columns, 3);
    EXPECT_EQ(w.rows, 2);
    EXPECT_EQ(w.nodeCount(), 6);
    EXPECT_EQ(w.totalWidth(), 2868);
    EXPECT_EQ(w.totalHeight(), 1460);
    EXPECT_EQ(w.screenType, ScreenType::Planar);
    EXPECT_EQ(w.eye, glm::dvec3(0.0, 0.0, 2.5));
    EXPECT_EQ(w.cluster.port, 7600);
    ASSERT_EQ(w.projectors.size(), 6u);
    for (int id = 0; id < 6; ++id) {
        EXPECT_EQ(w.projectors[id].id, id);
        EXPECT_EQ(w.projectors[id].column, id % 3);
        EXPECT_EQ(w.projectors[id].row, id / 3);
        EXPECT_EQ(w.projectors[id].host, "127.0.0.1");
        EXPECT_TRUE(w.projectors[id].calibration.empty());
    }
    // 1 mm per pixel in both directions: the defaults pass their own aspect check exactly.
    EXPECT_DOUBLE_EQ(w.planar.width / w.totalWidth(), 0.001);
    EXPECT_DOUBLE_EQ(w.planar.height / w.totalHeight(), 0.001);
}

TEST(WallConfigTest, TileRectsCoverTheWall) {
    WallConfig w = defaultWall();
    EXPECT_EQ(w.tileRect(0), (PixelRect{0, 0, 1024, 768}));
    EXPECT_EQ(w.tileRect(1), (PixelRect{922, 0, 1024, 768}));
    EXPECT_EQ(w.tileRect(5), (PixelRect{1844, 692, 1024, 768}));
    PixelRect last = w.tileRect(w.nodeCount() - 1);
    EXPECT_EQ(last.x + last.width, w.totalWidth());
    EXPECT_EQ(last.y + last.height, w.totalHeight());
    EXPECT_THROW((void)w.tileRect(6), ContractViolation);
    EXPECT_THROW((void)w.tileRect(-1), ContractViolation);
}

TEST(WallConfigTest, EmptyDocumentIsTheDefault) {
    auto w = parseWallConfig("", "empty.toml");
    ASSERT_TRUE(w.ok()) << w.error().message;
    EXPECT_EQ(*w, defaultWall());
}

TEST(WallConfigTest, DefaultRoundTrips) {
    const std::string text = wallConfigToToml(defaultWall());
    auto w = parseWallConfig(text, "roundtrip.toml");
    ASSERT_TRUE(w.ok()) << w.error().message << "\n" << text;
    EXPECT_EQ(*w, defaultWall());
    // Canonical: writing the parsed config again gives the same text.
    EXPECT_EQ(wallConfigToToml(*w), text);
}

TEST(WallConfigTest, NonTrivialConfigRoundTripsBitExactly) {
    WallConfig w = defaultWall();
    w.name = "odd \"name\" with \\ and\ttab";
    w.columns = 4;
    w.rows = 3;
    w.tileWidth = 1920;
    w.tileHeight = 1080;
    w.overlapX = 0;
    w.overlapY = 333;
    // Doubles that have no short decimal form catch any precision loss in the writer.
    w.planar.center = glm::dvec3(0.1 + 0.2, -1.0 / 3.0, 1e-17);
    w.planar.normal = glm::dvec3(0.2, -0.1, 1.0);
    w.planar.up = glm::dvec3(0.01, 1.0, 0.0);
    w.planar.width = std::sqrt(2.0) * 3.0;
    w.planar.height = w.totalHeight() * (w.planar.width / w.totalWidth());
    w.dome.radius = std::acos(-1.0);
    w.dome.zenith = glm::dvec3(0.0, 0.0, 1.0);
    w.dome.forward = glm::dvec3(1.0, 1e-300, 0.0);
    w.eye = glm::dvec3(1.3, -0.6, 2.0 / 7.0);
    w.nearPlane = 0.012345678901234567;
    w.farPlane = 1e7;
    w.cluster.listenAddress = "0.0.0.0";
    w.cluster.port = 0;
    w.cluster.secretFile = "../secrets/wall.secret";
    w.cluster.joinTimeoutMs = 1;
    w.cluster.frameTimeoutMs = 2147483647;
    w.projectors.clear();
    for (int id = 0; id < w.nodeCount(); ++id) {
        ProjectorConfig p;
        p.id = id;
        p.column = id % w.columns;
        p.row = id / w.columns;
        p.host = "10.0.0." + std::to_string(10 + id);
        p.calibration = id % 2 ? "calib/p" + std::to_string(id) + ".json" : "";
        w.projectors.push_back(p);
    }
    const std::string text = wallConfigToToml(w);
    auto back = parseWallConfig(text, "roundtrip.toml");
    ASSERT_TRUE(back.ok()) << back.error().message << "\n" << text;
    EXPECT_EQ(*back, w) << text;

    // The dome type and an unused, inconsistent planar section survive too.
    w.screenType = ScreenType::Dome;
    w.planar.height = 5.0;
    auto dome = parseWallConfig(wallConfigToToml(w), "dome.toml");
    ASSERT_TRUE(dome.ok()) << dome.error().message;
    EXPECT_EQ(*dome, w);
}

TEST(WallConfigTest, ShippedPaperDomeEqualsDefault) {
    const auto file = shippedWallFile().parent_path() / "paper-dome.toml";
    auto w = loadWallConfig(file);
    ASSERT_TRUE(w.ok()) << w.error().message;
    WallConfig loaded = *w;
    loaded.sourceFile.clear();
    EXPECT_EQ(loaded, defaultWall());
}

TEST(WallConfigTest, PlanarTypeDefaultsToThePlanarEye) {
    auto w = parseWallConfig("[screen]\ntype = \"planar\"\n", "planar.toml");
    ASSERT_TRUE(w.ok()) << w.error().message;
    EXPECT_EQ(*w, planarWall());
}

TEST(WallConfigTest, ShippedPaperWallEqualsPlanar) {
    auto w = loadWallConfig(shippedWallFile());
    ASSERT_TRUE(w.ok()) << w.error().message;
    EXPECT_EQ(w->sourceFile, shippedWallFile());
    EXPECT_EQ(w->resolve("cluster.secret"),
              (shippedWallFile().parent_path() / "cluster.secret").lexically_normal());
    WallConfig loaded = *w;
    loaded.sourceFile.clear();
    EXPECT_EQ(loaded, planarWall());
}

TEST(WallConfigTest, ProjectorsAreSortedByIdAndMayBeOmitted) {
    const std::string text = "[[projector]]\nid = 1\nhost = \"b\"\n"
                             "[[projector]]\nid = 0\nhost = \"a\"\ncalibration = \"a.json\"\n"
                             "[wall]\ncolumns = 2\nrows = 1\n"
                             "[screen.planar]\nwidth = 1.946\nheight = 0.768\n";
    auto w = parseWallConfig(text, "two.toml");
    ASSERT_TRUE(w.ok()) << w.error().message;
    ASSERT_EQ(w->projectors.size(), 2u);
    EXPECT_EQ(w->projectors[0].host, "a");
    EXPECT_EQ(w->projectors[0].calibration, "a.json");
    EXPECT_EQ(w->projectors[1].host, "b");
    EXPECT_EQ(w->projectors[1].column, 1);
    EXPECT_EQ(w->projectors[1].row, 0);
}

TEST(WallConfigTest, IntegersAreAcceptedForFloatingPointKeys) {
    auto w = parseWallConfig("[viewer]\neye = [0, 0, 3]\nfar = 100\n", "ints.toml");
    ASSERT_TRUE(w.ok()) << w.error().message;
    EXPECT_EQ(w->eye, glm::dvec3(0.0, 0.0, 3.0));
    EXPECT_EQ(w->farPlane, 100.0);
}

struct MalformedCase {
    const char* label;
    std::string toml;
    std::vector<std::string> mustContain; // every one of these appears in the message
};

TEST(WallConfigTest, MalformedInputNamesTheKey) {
    const std::vector<MalformedCase> cases = {
        {"unknown key", "[wall]\ncolums = 3\n", {"paper.toml", "unknown key 'wall.colums'"}},
        {"unknown table", "[walls]\ncolumns = 3\n", {"unknown key 'walls'"}},
        {"unknown nested key",
         "[screen.planar]\nnormals = [0, 0, 1]\n",
         {"unknown key 'screen.planar.normals'"}},
        {"unknown projector key",
         "[[projector]]\nid = 0\nhots = \"x\"\n",
         {"unknown key 'projector[0].hots'"}},
        {"string for integer", "[wall]\ncolumns = \"3\"\n", {"wall.columns", "integer", "string"}},
        {"float for integer", "[wall]\ncolumns = 3.0\n", {"wall.columns", "integer"}},
        {"string for number", "[viewer]\nnear = \"0.1\"\n", {"viewer.near", "number"}},
        {"bool for string",
         "[cluster]\nlisten_address = true\n",
         {"cluster.listen_address", "string"}},
        {"scalar for table", "wall = 3\n", {"wall", "table"}},
        {"table for projector array", "[projector]\nid = 0\n", {"projector", "array of tables"}},
        {"overlap too large",
         "[wall]\noverlap_x = 1024\n",
         {"WallConfig::parse (paper.toml): wall.overlap_x = 1024 must be smaller than "
          "wall.tile_width (1024)"}},
        {"overlap_y too large", "[wall]\noverlap_y = 900\n", {"wall.overlap_y", "tile_height"}},
        {"negative overlap", "[wall]\noverlap_y = -1\n", {"wall.overlap_y = -1"}},
        {"nan", "[viewer]\nnear = nan\n", {"viewer.near", "finite"}},
        {"inf", "[viewer]\nfar = inf\n", {"viewer.far", "finite"}},
        {"-inf width", "[screen.planar]\nwidth = -inf\n", {"screen.planar.width", "finite"}},
        {"nan in vector", "[viewer]\neye = [0.0, nan, 2.5]\n", {"viewer.eye[1]", "finite"}},
        {"zero columns", "[wall]\ncolumns = 0\n", {"wall.columns = 0", "1..16"}},
        {"17 rows", "[wall]\nrows = 17\n", {"wall.rows = 17", "1..16"}},
        {"zero tile width", "[wall]\ntile_width = 0\n", {"wall.tile_width = 0"}},
        {"huge tile height", "[wall]\ntile_height = 99999999999\n", {"wall.tile_height"}},
        {"duplicate projector id",
         projectorEntries({0, 1, 2, 3, 4, 4}),
         {"projector[5].id = 4", "duplicate"}},
        {"missing projector id", projectorEntries({0, 1, 2, 3, 4}), {"projector", "id = 5"}},
        {"projector id out of range",
         projectorEntries({0, 1, 2, 3, 4, 6}),
         {"projector[5].id = 6", "0..5"}},
        {"projector without id", "[[projector]]\nhost = \"a\"\n", {"projector[0].id"}},
        {"eye behind screen",
         "[screen]\ntype = \"planar\"\n"
         "[viewer]\neye = [0.0, 0.0, -1.0]\n",
         {"viewer.eye", "in front"}},
        {"eye on screen",
         "[screen]\ntype = \"planar\"\n"
         "[viewer]\neye = [0.5, 0.2, 0.0]\n",
         {"viewer.eye", "in front"}},
        {"inconsistent planar height",
         "[screen]\ntype = \"planar\"\n"
         "[screen.planar]\nheight = 1.5\n",
         {"screen.planar.height = 1.5", "expected 1.46"}},
        {"columns change without planar size",
         "[screen]\ntype = \"planar\"\n"
         "[wall]\ncolumns = 2\n",
         {"screen.planar.height", "expected"}},
        {"parallel normal and up",
         "[screen.planar]\nup = [0.0, 0.0, 2.0]\n",
         {"screen.planar.normal", "screen.planar.up", "parallel"}},
        {"zero normal",
         "[screen.planar]\nnormal = [0, 0, 0]\n",
         {"screen.planar.normal", "non-zero"}},
        {"short vector",
         "[screen.planar]\ncenter = [0.0, 0.0]\n",
         {"screen.planar.center", "exactly 3"}},
        {"vector of strings",
         "[viewer]\neye = [\"0\", \"0\", \"1\"]\n",
         {"viewer.eye[0]", "number"}},
        {"zero width", "[screen.planar]\nwidth = 0.0\n", {"screen.planar.width", "greater than 0"}},
        {"zero near", "[viewer]\nnear = 0.0\n", {"viewer.near"}},
        {"far below near", "[viewer]\nnear = 1.0\nfar = 0.5\n", {"viewer.far", "viewer.near"}},
        {"port out of range", "[cluster]\nport = 70000\n", {"cluster.port = 70000", "0..65535"}},
        {"zero join timeout", "[cluster]\njoin_timeout_ms = 0\n", {"cluster.join_timeout_ms"}},
        {"unknown screen type", "[screen]\ntype = \"cube\"\n", {"screen.type", "cube"}},
        {"zero dome radius", "[screen.dome]\nradius = 0\n", {"screen.dome.radius"}},
        {"parallel dome frame",
         "[screen.dome]\nforward = [0, -1, 0]\n",
         {"screen.dome.zenith", "screen.dome.forward", "parallel"}},
        {"syntax error", "[wall]\ncolumns = 3\nrows = = 2\n", {"paper.toml", "line 3"}},
        {"duplicate key", "[wall]\nrows = 2\nrows = 2\n", {"line 3"}},
    };
    for (const MalformedCase& c : cases) {
        auto w = parseWallConfig(c.toml, "paper.toml");
        ASSERT_FALSE(w.ok()) << c.label << ": parsed although malformed:\n" << c.toml;
        const std::string& msg = w.error().message;
        for (const std::string& s : c.mustContain) {
            EXPECT_TRUE(contains(msg, s))
                << c.label << ": message \"" << msg << "\" lacks \"" << s << "\"";
        }
    }
}

TEST(WallConfigTest, MissingFileIsNamed) {
    const std::filesystem::path missing = "/nonexistent/speculum/no-such-wall.toml";
    auto w = loadWallConfig(missing);
    ASSERT_FALSE(w.ok());
    EXPECT_TRUE(contains(w.error().message, missing.string())) << w.error().message;
}

TEST(WallConfigTest, LoadErrorsNameTheFile) {
    TempDir dir("loaderror");
    const auto file = dir.path() / "typo.toml";
    std::ofstream(file) << "[viewer]\nnaer = 0.1\n";
    auto w = loadWallConfig(file);
    ASSERT_FALSE(w.ok());
    EXPECT_TRUE(contains(w.error().message, file.string())) << w.error().message;
    EXPECT_TRUE(contains(w.error().message, "viewer.naer")) << w.error().message;
}

TEST(WallConfigTest, ResolveIsRelativeToTheWallFile) {
    TempDir dir("resolve");
    const auto file = dir.path() / "sub" / "wall.toml";
    std::filesystem::create_directories(file.parent_path());
    std::ofstream(file) << "[cluster]\nsecret_file = \"../keys/cluster.secret\"\n";
    auto w = loadWallConfig(file);
    ASSERT_TRUE(w.ok()) << w.error().message;
    EXPECT_EQ(w->sourceFile, file);
    EXPECT_EQ(w->resolve(w->cluster.secretFile), (dir.path() / "keys" / "cluster.secret"));
    EXPECT_EQ(w->resolve("/abs/file.json"), std::filesystem::path("/abs/file.json"));

    WallConfig noSource = defaultWall();
    EXPECT_EQ(noSource.resolve("x.secret"),
              (std::filesystem::current_path() / "x.secret").lexically_normal());
}

TEST(WallConfigTest, ScaledDownKeepsPixelsSquareAndScreenPhysical) {
    const WallConfig w = defaultWall();
    const WallConfig s = w.scaledDown(4);
    EXPECT_EQ(s.tileWidth, 256);
    EXPECT_EQ(s.tileHeight, 192);
    EXPECT_EQ(s.overlapX, 26); // 102 / 4 = 25.5, rounded half up
    EXPECT_EQ(s.overlapY, 19);
    EXPECT_EQ(s.totalWidth(), 3 * 256 - 2 * 26);
    EXPECT_EQ(s.totalHeight(), 2 * 192 - 19);
    // Physical size and viewer unchanged: the GL tests see the same scene, just fewer pixels.
    EXPECT_EQ(s.planar.width, w.planar.width);
    EXPECT_EQ(s.eye, w.eye);
    EXPECT_EQ(s.projectors, w.projectors);
    // Square pixels; 1e-12 relative is a few ulps of the single multiply/divide involved.
    const double mx = s.planar.width / s.totalWidth();
    const double my = s.planar.height / s.totalHeight();
    EXPECT_NEAR(mx / my, 1.0, 1e-12);
    // The height moved only by the rounding of the pixel grid (well under 1%).
    EXPECT_NEAR(s.planar.height, w.planar.height, 0.01 * w.planar.height);
    PixelRect last = s.tileRect(s.nodeCount() - 1);
    EXPECT_EQ(last.x + last.width, s.totalWidth());
    EXPECT_EQ(last.y + last.height, s.totalHeight());
    // A scaled wall is itself a valid config.
    auto back = parseWallConfig(wallConfigToToml(s), "scaled.toml");
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(*back, s);

    EXPECT_EQ(w.scaledDown(1), w);
    EXPECT_THROW((void)w.scaledDown(0), ContractViolation);
}

// render_frustum: the frustum a calibration table is expressed in (RenderFrustum), written
// and read back bit-exactly, refused naming the key when malformed.
TEST(WallConfigTest, RenderFrustumIsReadWrittenAndChecked) {
    WallConfig wall = defaultWall();
    wall.projectors[3].calibration = "node3.pfm";
    wall.projectors[3].renderFrustum = RenderFrustum{-0.6123456789012345, 0.63, -0.47, 0.4900001};
    const std::string text = wallConfigToToml(wall);
    EXPECT_NE(text.find("render_frustum = { left = -0.6123456789012345"), std::string::npos)
        << text;
    auto back = parseWallConfig(text, "frustum.toml");
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(back->projectors[3].renderFrustum, wall.projectors[3].renderFrustum);
    EXPECT_FALSE(back->projectors[2].renderFrustum.has_value());
    // The tangents are independent of the pixel count: a --scale run keeps them.
    EXPECT_EQ(back->scaledDown(8).projectors[3].renderFrustum, wall.projectors[3].renderFrustum);
    const std::string good = "left = -0.6123456789012345, right = 0.63, bottom = -0.47, "
                             "top = 0.4900001";
    const std::pair<std::string, std::string> bad[] = {
        {"left = -0.6, right = 0.63, bottom = -0.47", "projector[3].render_frustum.top"},
        {"left = 0.7, right = 0.63, bottom = -0.47, top = 0.49",
         "projector[3].render_frustum.left"},
        {"left = -0.6, right = 0.63, bottom = 0.5, top = 0.49",
         "projector[3].render_frustum.bottom"},
        {"left = nan, right = 0.63, bottom = -0.47, top = 0.49",
         "projector[3].render_frustum.left"},
        {"left = -0.6, right = 1e3, bottom = -0.47, top = 0.49",
         "projector[3].render_frustum.right"},
        {"left = -0.6, right = \"wide\", bottom = -0.47, top = 0.49",
         "projector[3].render_frustum.right"},
        {"left = -0.6, right = 0.63, bottom = -0.47, top = 0.49, near = 1.0",
         "projector[3].render_frustum"},
    };
    for (const auto& [inner, key] : bad) {
        std::string t = text;
        t.replace(t.find(good), good.size(), inner);
        auto refused = parseWallConfig(t, "frustum.toml");
        ASSERT_FALSE(refused) << inner;
        EXPECT_NE(refused.error().message.find(key), std::string::npos)
            << inner << ": " << refused.error().message;
    }
    // Not a table, and a frustum without the table it belongs to.
    std::string notTable = text;
    notTable.replace(notTable.find("{ " + good + " }"), good.size() + 4, "0.5");
    auto refused = parseWallConfig(notTable, "frustum.toml");
    ASSERT_FALSE(refused);
    EXPECT_NE(refused.error().message.find("projector[3].render_frustum"), std::string::npos)
        << refused.error().message;
    std::string noTable = text;
    noTable.replace(noTable.find("calibration = \"node3.pfm\""), 25, "calibration = \"\"");
    refused = parseWallConfig(noTable, "frustum.toml");
    ASSERT_FALSE(refused);
    EXPECT_NE(refused.error().message.find("projector[3].render_frustum needs a calibration"),
              std::string::npos)
        << refused.error().message;
}

} // namespace
} // namespace speculum

namespace speculum {
namespace {

TEST(WallConfigTest, CalibrationRowOrderIsReadWrittenAndChecked) {
    WallConfig wall = defaultWall();
    wall.projectors[2].calibration = "node2.pfm";
    wall.projectors[2].calibrationTopDown = true;
    const std::string text = wallConfigToToml(wall);
    EXPECT_NE(text.find("calibration_rows = \"top_down\""), std::string::npos) << text;
    auto back = parseWallConfig(text, "rows.toml");
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_TRUE(back->projectors[2].calibrationTopDown);
    EXPECT_FALSE(back->projectors[1].calibrationTopDown); // the default: the PFM format's order
    std::string bad = text;
    bad.replace(bad.find("\"top_down\""), 10, "\"sideways\"");
    auto refused = parseWallConfig(bad, "rows.toml");
    ASSERT_FALSE(refused);
    EXPECT_NE(refused.error().message.find("calibration_rows"), std::string::npos)
        << refused.error().message;
    EXPECT_NE(refused.error().message.find("sideways"), std::string::npos);
}

} // namespace
} // namespace speculum

namespace speculum {

TEST(WallConfigTest, ExchangeTimeoutAndLinkShapingKeys) {
    auto w = parseWallConfig("[cluster]\nexchange_timeout_ms = 1500\nlink_rate_bps = 100000000\n"
                             "link_latency_ms = 3\n",
                             "link.toml");
    ASSERT_TRUE(w.ok()) << w.error().message;
    EXPECT_EQ(w->cluster.exchangeTimeoutMs, 1500);
    EXPECT_EQ(w->cluster.linkRateBitsPerSec, 100000000);
    EXPECT_EQ(w->cluster.linkLatencyMs, 3);
    auto back = parseWallConfig(wallConfigToToml(*w), "roundtrip.toml");
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->cluster, w->cluster);
    for (const char* bad :
         {"[cluster]\nexchange_timeout_ms = 0\n", "[cluster]\nlink_rate_bps = -1\n",
          "[cluster]\nlink_latency_ms = 20000\n"}) {
        auto refused = parseWallConfig(bad, "bad.toml");
        ASSERT_FALSE(refused.ok()) << bad;
        EXPECT_NE(refused.error().message.find("cluster."), std::string::npos)
            << refused.error().message;
    }
}

} // namespace speculum

// Scene files, procedural meshes and OBJ loading (quads, missing normals, bad files).
#include "speculum/common/mesh.h"
#include "speculum/common/scene.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

using namespace speculum;

namespace {
std::string errorOf(const std::string& toml) {
    auto s = parseScene(toml, "test.toml", ".");
    return s ? std::string() : s.error().message;
}
const char* kMinimal = R"(
[[material]]
name = "m"
[[object]]
name = "o"
mesh = "sphere"
material = "m"
)";
} // namespace

TEST(SceneTest, DefaultSceneIsBuiltInAndAnimated) {
    Scene s = defaultScene();
    EXPECT_GE(s.objects.size(), 5u);
    EXPECT_TRUE(s.files.empty()) << "the default scene must need no assets";
    bool mirror = false, animated = false;
    for (const auto& o : s.objects) {
        mirror |= s.findMaterial(o.material)->type == MaterialType::Mirror;
        animated |= o.animation.animated();
    }
    EXPECT_TRUE(mirror);
    EXPECT_TRUE(animated);
    EXPECT_GE(s.cameraPath.size(), 2u);
    // The camera path interpolates between keyframes and clamps outside them.
    CameraPose mid = s.cameraAt(5.0);
    EXPECT_NEAR(mid.position.x,
                0.5 * (s.cameraPath[0].pose.position.x + s.cameraPath[1].pose.position.x), 1e-12);
    EXPECT_EQ(s.cameraAt(1e6).position, s.cameraPath.back().pose.position);
}

TEST(SceneTest, MalformedScenesNameTheKey) {
    EXPECT_EQ(errorOf(kMinimal), "");
    EXPECT_NE(errorOf(std::string(kMinimal) + "[sky]\nzenit = [1,1,1]\n").find("sky.zenit"),
              std::string::npos);
    EXPECT_NE(errorOf(R"([[material]]
name = "m"
[[object]]
name = "o"
mesh = "sphere"
material = "m"
position = [0, nan, 0]
)")
                  .find("object[0].position[1] must be finite"),
              std::string::npos);
    EXPECT_NE(errorOf(R"([[material]]
name = "m"
[[object]]
name = "o"
mesh = "sphere"
material = "nope"
)")
                  .find("names no [[material]]"),
              std::string::npos);
    EXPECT_NE(errorOf("[[object]]\nname = \"o\"\nmesh = \"cube\"\nmaterial = \"m\"\n")
                  .find("object[0].mesh"),
              std::string::npos);
    EXPECT_NE(
        errorOf("[sky]\ntype = \"probe\"\nprobe = \"/nonexistent/x.hdr\"\n").find("does not exist"),
        std::string::npos);
    EXPECT_NE(errorOf("[sky]\nsun_direction = [0, 0, 0]\n").find("sky.sun_direction"),
              std::string::npos);
    EXPECT_NE(errorOf("[[camera]]\ntime = 1.0\n[[camera]]\ntime = 0.5\n").find("camera[1].time"),
              std::string::npos);
    EXPECT_NE(errorOf("[scene\nname = 1").find("test.toml:1"), std::string::npos);
    EXPECT_NE(errorOf(std::string(kMinimal) + "scale = [1, 0, 1]\n").find("object[0].scale"),
              std::string::npos);
    auto missing = loadScene("/nonexistent/scene.toml");
    ASSERT_FALSE(missing);
    EXPECT_NE(missing.error().message.find("/nonexistent/scene.toml"), std::string::npos);
}

TEST(SceneTest, ProceduralMeshesAreClosedAndHaveUnitNormals) {
    for (const Mesh& m :
         {makeSphere(1.0f, 32, 16), makeDisk(1.0f, 0.02f, 32), makeTorus(1.0f, 0.3f, 24, 12),
          makeBox({1, 2, 3}, false), makeBox({4, 4, 4}, true), makeFloor({10, 10})}) {
        ASSERT_FALSE(m.indices.empty());
        ASSERT_EQ(m.indices.size() % 3, 0u);
        for (std::uint32_t i : m.indices) {
            ASSERT_LT(i, m.vertices.size());
        }
        for (const Vertex& v : m.vertices) {
            // Normals come from normalised analytic formulas; float rounding only.
            EXPECT_NEAR(glm::length(v.normal), 1.0f, 1e-5f);
        }
    }
    Mesh disk = makeDisk(2.0f, 0.01f, 64);
    EXPECT_NEAR(disk.boundsMax.y - disk.boundsMin.y, 0.01f, 1e-6f);
    EXPECT_NEAR(disk.boundsMax.x, 2.0f, 1e-5f);
}

TEST(SceneTest, ObjWithQuadsAndNoNormalsLoadsWithSmoothNormals) {
    auto dir = test::outputDir("SceneTest");
    auto file = dir / "quad_cube.obj";
    // A unit cube of six quads, no normals, no UVs.
    std::ofstream(file) << "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\n"
                           "v -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
                           "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 4 8 7 3\nf 1 5 8 4\nf 2 3 7 6\n";
    auto mesh = loadObj(file);
    ASSERT_TRUE(mesh) << mesh.error().message;
    EXPECT_EQ(mesh->indices.size(), 6u * 2u * 3u); // quads triangulated
    EXPECT_EQ(mesh->vertices.size(), 8u);
    for (const Vertex& v : mesh->vertices) {
        // Angle-weighted smooth normals of a cube corner point exactly along the diagonal.
        glm::vec3 expected = glm::normalize(v.position);
        EXPECT_NEAR(glm::dot(v.normal, expected), 1.0f, 1e-5f);
    }
    auto degenerate = dir / "degenerate.obj";
    std::ofstream(degenerate) << "v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n";
    auto d = loadObj(degenerate);
    ASSERT_TRUE(d);
    for (const Vertex& v : d->vertices) {
        EXPECT_FALSE(std::isnan(v.normal.x)) << "degenerate triangles must not give NaN normals";
    }
    auto bad = dir / "bad.obj";
    std::ofstream(bad) << "v 0 0 0\nf 1 2 3\n";
    auto b = loadObj(bad);
    ASSERT_FALSE(b);
    EXPECT_NE(b.error().message.find("bad.obj"), std::string::npos);
    EXPECT_FALSE(loadObj(dir / "missing.obj"));
}

TEST(SceneTest, SharedAssetMeshesLoad) {
    auto assets = test::sharedAssets();
    if (assets.empty()) {
        GTEST_SKIP() << "../shared/assets not found (set SPECULUM_ASSETS): skipping asset meshes";
    }
    auto bunny = loadObj(assets / "meshes" / "stanford-bunny.obj");
    ASSERT_TRUE(bunny) << bunny.error().message;
    EXPECT_EQ(bunny->indices.size(), 69451u * 3u);
    for (const Vertex& v : bunny->vertices) {
        ASSERT_FALSE(std::isnan(v.normal.x));
    }
    auto scene = loadScene(test::sourceDir() / "deploy" / "scenes" / "assets.toml");
    ASSERT_TRUE(scene) << scene.error().message;
    EXPECT_GE(scene->files.size(), 2u);
}

// The benchmark's scene files: thin-disk.toml is common's thinDiskSceneToml() as a file (the
// region tests' disk), the partly-in-view, heavy and moving-mirror scenes the default with one
// change each.
TEST(SceneTest, BenchmarkSceneFilesLoadAndMatchTheBuiltInVariants) {
    const std::filesystem::path dir = std::filesystem::path(SPECULUM_SOURCE_DIR) / "deploy/scenes";
    auto disk = loadScene(dir / "thin-disk.toml");
    ASSERT_TRUE(disk) << disk.error().message;
    auto builtIn = parseScene(thinDiskSceneToml(), "thinDiskSceneToml", ".");
    ASSERT_TRUE(builtIn) << builtIn.error().message;
    ASSERT_EQ(disk->objects.size(), builtIn->objects.size());
    for (size_t i = 0; i < disk->objects.size(); ++i) {
        EXPECT_EQ(disk->objects[i].name, builtIn->objects[i].name);
        EXPECT_EQ(disk->objects[i].material, builtIn->objects[i].material);
        EXPECT_EQ(disk->objects[i].modelAt(1.0), builtIn->objects[i].modelAt(1.0))
            << disk->objects[i].name;
    }
    auto partly = loadScene(dir / "mirror-partly-in-view.toml");
    ASSERT_TRUE(partly) << partly.error().message;
    EXPECT_EQ(partly->objects.size(), defaultScene().objects.size());
    auto heavy = loadScene(dir / "heavy.toml");
    ASSERT_TRUE(heavy) << heavy.error().message;
    EXPECT_GE(heavy->objects.size(), defaultScene().objects.size() + 200);
    // moving-mirror.toml: the default scene whose mirror ball bobs, everything else the same.
    auto moving = loadScene(dir / "moving-mirror.toml");
    ASSERT_TRUE(moving) << moving.error().message;
    const Scene plain = defaultScene();
    ASSERT_EQ(moving->objects.size(), plain.objects.size());
    for (size_t i = 0; i < plain.objects.size(); ++i) {
        EXPECT_EQ(moving->objects[i].name, plain.objects[i].name);
        const bool mirror = plain.objects[i].name == "mirror_ball";
        EXPECT_EQ(moving->objects[i].modelAt(0.0), plain.objects[i].modelAt(0.0))
            << plain.objects[i].name;
        EXPECT_EQ(moving->objects[i].modelAt(0.5) != plain.objects[i].modelAt(0.5), mirror)
            << plain.objects[i].name << ": only the mirror moves differently";
    }
}

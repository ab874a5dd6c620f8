// Scene bundles: what the master uploads, and what a node must refuse.
#include "speculum/protocol/auth.h"
#include "speculum/protocol/scene_bundle.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <random>

using namespace speculum;
using namespace speculum::protocol;

TEST(SceneBundleTest, DefaultSceneRoundTripsAndUnpacks) {
    auto bundle = makeSceneBundle({});
    ASSERT_TRUE(bundle);
    auto bytes = encodeSceneBundle(bundle.value());
    auto back = decodeSceneBundle(bytes);
    ASSERT_TRUE(back) << back.error().message;
    EXPECT_EQ(back->sceneToml, bundle->sceneToml);
    auto scene = unpackSceneBundle(back.value(), test::outputDir("SceneBundleTest") / "default");
    ASSERT_TRUE(scene) << scene.error().message;
    EXPECT_EQ(scene->objects.size(), defaultScene().objects.size());
    // Same bytes, same hash: what lets a node skip the upload.
    EXPECT_EQ(sha256(bytes), sha256(encodeSceneBundle(makeSceneBundle({}).value())));
}

TEST(SceneBundleTest, AssetSceneCarriesItsFiles) {
    auto assets = test::sharedAssets();
    if (assets.empty()) {
        GTEST_SKIP() << "../shared/assets not found: skipping the asset scene bundle";
    }
    auto bundle = makeSceneBundle(test::sourceDir() / "deploy" / "scenes" / "assets.toml");
    ASSERT_TRUE(bundle) << bundle.error().message;
    ASSERT_GE(bundle->files.size(), 2u);
    auto dir = test::outputDir("SceneBundleTest") / "assets";
    auto scene = unpackSceneBundle(bundle.value(), dir);
    ASSERT_TRUE(scene) << scene.error().message;
    for (const auto& f : scene->files) {
        EXPECT_EQ(f.resolved.parent_path(), dir) << f.raw << " must come from the bundle";
    }
}

TEST(SceneBundleTest, MalformedBundlesAreRejected) {
    auto bytes = encodeSceneBundle(makeSceneBundle({}).value());
    // Truncated anywhere: rejected.
    for (size_t n : {size_t(0), size_t(3), size_t(8), size_t(20), bytes.size() - 1}) {
        auto r = decodeSceneBundle(std::span(bytes.data(), n));
        EXPECT_FALSE(r) << "truncated to " << n;
    }
    // A length field claiming 2^60 bytes: rejected without allocating it.
    auto huge = bytes;
    for (int i = 0; i < 8; ++i) {
        huge[8 + i] = i == 7 ? 0x10 : 0;
    }
    auto r = decodeSceneBundle(huge);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message.find("length"), std::string::npos);
    auto trailing = bytes;
    trailing.push_back(0);
    EXPECT_FALSE(decodeSceneBundle(trailing));
    std::mt19937 rng(7);
    for (int i = 0; i < 2000; ++i) {
        std::vector<std::uint8_t> junk(rng() % 200);
        for (auto& b : junk) {
            b = static_cast<std::uint8_t>(rng());
        }
        EXPECT_FALSE(decodeSceneBundle(junk));
    }
    // A bundle whose scene references a file it does not carry.
    SceneBundle lacking;
    lacking.sceneToml = "[[material]]\nname=\"m\"\n[[object]]\nname=\"o\"\nmesh=\"file\"\n"
                        "file=\"bunny.obj\"\nmaterial=\"m\"\n";
    auto scene = unpackSceneBundle(lacking, test::outputDir("SceneBundleTest") / "lacking");
    ASSERT_FALSE(scene);
    EXPECT_NE(scene.error().message.find("bunny.obj"), std::string::npos);
}

// The [render] table: the environment-map format and filter and the warp mesh spacing parse,
// serialise back to the same settings, and refuse bad values naming the key; the texel size (the
// paper's s) follows the format.
#include "speculum/display/render_settings.h"

#include <gtest/gtest.h>

#include <string>

using namespace speculum;
using namespace speculum::display;

TEST(RenderSettingsTest, EnvFormatAndFilterDefaultToHalfFloatLevelZero) {
    auto s = parseRenderSettings("[render]\n");
    ASSERT_TRUE(s.ok()) << s.error().message;
    EXPECT_EQ(s->envFormat, EnvFormat::Rgba16F);
    EXPECT_EQ(s->envFilter, EnvFilter::Linear);
    EXPECT_EQ(s.value(), RenderSettings{});
}

TEST(RenderSettingsTest, EnvFormatAndFilterParseAndRoundTrip) {
    auto s = parseRenderSettings(
        "[render]\nenv_format = \"rgba8\"\nenv_filter = \"mipmap\"\nenv_resolution = 64\n");
    ASSERT_TRUE(s.ok()) << s.error().message;
    EXPECT_EQ(s->envFormat, EnvFormat::Rgba8);
    EXPECT_EQ(s->envFilter, EnvFilter::Mipmap);
    EXPECT_EQ(s->envResolution, 64);
    const std::string toml = renderSettingsToToml(s.value());
    EXPECT_NE(toml.find("env_format = \"rgba8\""), std::string::npos) << toml;
    EXPECT_NE(toml.find("env_filter = \"mipmap\""), std::string::npos) << toml;
    auto back = parseRenderSettings(toml);
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back.value(), s.value());
    // Every combination survives the trip CONFIG makes.
    for (EnvFormat format : {EnvFormat::Rgba16F, EnvFormat::Rgba8}) {
        for (EnvFilter filter : {EnvFilter::Linear, EnvFilter::Mipmap}) {
            RenderSettings r;
            r.envFormat = format;
            r.envFilter = filter;
            auto again = parseRenderSettings(renderSettingsToToml(r));
            ASSERT_TRUE(again.ok()) << again.error().message;
            EXPECT_EQ(again.value(), r);
        }
    }
}

TEST(RenderSettingsTest, BadEnvFormatOrFilterNamesTheKeyAndTheChoices) {
    auto format = parseRenderSettings("[render]\nenv_format = \"rgb565\"\n");
    ASSERT_FALSE(format.ok());
    EXPECT_NE(format.error().message.find("env_format"), std::string::npos)
        << format.error().message;
    EXPECT_NE(format.error().message.find("rgb565"), std::string::npos) << format.error().message;
    EXPECT_NE(format.error().message.find("rgba16f, rgba8"), std::string::npos)
        << format.error().message;
    auto filter = parseRenderSettings("[render]\nenv_filter = \"anisotropic\"\n");
    ASSERT_FALSE(filter.ok());
    EXPECT_NE(filter.error().message.find("env_filter"), std::string::npos)
        << filter.error().message;
    EXPECT_NE(filter.error().message.find("linear, mipmap"), std::string::npos)
        << filter.error().message;
    // Not a string: the reader's type error, naming the key.
    auto typed = parseRenderSettings("[render]\nenv_filter = 2\n");
    ASSERT_FALSE(typed.ok());
    EXPECT_NE(typed.error().message.find("env_filter"), std::string::npos) << typed.error().message;
    EXPECT_FALSE(parseEnvFormat("RGBA8").ok()) << "names are lower case, as written in TOML";
    EXPECT_EQ(parseEnvFilter("mipmap").value(), EnvFilter::Mipmap);
    EXPECT_STREQ(envFormatName(EnvFormat::Rgba8), "rgba8");
    EXPECT_EQ(envFilterList(), "linear|mipmap");
}

TEST(RenderSettingsTest, TexelBytesFollowTheFormat) {
    EXPECT_EQ(envTexelBytes(EnvFormat::Rgba16F), 8);
    EXPECT_EQ(envTexelBytes(EnvFormat::Rgba8), 4);
}

TEST(RenderSettingsTest, WarpMeshDefaultsToPerPixelAndRoundTrips) {
    auto none = display::parseRenderSettings("[render]\n");
    ASSERT_TRUE(none) << none.error().message;
    EXPECT_EQ(none->warpMesh, 0);
    for (int n : {0, 8, 16, 32, 64}) {
        auto s = display::parseRenderSettings("[render]\nwarp_mesh = " + std::to_string(n) + "\n");
        ASSERT_TRUE(s) << n << ": " << s.error().message;
        EXPECT_EQ(s->warpMesh, n);
        auto back = display::parseRenderSettings(display::renderSettingsToToml(*s));
        ASSERT_TRUE(back) << back.error().message;
        EXPECT_EQ(*back, *s);
    }
    display::RenderSettings s;
    s.warpMesh = 32;
    EXPECT_NE(display::renderSettingsToToml(s).find("warp_mesh = 32\n"), std::string::npos);
}

TEST(RenderSettingsTest, WarpMeshRefusesOtherSpacings) {
    for (const char* bad : {"12", "4", "-8", "128", "1", "\"16\"", "16.5"}) {
        auto s = display::parseRenderSettings(std::string("[render]\nwarp_mesh = ") + bad + "\n");
        ASSERT_FALSE(s) << bad;
        EXPECT_NE(s.error().message.find("warp_mesh"), std::string::npos) << s.error().message;
    }
    auto s = display::parseRenderSettings("[render]\nwarp_mesh = 12\n");
    ASSERT_FALSE(s);
    EXPECT_NE(s.error().message.find("0 (per pixel), 8, 16, 32, 64"), std::string::npos)
        << s.error().message;
    EXPECT_TRUE(display::checkWarpMesh(16));
    EXPECT_FALSE(display::checkWarpMesh(24));
}

// The quality presets (render_settings.h): each parses, from TOML and by name, to its one
// definition, explicit keys override it, and bad names are refused naming the key.

#include "speculum/display/render_settings.h"

#include <gtest/gtest.h>

#include <set>
#include <string>

namespace speculum::display {
namespace {

TEST(QualityPresetTest, EveryPresetParsesToItsDefinition) {
    std::set<int> resolutions;
    for (QualityPreset p : kQualityPresets) {
        const std::string name = qualityPresetName(p);
        auto byName = parseQualityPreset(name);
        ASSERT_TRUE(byName.ok()) << name;
        EXPECT_EQ(byName.value(), p);
        auto parsed = parseRenderSettings("[render]\nquality = \"" + name + "\"\n");
        ASSERT_TRUE(parsed.ok()) << parsed.error().message;
        EXPECT_EQ(parsed.value(), qualityPresetSettings(p)) << name;
        // A preset is a complete RenderSettings: written out and read back, nothing changes.
        auto round = parseRenderSettings(renderSettingsToToml(parsed.value()));
        ASSERT_TRUE(round.ok());
        EXPECT_EQ(round.value(), parsed.value());
        resolutions.insert(parsed.value().envResolution);
    }
    // Three distinct points of the trade-off, cheapest first.
    EXPECT_EQ(resolutions.size(), 3u);
    EXPECT_LT(qualityPresetSettings(QualityPreset::Fast).envResolution,
              qualityPresetSettings(QualityPreset::Exact).envResolution);
}

TEST(QualityPresetTest, ExplicitKeysOverrideThePreset) {
    auto s = parseRenderSettings("[render]\nquality = \"exact\"\nenv_resolution = 64\n"
                                 "region = \"block16\"\n");
    ASSERT_TRUE(s.ok()) << s.error().message;
    RenderSettings want = qualityPresetSettings(QualityPreset::Exact);
    want.envResolution = 64;
    want.region = RegionMode::Block16;
    EXPECT_EQ(s.value(), want);
    // The key order in the table does not matter: the preset is applied first.
    auto reordered = parseRenderSettings("[render]\nenv_resolution = 64\nregion = \"block16\"\n"
                                         "quality = \"exact\"\n");
    ASSERT_TRUE(reordered.ok());
    EXPECT_EQ(reordered.value(), want);
}

TEST(QualityPresetTest, CallersPresetReplacesTheTablesButNotItsKeys) {
    // speculum-master --quality fast --render file.toml: the flag's preset, the file's keys.
    auto s = parseRenderSettings("[render]\nquality = \"exact\"\nregion_sample_step = 2\n",
                                 QualityPreset::Fast);
    ASSERT_TRUE(s.ok()) << s.error().message;
    RenderSettings want = qualityPresetSettings(QualityPreset::Fast);
    want.regionSampleStep = 2;
    EXPECT_EQ(s.value(), want);
}

TEST(QualityPresetTest, UnknownPresetIsRefusedNamingTheKey) {
    auto s = parseRenderSettings("[render]\nquality = \"ultra\"\n");
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.error().message.find("quality"), std::string::npos) << s.error().message;
    EXPECT_NE(s.error().message.find("ultra"), std::string::npos) << s.error().message;
    EXPECT_NE(s.error().message.find("fast, balanced, exact"), std::string::npos);
    EXPECT_FALSE(parseRenderSettings("[render]\nquality = 3\n").ok());
    EXPECT_FALSE(parseQualityPreset("").ok());
}

TEST(QualityPresetTest, NoPresetKeepsTheDefaults) {
    auto s = parseRenderSettings("[render]\n");
    ASSERT_TRUE(s.ok());
    EXPECT_EQ(s.value(), RenderSettings{});
}

} // namespace
} // namespace speculum::display

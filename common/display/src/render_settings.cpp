#include "speculum/display/render_settings.h"

#include "speculum/common/toml_reader.h"

#include <array>
#include <sstream>
#include <utility>

namespace speculum::display {

namespace {
constexpr std::array<std::pair<RegionMode, const char*>, 7> kModes{{
    {RegionMode::Texel, "texel"},
    {RegionMode::Block8, "block8"},
    {RegionMode::Block16, "block16"},
    {RegionMode::Block64, "block64"},
    {RegionMode::FaceBox, "face_box"},
    {RegionMode::WholeFace, "whole_face"},
    {RegionMode::Full, "full"},
}};
} // namespace

const char* regionModeName(RegionMode mode) {
    for (const auto& [m, name] : kModes) {
        if (m == mode) {
            return name;
        }
    }
    return "?";
}

std::string regionModeList(const char* separator) {
    std::string all;
    for (const auto& [m, n] : kModes) {
        all += (all.empty() ? "" : separator) + std::string(n);
    }
    return all;
}

Expected<RegionMode> parseRegionMode(const std::string& name) {
    for (const auto& [m, n] : kModes) {
        if (name == n) {
            return m;
        }
    }
    return makeError("parseRegionMode: unknown region mode '" + name + "' (expected " +
                     regionModeList(", ") + ")");
}

Expected<RenderSettings> parseRenderSettings(const std::string& text) {
    Expected<TomlTable> root = TomlTable::parse(text, "parseRenderSettings", "render settings");
    if (!root) {
        return root.error();
    }
    SPECULUM_TRY(root->allowOnly({"render"}));
    Expected<TomlTable> render = root->table("render");
    SPECULUM_TRY(render);
    TomlTable& t = render.value();
    SPECULUM_TRY(t.allowOnly({"region", "env_resolution", "force_env_update", "env_shader_cost"}));
    RenderSettings s;
    std::string region = regionModeName(s.region);
    SPECULUM_TRY(t.getString("region", region));
    auto mode = parseRegionMode(region);
    if (!mode) {
        return t.error(t.keyName("region") + ": " + mode.error().message);
    }
    s.region = mode.value();
    SPECULUM_TRY(t.getInt("env_resolution", s.envResolution, kMinEnvResolution, kMaxEnvResolution));
    SPECULUM_TRY(t.getBool("force_env_update", s.forceEnvUpdate));
    SPECULUM_TRY(t.getInt("env_shader_cost", s.envShaderCost, 0, kMaxEnvShaderCost));
    return s;
}

std::string renderSettingsToToml(const RenderSettings& settings) {
    std::ostringstream out;
    out << "[render]\nregion = \"" << regionModeName(settings.region) << "\"\n"
        << "env_resolution = " << settings.envResolution << "\n"
        << "force_env_update = " << (settings.forceEnvUpdate ? "true" : "false") << "\n"
        << "env_shader_cost = " << settings.envShaderCost << "\n";
    return out.str();
}

} // namespace speculum::display

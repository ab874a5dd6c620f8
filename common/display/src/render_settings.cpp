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
constexpr std::array<RegionMode, 7> kModeList{
    RegionMode::Texel,   RegionMode::Block8,    RegionMode::Block16, RegionMode::Block64,
    RegionMode::FaceBox, RegionMode::WholeFace, RegionMode::Full};
} // namespace

const char* regionModeName(RegionMode mode) {
    for (const auto& [m, name] : kModes) {
        if (m == mode) {
            return name;
        }
    }
    return "?";
}

std::span<const RegionMode> allRegionModes() {
    return kModeList;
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

Status validateRenderSettings(const RenderSettings& s, const std::string& who) {
    if (s.envResolution < kMinEnvResolution || s.envResolution > kMaxEnvResolution) {
        return makeError(who + ": env_resolution " + std::to_string(s.envResolution) + " outside " +
                         std::to_string(kMinEnvResolution) + ".." +
                         std::to_string(kMaxEnvResolution));
    }
    if (s.envShaderCost < 0 || s.envShaderCost > kMaxEnvShaderCost) {
        return makeError(who + ": env_shader_cost " + std::to_string(s.envShaderCost) +
                         " outside 0.." + std::to_string(kMaxEnvShaderCost));
    }
    if (std::string(regionModeName(s.region)) == "?") {
        return makeError(who + ": region mode " + std::to_string(static_cast<int>(s.region)) +
                         " is not one of " + regionModeList(", "));
    }
    return {};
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

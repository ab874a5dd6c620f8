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
constexpr std::array<std::pair<EnvStrategy, const char*>, 6> kStrategies{{
    {EnvStrategy::Broadcast, "broadcast"},
    {EnvStrategy::Split, "split"},
    {EnvStrategy::Local, "local"},
    {EnvStrategy::LocalMirrorTiles, "local_mirror_tiles"},
    {EnvStrategy::Region, "region"},
    {EnvStrategy::Auto, "auto"},
}};
} // namespace

const char* envStrategyName(EnvStrategy strategy) {
    for (const auto& [m, name] : kStrategies) {
        if (m == strategy) {
            return name;
        }
    }
    return "?";
}

std::string envStrategyList(const char* separator) {
    std::string all;
    for (const auto& [m, n] : kStrategies) {
        all += (all.empty() ? "" : separator) + std::string(n);
    }
    return all;
}

Expected<EnvStrategy> parseEnvStrategy(const std::string& name) {
    for (const auto& [m, n] : kStrategies) {
        if (name == n) {
            return m;
        }
    }
    return makeError("parseEnvStrategy: unknown environment strategy '" + name + "' (expected " +
                     envStrategyList(", ") + ")");
}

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

Status checkWarpMesh(int spacing) {
    // Below 8 a mesh has nearly as many vertices as a small tile has pixels and saves nothing.
    if (spacing == 0 || spacing == 8 || spacing == 16 || spacing == 32 || spacing == 64) {
        return {};
    }
    return makeError("warp mesh spacing " + std::to_string(spacing) +
                     " is not one of 0 (per pixel), 8, 16, 32, 64");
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
    SPECULUM_TRY(t.allowOnly({"env_strategy", "region", "env_resolution", "force_env_update",
                              "env_shader_cost", "region_sample_step", "warp_mesh"}));
    RenderSettings s;
    std::string strategy = envStrategyName(s.envStrategy);
    SPECULUM_TRY(t.getString("env_strategy", strategy));
    auto parsedStrategy = parseEnvStrategy(strategy);
    if (!parsedStrategy) {
        return t.error(t.keyName("env_strategy") + ": " + parsedStrategy.error().message);
    }
    s.envStrategy = parsedStrategy.value();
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
    SPECULUM_TRY(t.getInt("region_sample_step", s.regionSampleStep, 1, kMaxRegionSampleStep));
    if ((s.regionSampleStep & (s.regionSampleStep - 1)) != 0) {
        return t.error(t.keyName("region_sample_step") + ": " + std::to_string(s.regionSampleStep) +
                       " is not a power of two");
    }
    SPECULUM_TRY(t.getInt("warp_mesh", s.warpMesh, 0, kMaxWarpMesh));
    if (auto st = checkWarpMesh(s.warpMesh); !st) {
        return t.error(t.keyName("warp_mesh") + ": " + st.error().message);
    }
    return s;
}

std::string renderSettingsToToml(const RenderSettings& settings) {
    std::ostringstream out;
    out << "[render]\nenv_strategy = \"" << envStrategyName(settings.envStrategy) << "\"\n"
        << "region = \"" << regionModeName(settings.region) << "\"\n"
        << "env_resolution = " << settings.envResolution << "\n"
        << "force_env_update = " << (settings.forceEnvUpdate ? "true" : "false") << "\n"
        << "env_shader_cost = " << settings.envShaderCost << "\n"
        << "region_sample_step = " << settings.regionSampleStep << "\n"
        << "warp_mesh = " << settings.warpMesh << "\n";
    return out.str();
}

} // namespace speculum::display

#include "speculum/node/renderer.h"

#include <toml++/toml.h>

#include <sstream>

namespace speculum::node {

namespace {
const std::pair<RegionMode, const char*> kModes[] = {
    {RegionMode::Texel, "texel"},      {RegionMode::Block8, "block8"},
    {RegionMode::Block16, "block16"},  {RegionMode::Block64, "block64"},
    {RegionMode::FaceBox, "face_box"}, {RegionMode::WholeFace, "whole_face"},
    {RegionMode::Full, "full"}};
} // namespace

const char* regionModeName(RegionMode mode) {
    for (const auto& [m, name] : kModes) {
        if (m == mode) {
            return name;
        }
    }
    return "?";
}

Expected<RegionMode> parseRegionMode(const std::string& name) {
    std::string all;
    for (const auto& [m, n] : kModes) {
        if (name == n) {
            return m;
        }
        all += (all.empty() ? "" : ", ") + std::string(n);
    }
    return makeError("parseRegionMode: unknown region mode '" + name + "' (expected " + all + ")");
}

Expected<RenderSettings> parseRenderSettings(const std::string& text) {
    RenderSettings s;
    toml::table doc;
    try {
        doc = toml::parse(std::string_view(text), std::string_view("render settings"));
    } catch (const toml::parse_error& e) {
        std::ostringstream m;
        m << "parseRenderSettings: line " << e.source().begin.line << ": " << e.description();
        return makeError(m.str());
    }
    for (const auto& [key, node] : doc) {
        if (key.str() != "render") {
            return makeError("parseRenderSettings: unknown table '" + std::string(key.str()) + "'");
        }
    }
    const toml::table* render = doc["render"].as_table();
    if (!render) {
        return s;
    }
    for (const auto& [key, node] : *render) {
        std::string k(key.str());
        if (k == "region") {
            auto v = node.value<std::string>();
            if (!v) {
                return makeError("parseRenderSettings: render.region must be a string");
            }
            auto mode = parseRegionMode(*v);
            if (!mode) {
                return mode.error();
            }
            s.region = *mode;
        } else if (k == "env_resolution") {
            auto v = node.value<std::int64_t>();
            // 16 texels is the least that still makes a recognisable reflection; 4096 is the
            // most any GL 4.5 driver must support for cube maps at these formats.
            if (!v || *v < 16 || *v > 4096) {
                return makeError("parseRenderSettings: render.env_resolution must be an integer "
                                 "in 16..4096");
            }
            s.envResolution = static_cast<int>(*v);
        } else if (k == "force_env_update") {
            auto v = node.value<bool>();
            if (!v) {
                return makeError("parseRenderSettings: render.force_env_update must be a boolean");
            }
            s.forceEnvUpdate = *v;
        } else if (k == "env_shader_cost") {
            auto v = node.value<std::int64_t>();
            if (!v || *v < 0 || *v > 100000) {
                return makeError("parseRenderSettings: render.env_shader_cost must be an integer "
                                 "in 0..100000");
            }
            s.envShaderCost = static_cast<int>(*v);
        } else {
            return makeError("parseRenderSettings: unknown key 'render." + k + "'");
        }
    }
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

} // namespace speculum::node

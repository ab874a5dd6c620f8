// calibrated-wall.toml and the tables beside it: the folder a wall runs from, wherever it is
// copied (calibrate.h).
#include "speculum/calibration/calibrate.h"

#include "speculum/display/colour_correction.h"
#include "speculum/display/warp_lut.h"

#include <fstream>

namespace speculum::calibration {

Expected<std::filesystem::path> writeCalibratedWall(const WallConfig& wall,
                                                    const WallConfig& sourceWall,
                                                    const std::vector<ProjectorMeasurement>& m,
                                                    const std::filesystem::path& outDir) {
    std::vector<std::pair<int, display::WarpLut>> tables;
    std::vector<std::pair<int, std::optional<RenderFrustum>>> frusta;
    for (const ProjectorMeasurement& p : m) {
        tables.emplace_back(p.id, p.table);
        frusta.emplace_back(p.id, p.renderExtents);
    }
    const std::string note =
        wall.tileWidth == sourceWall.tileWidth && wall.tileHeight == sourceWall.tileHeight
            ? std::string()
            : "measured at " + std::to_string(wall.tileWidth) + "x" +
                  std::to_string(wall.tileHeight) +
                  " per projector (--scale), tables resampled "
                  "to the native " +
                  std::to_string(sourceWall.tileWidth) + "x" +
                  std::to_string(sourceWall.tileHeight) + " (display::resampleWarp)";
    return writeCalibratedTables(sourceWall, tables, {}, outDir, note, frusta);
}

Expected<std::filesystem::path>
writeCalibratedTables(const WallConfig& sourceWall,
                      const std::vector<std::pair<int, display::WarpLut>>& tables,
                      const std::vector<std::pair<int, display::ColourCorrection>>& colours,
                      const std::filesystem::path& outDir, const std::string& note,
                      const std::vector<std::pair<int, std::optional<RenderFrustum>>>& frusta) {
    std::error_code ec;
    std::filesystem::create_directories(outDir, ec);
    if (ec) {
        return makeError("writeCalibratedWall: cannot create '" + outDir.string() +
                         "': " + ec.message());
    }
    // The projectors' native size: the folder is what a real wall runs (at any --scale).
    WallConfig out = sourceWall;
    const auto n = static_cast<size_t>(out.nodeCount());
    if (out.projectors.size() != n) {
        out.projectors.resize(n);
        for (size_t i = 0; i < n; ++i) {
            out.projectors[i].id = static_cast<int>(i);
        }
    }
    auto projector = [&](int id) -> ProjectorConfig* {
        for (ProjectorConfig& pc : out.projectors) {
            if (pc.id == id) {
                return &pc;
            }
        }
        return nullptr;
    };
    for (const auto& [id, table] : tables) {
        const std::string name = "node" + std::to_string(id) + ".pfm";
        const display::WarpLut native = display::resampleWarp(table, out.tileWidth, out.tileHeight);
        if (auto s = display::writePfm(native, outDir / name); !s) {
            return makeError("writeCalibratedWall: " + s.error().message);
        }
        if (ProjectorConfig* pc = projector(id)) {
            pc->calibration = name;
            pc->calibrationTopDown = false; // written in the format's order
        }
    }
    // Tangents, so the same extents hold at the native size the tables are resampled to.
    for (const auto& [id, extents] : frusta) {
        if (ProjectorConfig* pc = projector(id)) {
            pc->renderFrustum = extents;
        }
    }
    for (const auto& [id, colour] : colours) {
        const auto file = display::colourFileFor(outDir / ("node" + std::to_string(id) + ".pfm"));
        if (auto s = display::writeColourCorrection(
                display::resampleColourCorrection(colour, out.tileWidth, out.tileHeight), file);
            !s) {
            return makeError("writeCalibratedWall: " + s.error().message);
        }
    }
    // Every path relative to the wall file, so the folder can be copied to the wall's hosts:
    // the secret beside it, a copy of the calibrated wall's own (owner-only, as
    // deploy/lib/cluster.sh makes it) when it has one.
    const std::filesystem::path secret = sourceWall.resolve(sourceWall.cluster.secretFile);
    out.cluster.secretFile = "cluster.secret";
    const std::filesystem::path copy = outDir / "cluster.secret";
    if (std::filesystem::is_regular_file(secret) &&
        !std::filesystem::equivalent(secret, copy, ec)) {
        std::filesystem::copy_file(secret, copy, std::filesystem::copy_options::overwrite_existing,
                                   ec);
        if (!ec) {
            std::filesystem::permissions(
                copy, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write,
                std::filesystem::perm_options::replace, ec);
        }
        if (ec) {
            return makeError("writeCalibratedWall: cannot copy the cluster secret '" +
                             secret.string() + "' to '" + copy.string() + "': " + ec.message());
        }
    }
    const auto file = outDir / "calibrated-wall.toml";
    std::ofstream f(file);
    if (!note.empty()) {
        f << "# " << note << "\n";
    }
    f << wallConfigToToml(out);
    if (!f) {
        return makeError("writeCalibratedWall: cannot write '" + file.string() + "'");
    }
    return file;
}

} // namespace speculum::calibration

#include "run_outputs.h"

#include "speculum/display/dome_view.h"
#include "speculum/master/cost_model.h"
#include "speculum/display/stitch.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <fstream>
#include <iostream>

namespace speculum::master {

RunOutputs::RunOutputs(std::filesystem::path outDir, const WallConfig& wall,
                       const display::RenderSettings& render)
    : mOutDir(std::move(outDir)), mWall(wall), mRender(render) {}

Status RunOutputs::write(const RunStats& stats, const std::vector<ImageRGBA8>& tiles) const {
    std::error_code ec;
    std::filesystem::create_directories(mOutDir / "tiles", ec);
    if (ec) {
        return makeError("RunOutputs::write: cannot create '" + (mOutDir / "tiles").string() +
                         "': " + ec.message());
    }
    if (auto s = writeStats(stats); !s) {
        return s;
    }
    if (auto s = writeModel(stats); !s) {
        return s;
    }
    bool haveTiles = tiles.size() == static_cast<size_t>(mWall.nodeCount()) &&
                     std::all_of(tiles.begin(), tiles.end(),
                                 [](const ImageRGBA8& t) { return !t.pixels.empty(); });
    if (!haveTiles) {
        return {};
    }
    if (auto s = writeTiles(tiles); !s) {
        return s;
    }
    return mWall.screenType == ScreenType::Dome ? writeEyeView(tiles) : writeWall(tiles);
}

Status RunOutputs::writeStats(const RunStats& stats) const {
    printTable(stats, std::cout);
    std::ofstream table(mOutDir / "stats.txt");
    printTable(stats, table);
    std::ofstream csv(mOutDir / "stats.csv");
    writeCsv(stats, csv);
    if (!table || !csv) {
        return makeError("RunOutputs::write: cannot write stats into '" + mOutDir.string() + "'");
    }
    return {};
}

Status RunOutputs::writeModel(const RunStats& stats) const {
    if (stats.frames.empty()) {
        return {}; // nothing was measured: no model to report
    }
    const RunMeasurement m =
        measureModelInputs(stats, mRender.envStrategy, mRender.envResolution, mRender.envFormat);
    std::ofstream md(mOutDir / "model.md");
    writeModelReport(m, md);
    std::ofstream csv(mOutDir / "model.csv");
    writeModelCsv(m, csv);
    if (!md || !csv) {
        return makeError("RunOutputs::write: cannot write model.md / model.csv into '" +
                         mOutDir.string() + "'");
    }
    return {};
}

Status RunOutputs::writeTiles(const std::vector<ImageRGBA8>& tiles) const {
    for (size_t i = 0; i < tiles.size(); ++i) {
        if (auto s =
                writeImage(tiles[i], mOutDir / "tiles" / ("node" + std::to_string(i) + ".png"));
            !s) {
            return s;
        }
    }
    return {};
}

// Dome tiles are views of curved patches: laid side by side they are no wall. What the audience
// sees is the dome from the eye: the tiles through the nominal warps and projectors, overlaps
// averaged (an ideal blend).
Status RunOutputs::writeEyeView(const std::vector<ImageRGBA8>& tiles) const {
    display::ViewerCamera camera;
    camera.width = camera.height = std::clamp(mWall.tileWidth, 256, 1024);
    auto view = display::domeEyeView(mWall, tiles, camera);
    if (!view) {
        return makeError("RunOutputs::write: " + view.error().message);
    }
    const auto file = mOutDir / "eye-view.png";
    if (auto s = writeImage(view->image, file); !s) {
        return s;
    }
    spdlog::info("master: wrote {} tiles and {} ({}x{} camera at the eye, {:.0f} deg: "
                 "nominal projectors and warps, {} of {} lit pixels in overlaps, averaged; "
                 "{:.0f} ms mapping + {:.0f} ms composite)",
                 tiles.size(), file.string(), camera.width, camera.height, camera.fovDeg,
                 view->overlapPixels, view->litPixels, view->buildMs, view->compositeMs);
    return {};
}

Status RunOutputs::writeWall(const std::vector<ImageRGBA8>& tiles) const {
    auto wallImage = display::stitchWall(mWall, tiles);
    const auto file = mOutDir / "wall.png";
    if (auto s = writeImage(wallImage, file); !s) {
        return s;
    }
    spdlog::info("master: wrote {} tiles and {} ({}x{})", tiles.size(), file.string(),
                 wallImage.width, wallImage.height);
    return {};
}

} // namespace speculum::master

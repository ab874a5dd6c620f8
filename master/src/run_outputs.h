#pragma once
// What a run leaves in its output folder: the stats table (also on stdout) and CSV, and from
// the captured last frame the tiles and the preview of the whole wall (planar: wall.png, the
// stitched tiles; dome: eye-view.png, the dome as the viewer's eye sees it), and the cost model's
// inputs, fits and predictions measured from the run (model.md, model.csv).
//
// Threads: any; touches no cluster state.

#include "speculum/common/expected.h"
#include "speculum/common/image.h"
#include "speculum/common/wall.h"
#include "speculum/display/render_settings.h"
#include "speculum/master/stats.h"

#include <filesystem>
#include <vector>

namespace speculum::master {

class RunOutputs {
public:
    // Keeps a reference to `wall`, which outlives the outputs. `render` is what the nodes ran
    // (the strategy and cube resolution the cost model report needs).
    RunOutputs(std::filesystem::path outDir, const WallConfig& wall,
               const display::RenderSettings& render);

    // The stats always; tiles and preview only when every node's tile is there. Errors name
    // RunOutputs::write or the image writer, and the file.
    Status write(const RunStats& stats, const std::vector<ImageRGBA8>& tiles) const;

private:
    Status writeStats(const RunStats& stats) const;
    Status writeModel(const RunStats& stats) const;
    Status writeTiles(const std::vector<ImageRGBA8>& tiles) const;
    Status writeEyeView(const std::vector<ImageRGBA8>& tiles) const;
    Status writeWall(const std::vector<ImageRGBA8>& tiles) const;

    std::filesystem::path mOutDir;
    const WallConfig& mWall;
    display::RenderSettings mRender;
};

} // namespace speculum::master

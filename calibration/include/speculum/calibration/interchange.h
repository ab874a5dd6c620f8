#pragma once
// speculum-calibrate's exchange with other warp tools: a calibrated wall (calibrated-wall.toml
// and what it names, or any wall: nominal warps where it names none) to a VESA MPCDI file or to
// Paul Bourke warp meshes, and back to Speculum's own tables plus a wall config naming them
// (writeCalibratedTables: portable, native size). Formats: speculum/display/mpcdi.h,
// speculum/display/bourke.h. Every error names the function and the file.

#include "speculum/common/expected.h"
#include "speculum/display/mpcdi.h"

#include <filesystem>
#include <string>

namespace speculum::calibration {

// One region per projector (display::mpcdiRegionId), at the projectors' native size. Returns
// a one-line summary ("6 regions, profile 3d, level 2").
Expected<std::string> exportMpcdi(const std::filesystem::path& wallFile,
                                  const std::filesystem::path& mpcdiFile,
                                  display::MpcdiProfile profile);
// The regions of `mpcdiFile` as tables of the wall `wallFile` describes (its projector count
// and sizes, its screen and eye for a 3d file): region "projector-<id>" for projector id, or
// the regions in file order when the file does not use those ids. `warpTopDown`: the PFMs
// store their top row first. Writes outDir/calibrated-wall.toml; returns its path.
Expected<std::filesystem::path> importMpcdi(const std::filesystem::path& mpcdiFile,
                                            const std::filesystem::path& wallFile,
                                            const std::filesystem::path& outDir,
                                            bool warpTopDown = false);

// outDir/projector-<id>.txt per projector, a node every `step` pixels.
Expected<std::string> exportBourke(const std::filesystem::path& wallFile,
                                   const std::filesystem::path& outDir, int step = 1);
// inDir/projector-<id>.txt for every projector of `wallFile`, to outDir (as importMpcdi).
Expected<std::filesystem::path> importBourke(const std::filesystem::path& inDir,
                                             const std::filesystem::path& wallFile,
                                             const std::filesystem::path& outDir);

} // namespace speculum::calibration

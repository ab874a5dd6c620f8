#pragma once
// What a wall config's [[projector]] calibration names, loaded for the projector at the wall's
// tile size: one loader for the node (TileProjection), the master's pre-flight check and the
// evaluation tools, so all of them accept and refuse the same files with the same words.
//
//   calibration = "node0.pfm"          a warp table (warp_lut.h), and the colour correction
//                                      beside it (colourFileFor) if there is one
//   calibration = "wall.mpcdi#region"  region `region` of an MPCDI file (mpcdi.h): its warp
//                                      expressed in the tile's render frustum, its alpha and
//                                      beta maps as a colour correction (identity gamut matrix,
//                                      sRGB output). A 2d region's warp is in buffer
//                                      coordinates, the tile's rectangle being the region's
//                                      x, y, xsize, ysize (the nominal frustum's tile, the
//                                      table re-expressed in a stored render_frustum); a 3d
//                                      region's warp is screen points (rig space), projected
//                                      through the tile's frustum (tileRigFrustum).
// Paths are relative to the wall file's folder. Tables, maps and regions at the size the
// projector has before WallConfig::scaledDown (a calibrated wall keeps its projectors' native
// size) are resampled to the tile (resampleWarp), so a wall runs at any --scale.

#include "speculum/common/expected.h"
#include "speculum/common/frustum.h"
#include "speculum/common/wall.h"
#include "speculum/display/colour_correction.h"
#include "speculum/display/mpcdi.h"
#include "speculum/display/warp_lut.h"

#include <filesystem>
#include <optional>
#include <string>

namespace speculum::display {

struct ProjectorCalibration {
    WarpLut warp; // the wall's tile size
    std::optional<ColourCorrection> colour;
    std::string description; // "warp 'file'", "MPCDI 'file' region 'r' (3d, level 2)"
};

// The rig-space frustum tile `tileId` renders with: a dome's nominalDomeProjection frustum, a
// planar tile's Kooima frustum at the rig's own pose, either with the extents of its
// [[projector]] render_frustum where the wall has one (renderFrustum). Errors: a dome tile that
// misses the dome.
Expected<Frustum> tileRigFrustum(const WallConfig& wall, int tileId);
// The same without the render_frustum: the tile's nominal frustum, the one 2d MPCDI buffer
// coordinates refer to.
Expected<Frustum> nominalTileRigFrustum(const WallConfig& wall, int tileId);

// "dir/wall.mpcdi#projector-2" -> {dir/wall.mpcdi, projector-2}; nullopt when `calibration`
// does not name an MPCDI file (no ".mpcdi" before a '#' or at the end). Without a '#' the
// region is empty: the projector's default region id, mpcdiRegionId(id).
struct MpcdiReference {
    std::filesystem::path file;
    std::string region;
};
std::optional<MpcdiReference> parseMpcdiReference(const std::string& calibration);
// The region id Speculum writes for projector `id`: "projector-<id>".
std::string mpcdiRegionId(int id);

// An MPCDI region as the table and colour correction of tile `tileId` (rigFrustum: the
// tile's, tileRigFrustum). The region's resolution must be the tile's or the one it is scaled
// from; a warp grid coarser than the region is sampled corner to corner (first and last
// samples on the first and last pixel centres), bilinearly, unknown samples as resampleWarp
// treats them. Errors name the region: another resolution, coordinates beyond
// kMaxWarpCoordinate tiles.
Expected<ProjectorCalibration> calibrationFromMpcdi(const MpcdiRegion& region, MpcdiProfile profile,
                                                    const WallConfig& wall, int tileId,
                                                    const Frustum& rigFrustum);
// The other way: the table (and, if given, colour correction's alpha and beta maps) of tile
// `tileId` as a region `id` at the table's resolution. Unknown entries (NaN or confidence 0)
// are written as NaN; a fractional confidence is multiplied into the alpha map (the node's
// output is the same: confidence and alpha both scale the linear colour before the black
// lift). A 3d region holds each pixel's screen point relative to the eye (originOf3DData
// idealEyePoint, metres), or NaN where its line of sight misses the screen. Gamut matrix and
// transfer curves have no place in the 2d and 3d profiles and are not written.
MpcdiRegion mpcdiFromCalibration(const WarpLut& table, const ColourCorrection* colour,
                                 MpcdiProfile profile, const WallConfig& wall, int tileId,
                                 const Frustum& rigFrustum, const std::string& id);

// What wall.projectors names for tile `tileId` (nullopt: nothing, the nominal warp), resolved
// against `wallDir`. `rigFrustum`, when given, saves computing tileRigFrustum for a 3d MPCDI
// region. Errors name TileProjection::create and the projector, then the reader's reason.
Expected<std::optional<ProjectorCalibration>>
loadProjectorCalibration(const WallConfig& wall, int tileId, const std::filesystem::path& wallDir,
                         const Frustum* rigFrustum = nullptr);

} // namespace speculum::display

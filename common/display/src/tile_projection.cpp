#include "speculum/display/tile_projection.h"

#include "speculum/common/check.h"
#include "speculum/display/dome_projection.h"
#include "speculum/display/projector_calibration.h"

namespace speculum::display {

Expected<TileProjection> TileProjection::create(const WallConfig& wall, int tileId,
                                                const std::filesystem::path& wallDir) {
    SPECULUM_CHECK(tileId >= 0 && tileId < wall.nodeCount())
        << "TileProjection::create: tile " << tileId << " of " << wall.nodeCount();
    const std::string who = "TileProjection::create: projector " + std::to_string(tileId);
    TileProjection out;
    out.mWall = wall;
    out.mTileId = tileId;
    out.mDescription = "planar tile, no warp";
    if (wall.screenType == ScreenType::Dome) {
        auto dome = nominalDomeProjection(wall, tileId);
        if (!dome) {
            return makeError(who + ": " + dome.error().message);
        }
        out.mDomeRigFrustum = dome->rigFrustum;
        out.mDescription = "dome, nominal warp (" + std::to_string(dome->confidentPixels) + " of " +
                           std::to_string(wall.tileWidth * wall.tileHeight) +
                           " projector pixels on the tile)";
        out.mWarp = std::move(dome->warp);
    }
    const Frustum* rigFrustum = out.mDomeRigFrustum ? &*out.mDomeRigFrustum : nullptr;
    auto calibration = loadProjectorCalibration(wall, tileId, wallDir, rigFrustum);
    if (!calibration) {
        return calibration.error();
    }
    if (!calibration->has_value()) {
        return out;
    }
    out.mWarp = std::move((*calibration)->warp);
    out.mColour = std::move((*calibration)->colour);
    out.mDescription = (*calibration)->description;
    return out;
}

Frustum TileProjection::frustum(const CameraPose& pose) const {
    return mDomeRigFrustum ? rigFrustumToWorld(*mDomeRigFrustum, pose)
                           : tileFrustum(mWall, mTileId, pose);
}

} // namespace speculum::display

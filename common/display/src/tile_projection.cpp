#include "speculum/display/tile_projection.h"

#include "speculum/common/check.h"
#include "speculum/display/dome_projection.h"
#include "speculum/display/projector_calibration.h"

namespace speculum::display {

namespace {

std::optional<RenderFrustum> storedExtents(const WallConfig& wall, int tileId) {
    for (const ProjectorConfig& p : wall.projectors) {
        if (p.id == tileId) {
            return p.renderFrustum;
        }
    }
    return std::nullopt;
}

} // namespace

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
        out.mDomeRigFrustum = renderFrustum(wall, tileId, dome->rigFrustum);
        out.mDescription = "dome, nominal warp (" + std::to_string(dome->confidentPixels) + " of " +
                           std::to_string(wall.tileWidth * wall.tileHeight) +
                           " projector pixels on the tile)";
        // The config refuses a render_frustum without a calibration; a wall built in code may
        // still have one, and the nominal table must then follow the frustum.
        out.mWarp = storedExtents(wall, tileId)
                        ? warpInFrustum(dome->warp, dome->rigFrustum, *out.mDomeRigFrustum)
                        : std::move(dome->warp);
    } else {
        out.mExtents = storedExtents(wall, tileId);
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
    if (storedExtents(wall, tileId)) {
        out.mDescription += ", render frustum re-fitted by the calibration";
    }
    return out;
}

Frustum TileProjection::frustum(const CameraPose& pose) const {
    if (mDomeRigFrustum) {
        return rigFrustumToWorld(*mDomeRigFrustum, pose);
    }
    const Frustum f = tileFrustum(mWall, mTileId, pose);
    return mExtents ? withExtents(f, *mExtents) : f;
}

} // namespace speculum::display

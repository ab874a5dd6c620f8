// The uncalibrated dome warp: projector pixel -> nominal projector ray -> dome point -> eye ->
// rendered tile, and back.
#include "speculum/display/dome_projection.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace speculum;

TEST(DomeProjectionTest, EveryTileMapsBackToTheSameDomePoint) {
    WallConfig wall = test::domeWall();
    DomeModel dome = makeDomeModel(wall);
    for (int id = 0; id < wall.nodeCount(); ++id) {
        auto proj = display::nominalDomeProjection(wall, id);
        ASSERT_TRUE(proj) << proj.error().message;
        // Most of each projector lands on the dome inside its tile (the lower row loses the
        // part of its image that spills below the rim).
        EXPECT_GT(proj->confidentPixels, wall.tileWidth * wall.tileHeight / 2) << "tile " << id;
        ProjectorModel projector = nominalDomeProjector(wall, dome, id);
        glm::dmat4 rigFromClip = glm::inverse(proj->rigFrustum.projection * proj->rigFrustum.view);
        double worst = 0.0;
        for (int y = 0; y < wall.tileHeight; y += 7) {
            for (int x = 0; x < wall.tileWidth; x += 7) {
                const float* t = proj->warp.at(x, y);
                if (t[2] <= 0.0f) {
                    continue;
                }
                // From the tile position back through the eye onto the dome.
                glm::dvec4 far =
                    rigFromClip * glm::dvec4(2.0 * t[0] - 1.0, 1.0 - 2.0 * t[1], 1.0, 1.0);
                glm::dvec3 dir = glm::normalize(glm::dvec3(far) / far.w - wall.eye);
                auto fromEye = dome.intersectScreen(wall.eye, dir);
                auto ray = projector.pixelRay(glm::dvec2(x, y));
                ASSERT_TRUE(ray);
                auto fromProjector = dome.intersectScreen(ray->origin, ray->direction);
                ASSERT_TRUE(fromEye && fromProjector);
                worst = std::max(worst, glm::length(*fromEye - *fromProjector));
            }
        }
        // The table stores float tile coordinates: 2^-24 of a unit tile over a ~2 m patch of
        // dome is ~1e-7 m; 1e-5 m (a hundredth of a millimetre) leaves room for that.
        EXPECT_LT(worst, 1e-5) << "tile " << id;
    }
}

TEST(DomeProjectionTest, CameraPoseMovesTheFrustumRigidly) {
    WallConfig wall = test::domeWall();
    auto proj = display::nominalDomeProjection(wall, 1);
    ASSERT_TRUE(proj);
    CameraPose camera;
    camera.position = glm::dvec3(1e5, 20.0, -3e4);
    camera.yawDeg = 35.0;
    Frustum world = display::rigFrustumToWorld(proj->rigFrustum, camera);
    glm::dmat4 rigToWorld = CameraPose{glm::dvec3(0.0), camera.yawDeg, 0.0, 0.0}.rigToWorld();
    // A rig point seen by the rig frustum lands on the same clip position after the move.
    glm::dvec3 rigPoint = wall.eye + glm::dvec3(0.3, 1.5, -1.0);
    glm::dvec3 worldPoint =
        camera.position + glm::dvec3(rigToWorld * glm::dvec4(rigPoint - wall.eye, 0.0));
    glm::dvec4 a = proj->rigFrustum.projection * proj->rigFrustum.view * glm::dvec4(rigPoint, 1.0);
    glm::dvec4 b =
        world.projection * world.viewRotation * glm::dvec4(worldPoint - world.eyeWorld, 1.0);
    // Same projection of the same point, computed camera-relative: double rounding only.
    EXPECT_NEAR(a.x / a.w, b.x / b.w, 1e-12);
    EXPECT_NEAR(a.y / a.w, b.y / b.w, 1e-12);
}

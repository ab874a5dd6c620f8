// Off-axis tile frusta: the tiles stitch into exactly the whole-wall image, for on-screen and
// off-screen points, in awkward configurations (off-centre or very close eye, 1-pixel tiles,
// a camera 1e5 m from the origin).
//
// Tolerances:
//  - kNdcTol 1e-9: tile corners land on NDC +-1. The math is a handful of double operations on
//    values of order 1 (~1e-15 error); 1e-9 leaves room for the large-coordinate cases while
//    still catching any real off-by-a-pixel (2e-3 in NDC for a 1024-pixel tile).
//  - kPixelTol 1e-6 px: the stitching requirement from the brief. A seam shows at ~0.5 px; six
//    orders of margin make the check about the formulas, not about luck.
//  - kDepthTol 1e-9 in NDC depth: all tiles share eye and plane normal, so depth must agree as
//    closely as the corners do.
//  - kRelTol 1e-9 relative: view vs viewRotation for a camera at 1e5 m; cancellation of 1e5-sized
//    terms costs ~1e-16 * 1e5 / 2.5 ~ 1e-11 relative, so 1e-9 is comfortable but would catch a
//    float-precision path (~1e-7 * 1e5 = 1e-2).

#include "speculum/common/check.h"
#include "speculum/common/frustum.h"
#include "speculum/common/wall.h"

#include <gtest/gtest.h>

#include <glm/ext/matrix_transform.hpp>
#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace speculum {
namespace {

constexpr double kNdcTol = 1e-9;
constexpr double kPixelTol = 1e-6;
constexpr double kDepthTol = 1e-9;
constexpr double kRelTol = 1e-9;

struct Projected {
    glm::dvec2 pixel; // continuous pixel coordinates in `px`: x right, y down from top-left
    glm::dvec3 ndc;
    double w;
};

Projected project(const Frustum& f, const PixelRect& px, const glm::dvec3& world) {
    glm::dvec4 clip = f.projection * (f.view * glm::dvec4(world, 1.0));
    Projected p;
    p.w = clip.w;
    p.ndc = glm::dvec3(clip) / clip.w;
    p.pixel = glm::dvec2((p.ndc.x + 1.0) * 0.5 * px.width, (1.0 - p.ndc.y) * 0.5 * px.height);
    return p;
}

// Independent of planarPixelRect: rig-space point at wall pixel (X, Y), pixel (0,0) being the
// wall's top-left corner.
glm::dvec3 screenPoint(const WallConfig& wall, double X, double Y) {
    const glm::dvec3 n = glm::normalize(wall.planar.normal);
    const glm::dvec3 right = glm::normalize(glm::cross(wall.planar.up, n));
    const glm::dvec3 up = glm::cross(n, right);
    const double mx = wall.planar.width / wall.totalWidth();
    const double my = wall.planar.height / wall.totalHeight();
    return wall.planar.center + right * (X * mx - wall.planar.width / 2.0) +
           up * (wall.planar.height / 2.0 - Y * my);
}

glm::dvec3 rigToWorldPoint(const WallConfig& wall, const CameraPose& camera, const glm::dvec3& p) {
    return glm::dvec3(camera.rigToWorld() * glm::dvec4(p - wall.eye, 1.0));
}

PixelRect wholeWall(const WallConfig& wall) {
    return PixelRect{0, 0, wall.totalWidth(), wall.totalHeight()};
}

WallConfig withSquarePixels(WallConfig w) {
    w.planar.height = w.totalHeight() * (w.planar.width / w.totalWidth());
    w.projectors.clear();
    return w;
}

// The core property: every tile is the whole-wall frustum cropped to its pixels.
void checkStitching(const WallConfig& wall, const CameraPose& camera, unsigned seed,
                    int samples = 400) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const Frustum full = wallFrustum(wall, camera);
    const PixelRect fullRect = wholeWall(wall);
    std::vector<Frustum> tiles;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        tiles.push_back(tileFrustum(wall, id, camera));
    }

    // Corners of each tile's rect go to NDC (+-1, +-1).
    for (int id = 0; id < wall.nodeCount(); ++id) {
        const PixelRect r = wall.tileRect(id);
        const struct {
            double x, y, ndcX, ndcY;
        } corners[] = {{0.0, 0.0, -1.0, 1.0},
                       {1.0, 0.0, 1.0, 1.0},
                       {0.0, 1.0, -1.0, -1.0},
                       {1.0, 1.0, 1.0, -1.0}};
        for (const auto& c : corners) {
            glm::dvec3 world = rigToWorldPoint(
                wall, camera, screenPoint(wall, r.x + c.x * r.width, r.y + c.y * r.height));
            Projected p = project(tiles[id], r, world);
            EXPECT_NEAR(p.ndc.x, c.ndcX, kNdcTol) << "tile " << id;
            EXPECT_NEAR(p.ndc.y, c.ndcY, kNdcTol) << "tile " << id;
        }
    }

    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> ux(0.0, wall.totalWidth());
    std::uniform_real_distribution<double> uy(0.0, wall.totalHeight());
    const glm::dvec3 n = glm::normalize(wall.planar.normal);
    const double eyeDistance = glm::dot(wall.eye - wall.planar.center, n);
    // Behind the screen by up to 3 m, in front up to half-way to the eye (closer points project
    // far outside the wall and only test the same linear map at larger magnitudes).
    std::uniform_real_distribution<double> ud(-3.0, 0.5 * eyeDistance);

    for (int i = 0; i < samples; ++i) {
        const double X = ux(rng);
        const double Y = uy(rng);
        const glm::dvec3 onScreen = rigToWorldPoint(wall, camera, screenPoint(wall, X, Y));
        Projected pw = project(full, fullRect, onScreen);
        EXPECT_NEAR(pw.pixel.x, X, kPixelTol);
        EXPECT_NEAR(pw.pixel.y, Y, kPixelTol);
        int containing = 0;
        for (int id = 0; id < wall.nodeCount(); ++id) {
            const PixelRect r = wall.tileRect(id);
            if (X < r.x || X > r.x + r.width || Y < r.y || Y > r.y + r.height) {
                continue;
            }
            ++containing;
            Projected pt = project(tiles[id], r, onScreen);
            EXPECT_NEAR(pt.pixel.x, X - r.x, kPixelTol) << "tile " << id;
            EXPECT_NEAR(pt.pixel.y, Y - r.y, kPixelTol) << "tile " << id;
        }
        EXPECT_GE(containing, 1) << "wall pixel " << X << "," << Y << " in no tile";

        // Off the screen plane: the tile image is still the wall image shifted by the tile
        // origin, with identical depth, for every tile (inside its viewport or not).
        const glm::dvec3 off = rigToWorldPoint(wall, camera, screenPoint(wall, X, Y) + n * ud(rng));
        Projected ow = project(full, fullRect, off);
        ASSERT_GT(ow.w, 0.0);
        for (int id = 0; id < wall.nodeCount(); ++id) {
            const PixelRect r = wall.tileRect(id);
            Projected ot = project(tiles[id], r, off);
            EXPECT_NEAR(ot.pixel.x + r.x, ow.pixel.x, kPixelTol) << "tile " << id;
            EXPECT_NEAR(ot.pixel.y + r.y, ow.pixel.y, kPixelTol) << "tile " << id;
            EXPECT_NEAR(ot.ndc.z, ow.ndc.z, kDepthTol) << "tile " << id;
        }
    }
}

TEST(FrustumTest, DefaultWallFrustumValues) {
    const WallConfig wall = planarWall();
    const Frustum f = wallFrustum(wall, CameraPose{});
    // Exact geometry: half-width 1.434 m, half-height 0.73 m at 2.5 m, scaled to near 0.05.
    // 1e-12 covers the few roundings of a direct formula.
    EXPECT_NEAR(f.left, -1.434 * 0.05 / 2.5, 1e-12);
    EXPECT_NEAR(f.right, 1.434 * 0.05 / 2.5, 1e-12);
    EXPECT_NEAR(f.bottom, -0.73 * 0.05 / 2.5, 1e-12);
    EXPECT_NEAR(f.top, 0.73 * 0.05 / 2.5, 1e-12);
    EXPECT_EQ(f.nearPlane, 0.05);
    EXPECT_EQ(f.farPlane, 500.0);
    EXPECT_EQ(f.eyeWorld, glm::dvec3(0.0));
    const double hfovDeg = glm::degrees(2.0 * std::atan(f.right / f.nearPlane));
    EXPECT_NEAR(hfovDeg, 60.0, 0.5); // "about 60 degrees" (59.7)

    const ScreenRect r = planarPixelRect(wall, wholeWall(wall));
    EXPECT_NEAR(glm::length(r.lowerLeft - glm::dvec3(-1.434, -0.73, 0.0)), 0.0, 1e-12);
    EXPECT_NEAR(glm::length(r.lowerRight - glm::dvec3(1.434, -0.73, 0.0)), 0.0, 1e-12);
    EXPECT_NEAR(glm::length(r.upperLeft - glm::dvec3(-1.434, 0.73, 0.0)), 0.0, 1e-12);
    // Tile 0 is the top-left one.
    const ScreenRect t0 = planarPixelRect(wall, wall.tileRect(0));
    EXPECT_NEAR(glm::length(t0.upperLeft - glm::dvec3(-1.434, 0.73, 0.0)), 0.0, 1e-12);
}

TEST(FrustumTest, CameraOrientationConventions) {
    const WallConfig wall = planarWall();
    auto centreOf = [&](const CameraPose& cam, const glm::dvec3& world) {
        return project(wallFrustum(wall, cam), wholeWall(wall), world).ndc;
    };
    // Yaw 0 looks down -Z.
    glm::dvec3 c = centreOf(CameraPose{}, glm::dvec3(0.0, 0.0, -10.0));
    EXPECT_NEAR(c.x, 0.0, kNdcTol);
    EXPECT_NEAR(c.y, 0.0, kNdcTol);
    // Positive yaw turns left (about +Y): yaw 90 looks down -X.
    CameraPose yawed;
    yawed.yawDeg = 90.0;
    c = centreOf(yawed, glm::dvec3(-10.0, 0.0, 0.0));
    EXPECT_NEAR(c.x, 0.0, kNdcTol);
    EXPECT_NEAR(c.y, 0.0, kNdcTol);
    // Positive pitch looks up.
    CameraPose pitched;
    pitched.pitchDeg = 90.0;
    c = centreOf(pitched, glm::dvec3(0.0, 10.0, 0.0));
    EXPECT_NEAR(c.x, 0.0, kNdcTol);
    EXPECT_NEAR(c.y, 0.0, kNdcTol);
    // The eye sits at camera.position.
    CameraPose moved;
    moved.position = glm::dvec3(4.0, 5.0, 6.0);
    EXPECT_EQ(wallFrustum(wall, moved).eyeWorld, moved.position);
}

TEST(FrustumTest, ViewRotationIsViewWithoutTranslation) {
    const WallConfig wall = planarWall();
    CameraPose cam;
    cam.position = glm::dvec3(1.0, 2.0, 3.0);
    cam.yawDeg = 20.0;
    cam.pitchDeg = 10.0;
    cam.rollDeg = -5.0;
    const Frustum f = tileFrustum(wall, 4, cam);
    const glm::dmat4 expected = f.view * glm::translate(glm::dmat4(1.0), f.eyeWorld);
    for (int c = 0; c < 4; ++c) {
        for (int r = 0; r < 4; ++r) {
            EXPECT_NEAR(f.viewRotation[c][r], expected[c][r], 1e-12); // entries of order 1
        }
    }
}

TEST(FrustumTest, TilesStitchIntoTheWall) {
    checkStitching(planarWall(), CameraPose{}, 1);
    CameraPose cam;
    cam.position = glm::dvec3(3.0, -2.0, 7.0);
    cam.yawDeg = 30.0;
    cam.pitchDeg = -10.0;
    cam.rollDeg = 5.0;
    checkStitching(planarWall(), cam, 2);
}

TEST(FrustumTest, OffCentreEye) {
    WallConfig wall = planarWall();
    wall.eye = glm::dvec3(1.3, -0.6, 0.4);
    checkStitching(wall, CameraPose{}, 3);
    CameraPose cam;
    cam.yawDeg = -45.0;
    cam.pitchDeg = 15.0;
    checkStitching(wall, cam, 4);
}

TEST(FrustumTest, TiltedScreen) {
    WallConfig wall = planarWall();
    wall.planar.center = glm::dvec3(0.3, 1.0, -0.5);
    wall.planar.normal = glm::dvec3(0.3, -0.2, 1.0);
    wall.planar.up = glm::dvec3(0.1, 1.0, 0.05); // not perpendicular to the normal: projected
    wall.eye = glm::dvec3(-0.4, 0.7, 2.0);
    const ScreenRect r = planarPixelRect(wall, wholeWall(wall));
    const glm::dvec3 n = glm::normalize(wall.planar.normal);
    // Corners in the plane and the rectangle has the configured size (metres, ~1e-15 error).
    EXPECT_NEAR(glm::dot(r.lowerLeft - wall.planar.center, n), 0.0, 1e-12);
    EXPECT_NEAR(glm::dot(r.lowerRight - wall.planar.center, n), 0.0, 1e-12);
    EXPECT_NEAR(glm::dot(r.upperLeft - wall.planar.center, n), 0.0, 1e-12);
    EXPECT_NEAR(glm::length(r.lowerRight - r.lowerLeft), wall.planar.width, 1e-12);
    EXPECT_NEAR(glm::length(r.upperLeft - r.lowerLeft), wall.planar.height, 1e-12);
    EXPECT_NEAR(glm::dot(r.lowerRight - r.lowerLeft, r.upperLeft - r.lowerLeft), 0.0, 1e-12);
    CameraPose cam;
    cam.position = glm::dvec3(-20.0, 3.0, 11.0);
    cam.yawDeg = 120.0;
    cam.rollDeg = 30.0;
    checkStitching(wall, cam, 5);
}

TEST(FrustumTest, EyeVeryCloseToTheScreen) {
    WallConfig wall = planarWall();
    wall.eye = glm::dvec3(0.2, 0.1, 1e-3);
    wall.nearPlane = 1e-4; // near must stay in front of the screen to be useful, not for math
    const Frustum f = wallFrustum(wall, CameraPose{});
    for (double v : {f.left, f.right, f.bottom, f.top}) {
        EXPECT_TRUE(std::isfinite(v));
    }
    checkStitching(wall, CameraPose{}, 6);
}

TEST(FrustumTest, OnePixelTiles) {
    WallConfig wall = planarWall();
    wall.columns = 16;
    wall.rows = 16;
    wall.tileWidth = 1;
    wall.tileHeight = 1;
    wall.overlapX = 0;
    wall.overlapY = 0;
    wall.planar.width = 1.6;
    wall = withSquarePixels(wall);
    checkStitching(wall, CameraPose{}, 7, 200);

    // Narrow tiles with the maximal overlap (tile size - 1).
    WallConfig narrow = planarWall();
    narrow.columns = 16;
    narrow.rows = 3;
    narrow.tileWidth = 3;
    narrow.tileHeight = 2;
    narrow.overlapX = 2;
    narrow.overlapY = 1;
    narrow.planar.width = 0.5;
    narrow = withSquarePixels(narrow);
    CameraPose cam;
    cam.yawDeg = 10.0;
    checkStitching(narrow, cam, 8, 200);
}

TEST(FrustumTest, LargeCoordinatesKeepPrecision) {
    const WallConfig wall = planarWall();
    CameraPose far;
    far.position = glm::dvec3(1e5, 2e5, -1e5);
    far.yawDeg = 37.0;
    far.pitchDeg = -12.0;
    far.rollDeg = 4.0;
    CameraPose origin = far;
    origin.position = glm::dvec3(0.0);

    checkStitching(wall, far, 9, 200);

    std::mt19937 rng(10);
    std::uniform_real_distribution<double> ux(0.0, wall.totalWidth());
    std::uniform_real_distribution<double> uy(0.0, wall.totalHeight());
    std::uniform_real_distribution<double> ud(-3.0, 1.2);
    for (int id = 0; id < wall.nodeCount(); ++id) {
        const PixelRect r = wall.tileRect(id);
        const Frustum ff = tileFrustum(wall, id, far);
        const Frustum fo = tileFrustum(wall, id, origin);
        // The frustum is a property of the rig, not of where the rig is: extents agree to
        // kPixelTol expressed at the near plane (absolute, as bottom/top of a tile at the
        // wall's centre line are close to 0 and a relative check there would be meaningless).
        const double perPixel = (fo.right - fo.left) / r.width;
        EXPECT_NEAR(ff.left, fo.left, kPixelTol * perPixel);
        EXPECT_NEAR(ff.right, fo.right, kPixelTol * perPixel);
        EXPECT_NEAR(ff.bottom, fo.bottom, kPixelTol * perPixel);
        EXPECT_NEAR(ff.top, fo.top, kPixelTol * perPixel);
        for (int i = 0; i < 100; ++i) {
            // Points near the camera: on the screen and up to 3 m behind / 1.2 m in front.
            const glm::dvec3 rig = screenPoint(wall, ux(rng), uy(rng)) + glm::dvec3(0, 0, ud(rng));
            const glm::dvec3 pf = rigToWorldPoint(wall, far, rig);
            const glm::dvec3 po = rigToWorldPoint(wall, origin, rig);
            Projected a = project(ff, r, pf);
            Projected b = project(fo, r, po);
            EXPECT_NEAR(a.pixel.x, b.pixel.x, kPixelTol);
            EXPECT_NEAR(a.pixel.y, b.pixel.y, kPixelTol);
            EXPECT_NEAR(a.ndc.z, b.ndc.z, kDepthTol);

            // The camera-relative path renderers use agrees with the plain view matrix.
            const glm::dvec3 viaRotation =
                glm::dvec3(ff.viewRotation * glm::dvec4(pf - ff.eyeWorld, 1.0));
            const glm::dvec3 viaView = glm::dvec3(ff.view * glm::dvec4(pf, 1.0));
            EXPECT_LE(glm::length(viaRotation - viaView), kRelTol * glm::length(viaRotation));
        }
    }
}

TEST(FrustumTest, ContractViolations) {
    const WallConfig wall = planarWall();
    const ScreenRect r = planarPixelRect(wall, wholeWall(wall));
    // Eye on the screen plane and behind it.
    EXPECT_THROW((void)offAxisFrustum(r, glm::dvec3(0.1, 0.2, 0.0), 0.05, 500.0),
                 ContractViolation);
    EXPECT_THROW((void)offAxisFrustum(r, glm::dvec3(0.0, 0.0, -1.0), 0.05, 500.0),
                 ContractViolation);
    // Degenerate rectangle and bad clip planes.
    ScreenRect flat{r.lowerLeft, r.lowerLeft, r.upperLeft};
    EXPECT_THROW((void)offAxisFrustum(flat, wall.eye, 0.05, 500.0), ContractViolation);
    EXPECT_THROW((void)offAxisFrustum(r, wall.eye, 0.0, 500.0), ContractViolation);
    EXPECT_THROW((void)offAxisFrustum(r, wall.eye, 1.0, 0.5), ContractViolation);
    // Bad tile id; the dome has no frustum yet.
    EXPECT_THROW((void)tileFrustum(wall, 6, CameraPose{}), ContractViolation);
    WallConfig dome = wall;
    dome.screenType = ScreenType::Dome;
    try {
        (void)wallFrustum(dome, CameraPose{});
        FAIL() << "dome frustum did not throw";
    } catch (const ContractViolation& e) {
        EXPECT_NE(std::string(e.what()).find("planar"), std::string::npos) << e.what();
    }
}

} // namespace
} // namespace speculum

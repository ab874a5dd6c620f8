// The warp pass drawn from a coarse mesh (warp_mesh = N) against the per-pixel table: the GPU
// draws what display::rasteriseWarpMesh computes, that differs from the table by no more than
// the table's curvature allows, and unknown entries at the coverage edge stay black.
#include "speculum/display/colour_correction.h"
#include "speculum/display/dome_projection.h"
#include "speculum/display/render_settings.h"
#include "speculum/display/warp_lut.h"
#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/node/renderer.h"
#include "gl_test.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

using namespace speculum;

namespace {

constexpr int kStep = 16;

class WarpMeshGLTest : public test::GlTest {
protected:
    void SetUp() override {
        GlTest::SetUp();
        if (HasFatalFailure()) {
            return;
        }
        mWall = planarWall().scaledDown(4);
        mWall.screenType = ScreenType::Dome;
        mWall.eye = glm::dvec3(0.0, 0.1, 0.0);
        auto dome = display::nominalDomeProjection(mWall, 4);
        ASSERT_TRUE(dome) << dome.error().message;
        mTable = dome->warp;
        mFrustum = display::rigFrustumToWorld(dome->rigFrustum, defaultScene().cameraAt(0.0));
    }
    std::unique_ptr<node::Renderer> renderer(int warpMesh) {
        display::RenderSettings s;
        s.warpMesh = warpMesh;
        auto r = node::Renderer::create(defaultScene(), s);
        EXPECT_TRUE(r.ok()) << r.error().message;
        return r ? std::move(r.value()) : nullptr;
    }
    ImageRGBA8 warped(node::Renderer& r, const display::WarpLut& table) {
        r.setWarp(table);
        auto stats = r.render(mFrustum, mWall.tileWidth, mWall.tileHeight);
        for (const auto& p : stats.passes) {
            if (p.name == "warp") {
                EXPECT_TRUE(p.ran) << p.note;
            }
        }
        return r.readback();
    }
    WallConfig mWall;
    display::WarpLut mTable;
    Frustum mFrustum;
};

bool known(const float* e) {
    return std::isfinite(e[0]) && std::isfinite(e[1]) && e[2] > 0.0f;
}

bool black(const std::uint8_t* p) {
    return p[0] == 0 && p[1] == 0 && p[2] == 0;
}

// Known table pixels dilated by `radius` pixels in x and y (a square window): where a mesh with
// that cell size may light a pixel.
std::vector<std::uint8_t> knownWithin(const display::WarpLut& t, int radius) {
    const int w = t.width, h = t.height;
    std::vector<std::uint8_t> row(static_cast<size_t>(w) * h), out(row.size());
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            bool any = false;
            for (int k = std::max(0, x - radius); k <= std::min(w - 1, x + radius) && !any; ++k) {
                any = known(t.at(k, y));
            }
            row[static_cast<size_t>(y) * w + x] = any;
        }
    }
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            bool any = false;
            for (int k = std::max(0, y - radius); k <= std::min(h - 1, y + radius) && !any; ++k) {
                any = row[static_cast<size_t>(k) * w + x];
            }
            out[static_cast<size_t>(y) * w + x] = any;
        }
    }
    return out;
}

} // namespace

TEST_F(WarpMeshGLTest, MeshZeroIsThePerPixelWarp) {
    auto byDefault = node::Renderer::create(defaultScene());
    ASSERT_TRUE(byDefault) << byDefault.error().message;
    auto zero = renderer(0);
    ASSERT_TRUE(zero);
    const ImageRGBA8 a = warped(*byDefault.value(), mTable);
    const ImageRGBA8 b = warped(*zero, mTable);
    EXPECT_TRUE(test::imagesMatch(b, a, {0, 0, 0.0}, "warp-mesh-0"));
}

TEST_F(WarpMeshGLTest, RendererRefusesAnUnknownMeshSpacing) {
    display::RenderSettings s;
    s.warpMesh = 12;
    auto r = node::Renderer::create(defaultScene(), s);
    ASSERT_FALSE(r);
    EXPECT_NE(r.error().message.find("warp mesh spacing 12"), std::string::npos)
        << r.error().message;
}

// The mesh's error against the table, bounded by the table's curvature: linear interpolation
// over a triangle whose vertices are within h of the point errs by
// (1/2) sum_i lambda_i d_i^T H d_i <= (h^2 / 2) (|f_xx| + 2 |f_xy| + |f_yy|), H the Hessian of
// the table (tile px per projector px^2, from second differences) at its largest. On the GPU
// the mesh gives what the CPU rasterisation of it gives, to float interpolation.
TEST_F(WarpMeshGLTest, Mesh16OnTheDomeDiffersFromPerPixelWithinTheCurvatureBound) {
    const display::WarpMesh mesh = display::warpMesh(mTable, kStep);
    const display::WarpLut meshed = display::rasteriseWarpMesh(mesh, mTable.width, mTable.height);
    const double scale[2] = {double(mWall.tileWidth), double(mWall.tileHeight)};
    double curvature = 0.0;
    for (int y = 1; y + 1 < mTable.height; ++y) {
        for (int x = 1; x + 1 < mTable.width; ++x) {
            bool all = true;
            for (int dy = -1; dy <= 1; ++dy) {
                for (int dx = -1; dx <= 1; ++dx) {
                    all = all && known(mTable.at(x + dx, y + dy));
                }
            }
            if (!all) {
                continue;
            }
            for (int c = 0; c < 2; ++c) {
                auto f = [&](int dx, int dy) { return scale[c] * mTable.at(x + dx, y + dy)[c]; };
                const double fxx = f(1, 0) - 2.0 * f(0, 0) + f(-1, 0);
                const double fyy = f(0, 1) - 2.0 * f(0, 0) + f(0, -1);
                const double fxy = (f(1, 1) - f(1, -1) - f(-1, 1) + f(-1, -1)) / 4.0;
                curvature =
                    std::max(curvature, std::abs(fxx) + 2.0 * std::abs(fxy) + std::abs(fyy));
            }
        }
    }
    const double bound = kStep * kStep / 2.0 * curvature;
    // Compared where the whole cell is known: next to unknown vertices the mesh fades (the
    // coverage-edge test below), which is a difference of confidence, not of position.
    double maxError = 0.0;
    long compared = 0;
    for (int y = 0; y < mTable.height; ++y) {
        for (int x = 0; x < mTable.width; ++x) {
            const float* t = mTable.at(x, y);
            const float* m = meshed.at(x, y);
            if (!known(t) || !known(m) || m[2] < t[2] - 1e-6f) {
                continue;
            }
            ++compared;
            maxError = std::max(maxError, std::hypot((double(m[0]) - t[0]) * scale[0],
                                                     (double(m[1]) - t[1]) * scale[1]));
        }
    }
    EXPECT_GT(compared, mTable.width * mTable.height / 4);
    EXPECT_GT(curvature, 0.0) << "a dome warp is curved";
    // 1e-3 tile px: float rounding of the entries.
    EXPECT_LE(maxError, bound + 1e-3) << "curvature " << curvature << " tile px / px^2";
    EXPECT_GT(maxError, 0.0);

    auto perPixel = renderer(0);
    auto mesh16 = renderer(kStep);
    ASSERT_TRUE(perPixel && mesh16);
    const ImageRGBA8 expected = warped(*perPixel, meshed);
    const ImageRGBA8 actual = warped(*mesh16, mTable);
    ASSERT_EQ(perPixel->readbackTile().pixels, mesh16->readbackTile().pixels)
        << "both renderers rendered the same tile";
    // 2 DN: the GPU interpolates the vertices' entries in float against the CPU's double (a
    // few 1e-5 tile px), which moves a bilinear tile fetch across an edge by up to ~1 DN, plus
    // the sRGB round trip's rounding; 0.5 % of the pixels may exceed it where a fetch sits on
    // a hard edge of the scene.
    const long allowed = static_cast<long>(expected.width) * expected.height / 200;
    EXPECT_TRUE(test::imagesMatch(actual, expected, {2, allowed, 0.1}, "warp-mesh-16-vs-cpu"));
    // And against the per-pixel table itself, where the whole cell is known (the rim's fade is
    // the coverage-edge test's): the position error above (at most `bound` tile px) seen
    // through this scene's content; a sub-pixel shift moves a pixel by a fraction of its
    // neighbour's step, so the mean stays well under a DN (0.07 measured) while edges reach
    // several.
    const ImageRGBA8 full = warped(*perPixel, mTable);
    double sum = 0.0;
    long n = 0;
    int maxDn = 0;
    for (int y = 0; y < full.height; ++y) {
        for (int x = 0; x < full.width; ++x) {
            const float* t = mTable.at(x, y);
            const float* m = meshed.at(x, y);
            if (!known(t) || !known(m) || m[2] < t[2] - 1e-6f) {
                continue;
            }
            for (int c = 0; c < 3; ++c) {
                const int d = std::abs(int(actual.at(x, y)[c]) - int(full.at(x, y)[c]));
                sum += d;
                maxDn = std::max(maxDn, d);
            }
            ++n;
        }
    }
    const double meanDn = sum / (3.0 * static_cast<double>(std::max(1L, n)));
    std::printf("mesh %d vs per pixel: max %.4f tile px (bound %.4f), %.3f DN mean, %d DN max "
                "over %ld pixels\n",
                kStep, maxError, bound, meanDn, maxDn, n);
    EXPECT_LE(meanDn, 0.5);
}

// Unknown entries (NaN coordinates, confidence 0) beyond a circle through the table, on top of
// the dome's own off-screen pixels: no vertex of the mesh is NaN, no pixel the mesh lights
// lies more than one mesh cell (kStep px in x and y) from a known table pixel, and on the GPU
// every pixel beyond that is black.
TEST_F(WarpMeshGLTest, WarpTableWithNaNCellsAtCoverageEdge) {
    display::WarpLut table = mTable;
    const double cx = 0.45 * table.width, cy = 0.55 * table.height, r = 0.42 * table.width;
    long unknown = 0;
    for (int y = 0; y < table.height; ++y) {
        for (int x = 0; x < table.width; ++x) {
            float* e = table.at(x, y);
            if (std::hypot(x + 0.5 - cx, y + 0.5 - cy) > r) {
                e[0] = e[1] = std::nanf("");
                e[2] = 0.0f;
            }
            unknown += !known(e);
        }
    }
    ASSERT_GT(unknown, table.width * table.height / 5);
    const display::WarpMesh mesh = display::warpMesh(table, kStep);
    for (float v : mesh.entries) {
        ASSERT_TRUE(std::isfinite(v)) << "a mesh vertex is not finite";
    }
    const display::WarpLut meshed = display::rasteriseWarpMesh(mesh, table.width, table.height);
    const std::vector<std::uint8_t> near = knownWithin(table, kStep);
    long litOutside = 0, lit = 0;
    for (int y = 0; y < table.height; ++y) {
        for (int x = 0; x < table.width; ++x) {
            const float* m = meshed.at(x, y);
            if (m[2] > 0.0f) {
                ASSERT_TRUE(std::isfinite(m[0]) && std::isfinite(m[1])) << x << "," << y;
                ++lit;
                litOutside += !near[static_cast<size_t>(y) * table.width + x];
            }
        }
    }
    EXPECT_GT(lit, 0);
    EXPECT_EQ(litOutside, 0);

    auto mesh16 = renderer(kStep);
    ASSERT_TRUE(mesh16);
    const ImageRGBA8 out = warped(*mesh16, table);
    (void)writeImage(out, test::outputDir("WarpMeshGLTest") / "nan-edge-mesh16.png");
    long nonBlackFar = 0, nonBlackInside = 0;
    for (int y = 0; y < out.height; ++y) {
        for (int x = 0; x < out.width; ++x) {
            const bool b = black(out.at(x, y));
            if (!near[static_cast<size_t>(y) * out.width + x]) {
                nonBlackFar += !b;
            } else if (known(table.at(x, y))) {
                nonBlackInside += !b;
            }
        }
    }
    EXPECT_EQ(nonBlackFar, 0) << "lit pixels beyond one mesh cell of the known region";
    EXPECT_GT(nonBlackInside, 0) << "the known region is drawn";
}

// The colour correction runs in the mesh's pass too (warp.frag's COLOUR + MESH variant), its
// maps still per pixel: a left-to-right alpha ramp through mesh 16 gives what it gives through
// the per-pixel pass of the mesh's CPU rasterisation.
TEST_F(WarpMeshGLTest, ColourCorrectionRunsInTheMeshPass) {
    display::ColourCorrection ramp{mWall.tileWidth, mWall.tileHeight};
    ramp.alpha.resize(static_cast<size_t>(mWall.tileWidth) * mWall.tileHeight);
    for (int y = 0; y < mWall.tileHeight; ++y) {
        for (int x = 0; x < mWall.tileWidth; ++x) {
            ramp.alpha[static_cast<size_t>(y) * mWall.tileWidth + x] =
                static_cast<float>(x + 1) / static_cast<float>(mWall.tileWidth);
        }
    }
    auto perPixel = renderer(0);
    auto mesh16 = renderer(kStep);
    ASSERT_TRUE(perPixel && mesh16);
    ASSERT_TRUE(perPixel->setColourCorrection(ramp));
    ASSERT_TRUE(mesh16->setColourCorrection(ramp));
    ASSERT_TRUE(mesh16->colourActive());
    const display::WarpLut meshed =
        display::rasteriseWarpMesh(display::warpMesh(mTable, kStep), mTable.width, mTable.height);
    const ImageRGBA8 expected = warped(*perPixel, meshed);
    const ImageRGBA8 actual = warped(*mesh16, mTable);
    // As in the test above (2 DN, 0.5 % of the pixels), the dither adding up to 1 DN more.
    const long allowed = static_cast<long>(expected.width) * expected.height / 200;
    EXPECT_TRUE(test::imagesMatch(actual, expected, {3, allowed, 0.1}, "warp-mesh-16-colour"));
    // The ramp darkens the left: the left quarter's lit pixels are dimmer than the right's.
    double left = 0.0, right = 0.0;
    for (int y = 0; y < actual.height; ++y) {
        for (int x = 0; x < actual.width / 4; ++x) {
            left += actual.at(x, y)[1];
            right += actual.at(actual.width - 1 - x, y)[1];
        }
    }
    EXPECT_LT(left, 0.5 * right);
}

#include "speculum/calibration/wall_sim.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>
#include <vector>

using namespace speculum;
using namespace speculum::calibration;
using namespace speculum::display;

namespace {

const std::string kCamera = "[camera]\nwidth = 256\nheight = 256\nfov_deg = 150\n";

SimRig rigFrom(const std::string& text) {
    Expected<SimRig> rig = parseRig(text, "test", test::domeWall());
    EXPECT_TRUE(rig.ok()) << (rig.ok() ? "" : rig.error().message);
    return std::move(rig).value();
}

GreyImage filled(const ProjectorModel& p, float value) {
    const Intrinsics& in = p.intrinsics();
    return GreyImage{in.width, in.height,
                     std::vector<float>(static_cast<size_t>(in.width * in.height), value)};
}

std::vector<GreyImage> allFilled(const SimRig& rig, float value) {
    std::vector<GreyImage> images;
    for (const ProjectorModel& p : rig.trueProjectors) {
        images.push_back(filled(p, value));
    }
    return images;
}

double sampleCamera(const GreyImage& img, const glm::dvec2& p) {
    const int x0 = static_cast<int>(std::floor(p.x));
    const int y0 = static_cast<int>(std::floor(p.y));
    const double tx = p.x - x0;
    const double ty = p.y - y0;
    return (1 - ty) * ((1 - tx) * img.at(x0, y0) + tx * img.at(x0 + 1, y0)) +
           ty * ((1 - tx) * img.at(x0, y0 + 1) + tx * img.at(x0 + 1, y0 + 1));
}

double maxNeighbourDifference(const GreyImage& img) {
    double best = 0.0;
    for (int y = 0; y + 1 < img.height; ++y) {
        for (int x = 0; x + 1 < img.width; ++x) {
            const double here = img.at(x, y);
            best = std::max(
                {best, std::abs(here - img.at(x + 1, y)), std::abs(here - img.at(x, y + 1))});
        }
    }
    return best;
}

double angleBetween(const glm::dvec3& a, const glm::dvec3& b) {
    // atan2 stays accurate for the small angles measured here, unlike acos of a dot product.
    return std::atan2(glm::length(glm::cross(a, b)), glm::dot(a, b));
}

} // namespace

TEST(WallSimTest, DeployConfigParsesWithAllEffects) {
    Expected<SimRig> rig =
        loadRig(SPECULUM_SOURCE_DIR "/deploy/config/sim-rig.toml", test::domeWall());
    ASSERT_TRUE(rig.ok()) << rig.error().message;
    EXPECT_EQ(rig->effects.enabled(),
              (std::vector<std::string>{"pose_error", "lens_distortion", "interreflection",
                                        "vignetting", "defocus", "camera_noise", "exposure"}));
    EXPECT_EQ(rig->camera.intrinsics().width, 1024);
    EXPECT_EQ(rig->trueProjectors.size(), 6u);
    EXPECT_EQ(rig->nominalProjectors.size(), 6u);
    EXPECT_EQ(rig->seed, 1u);
}

TEST(WallSimTest, RigErrorsNameTheKey) {
    const std::vector<std::pair<std::string, std::string>> cases = {
        {"[rig]\nsed = 1\n", "unknown key 'rig.sed'"},
        {"[rig]\nseed = 1.5\n", "rig.seed must be an integer"},
        {"[rig]\nseed = -1\n", "rig.seed"},
        {"[camera]\nwidth = 0\n", "camera.width"},
        {"[camera]\nfov_deg = 190\n", "camera.fov_deg"},
        {"[lens]\n", "unknown key 'lens'"},
        {"[effects.blur]\nsigma_px = 1\n", "unknown key 'effects.blur'"},
        {"[effects.defocus]\nsigma = 1\n", "unknown key 'effects.defocus.sigma'"},
        {"[effects.defocus]\nsigma_px = -1\n", "effects.defocus.sigma_px = -1"},
        {"[effects.defocus]\nsigma_px = \"big\"\n", "effects.defocus.sigma_px must be a number"},
        {"[effects.pose_error]\nrotation_deg = 1\n", "effects.pose_error.translation_m is missing"},
        {"[effects.vignetting]\nstrength = 2\n", "effects.vignetting.strength"},
        {"[effects.camera_noise]\nsigma_dn = nan\n", "effects.camera_noise.sigma_dn = nan"},
        {"[effects.exposure]\ngain = 0\n", "effects.exposure.gain"},
        {"[effects.interreflection]\nfactor = 1\n", "effects.interreflection.factor"},
        {"[effects.lens_distortion]\nk1 = -1\nk2 = 0\n", "effects.lens_distortion.k1"},
        {"effects = 3\n", "effects must be a table"},
        {"[rig\n", "TOML syntax error"},
    };
    for (const auto& [text, expected] : cases) {
        Expected<SimRig> rig = parseRig(text, "case.toml", test::domeWall());
        ASSERT_FALSE(rig.ok()) << text;
        EXPECT_NE(rig.error().message.find("SimRig::parse (case.toml): "), std::string::npos)
            << rig.error().message;
        EXPECT_NE(rig.error().message.find(expected), std::string::npos)
            << "for\n"
            << text << "got: " << rig.error().message;
    }
    // A planar wall has no integrating-sphere bounce.
    Expected<SimRig> planar = parseRig("[effects.interreflection]\nfactor = 0.05\n", "case.toml",
                                       planarWall().scaledDown(8));
    ASSERT_FALSE(planar.ok());
    EXPECT_NE(planar.error().message.find("screen.type"), std::string::npos);
    Expected<SimRig> missing = loadRig("/nonexistent/rig.toml", test::domeWall());
    ASSERT_FALSE(missing.ok());
    EXPECT_NE(missing.error().message.find("SimRig::load"), std::string::npos);
}

TEST(WallSimTest, AbsentEffectsAreOff) {
    const SimRig rig = rigFrom(kCamera);
    EXPECT_TRUE(rig.effects.enabled().empty());
    for (size_t j = 0; j < rig.trueProjectors.size(); ++j) {
        EXPECT_EQ(rig.trueProjectors[j].pose().rotation, rig.nominalProjectors[j].pose().rotation);
        EXPECT_EQ(rig.trueProjectors[j].pose().position, rig.nominalProjectors[j].pose().position);
        EXPECT_EQ(rig.trueProjectors[j].distortion().k1, 0.0);
    }
    const SimMapping mapping = buildSimMapping(rig);
    EXPECT_TRUE(mapping.vignetting.empty());
    EXPECT_TRUE(mapping.projectorPixelArea.empty());

    const SimRig blurred = rigFrom(kCamera + "[effects.defocus]\nsigma_px = 2\n");
    EXPECT_EQ(blurred.effects.enabled(), std::vector<std::string>{"defocus"});
}

TEST(WallSimTest, DefocusOffKeepsCheckerboardEdgesSharp) {
    const SimRig sharp = rigFrom(kCamera + "[effects.exposure]\ngain = 0.9\n");
    const SimRig blurred =
        rigFrom(kCamera + "[effects.exposure]\ngain = 0.9\n[effects.defocus]\nsigma_px = 2\n");
    std::vector<GreyImage> images = allFilled(sharp, 0.0f);
    for (GreyImage& img : images) {
        for (int y = 0; y < img.height; ++y) {
            for (int x = 0; x < img.width; ++x) {
                img.pixels[static_cast<size_t>(y * img.width + x)] =
                    ((x / 8 + y / 8) % 2) ? 255.0f : 0.0f;
            }
        }
    }
    const double sharpEdge = maxNeighbourDifference(renderCameraView(sharp, images));
    const double blurredEdge = maxNeighbourDifference(renderCameraView(blurred, images));
    EXPECT_GT(sharpEdge, 100.0);
    // A sigma-2 blur of a ~10 camera px period checkerboard leaves well under half its steps.
    EXPECT_LT(blurredEdge, 0.5 * sharpEdge);
}

TEST(WallSimTest, DeterministicForASeedAndDifferentForAnother) {
    const std::string effects = "[effects.pose_error]\nrotation_deg = 0.5\ntranslation_m = 0.01\n"
                                "[effects.camera_noise]\nsigma_dn = 2\n"
                                "[effects.exposure]\ngain = 0.8\n";
    const SimRig a = rigFrom("[rig]\nseed = 7\n" + kCamera + effects);
    const SimRig b = rigFrom("[rig]\nseed = 7\n" + kCamera + effects);
    const SimRig c = rigFrom("[rig]\nseed = 8\n" + kCamera + effects);
    const std::vector<GreyImage> images = allFilled(a, 128.0f);
    const SimMapping mapping = buildSimMapping(a);
    const GreyImage first = renderCameraView(a, mapping, images, 3);
    EXPECT_EQ(first.pixels, renderCameraView(b, images, 3).pixels);
    EXPECT_NE(first.pixels, renderCameraView(c, images, 3).pixels);
    EXPECT_NE(first.pixels, renderCameraView(a, mapping, images, 4).pixels); // new noise
    EXPECT_NE(a.trueProjectors[0].pose().position, c.trueProjectors[0].pose().position);
}

TEST(WallSimTest, WhiteLightsTheDomeAndOverlapsAdd) {
    const SimRig rig = rigFrom(kCamera);
    std::vector<GreyImage> images = allFilled(rig, 0.0f);
    images[0] = filled(rig.trueProjectors[0], 255.0f);
    images[1] = filled(rig.trueProjectors[1], 255.0f);
    const SimMapping mapping = buildSimMapping(rig);
    const GreyImage img = renderCameraView(rig, mapping, images);

    // Interior: one pixel in from the border, so bilinear sampling sees no black outside.
    auto interior = [&rig](const SimMapping::Tap& t) {
        const Intrinsics& in = rig.trueProjectors[static_cast<size_t>(t.projector)].intrinsics();
        return t.pixel.x >= 1.0 && t.pixel.y >= 1.0 && t.pixel.x <= in.width - 2.0 &&
               t.pixel.y <= in.height - 2.0;
    };
    int single = 0;
    int both = 0;
    int lit = 0;
    for (size_t i = 0; i < img.pixels.size(); ++i) {
        lit += img.pixels[i] > 0.0f ? 1 : 0;
        bool in0 = false;
        bool in1 = false;
        int count = 0;
        for (std::uint32_t t = mapping.tapStart[i]; t < mapping.tapStart[i + 1]; ++t) {
            const SimMapping::Tap& tap = mapping.taps[t];
            ++count;
            in0 |= tap.projector == 0 && interior(tap);
            in1 |= tap.projector == 1 && interior(tap);
        }
        // Effects off: exact linear sums, float rounding only.
        if (in0 && in1 && count == 2) {
            ++both;
            EXPECT_NEAR(img.pixels[i], 510.0, 1e-3);
        } else if (in0 && count == 1) {
            ++single;
            EXPECT_NEAR(img.pixels[i], 255.0, 1e-3);
        }
    }
    EXPECT_GT(single, 1000);
    EXPECT_GT(both, 50);
    EXPECT_LT(lit, static_cast<int>(img.pixels.size()) / 2); // only two of six projectors
}

TEST(WallSimTest, ProjectorPixelRoundTripsThroughTheCamera) {
    // Geometric effects on (they do not change radiometry): the render must use the true models.
    const SimRig rig =
        rigFrom(kCamera + "[effects.pose_error]\nrotation_deg = 1\ntranslation_m = 0.02\n"
                          "[effects.lens_distortion]\nk1 = -0.1\nk2 = 0.02\n");
    std::vector<GreyImage> images = allFilled(rig, 0.0f);
    for (GreyImage& img : images) {
        for (int y = 0; y < img.height; ++y) {
            for (int x = 0; x < img.width; ++x) {
                img.pixels[static_cast<size_t>(y * img.width + x)] =
                    static_cast<float>(30.0 + 1.2 * x + 0.9 * y);
            }
        }
    }
    const SimMapping mapping = buildSimMapping(rig);
    const GreyImage view = renderCameraView(rig, mapping, images);
    // The nominal footprints overlap widely (near the zenith the top row's cells converge), so
    // only points that one projector alone lights around the sampled camera position count.
    auto onlyLitBy = [&rig](int j, const glm::dvec2& cam) {
        for (int k = 0; k < static_cast<int>(rig.trueProjectors.size()); ++k) {
            for (const glm::dvec2 c :
                 {glm::floor(cam), glm::floor(cam) + glm::dvec2(1, 0),
                  glm::floor(cam) + glm::dvec2(0, 1), glm::floor(cam) + glm::dvec2(1, 1)}) {
                if (trueProjectorPixelOfCameraPixel(rig, k, c).has_value() != (k == j)) {
                    return false;
                }
            }
        }
        return true;
    };
    int checked = 0;
    for (int j = 0; j < static_cast<int>(rig.trueProjectors.size()); ++j) {
        const Intrinsics& in = rig.trueProjectors[static_cast<size_t>(j)].intrinsics();
        for (int gy = 1; gy < 8; ++gy) {
            for (int gx = 1; gx < 8; ++gx) {
                const glm::ivec2 px(in.width * gx / 8, in.height * gy / 8);
                auto point = domePointOfProjectorPixel(rig, j, glm::dvec2(px), true);
                if (!point) {
                    continue; // below the rim
                }
                auto cam = rig.camera.project(*point);
                if (!cam || cam->x < 0.0 || cam->y < 0.0 || cam->x >= 255.0 || cam->y >= 255.0 ||
                    !onlyLitBy(j, *cam)) {
                    continue;
                }
                const double expected = images[static_cast<size_t>(j)].at(px.x, px.y);
                EXPECT_NEAR(sampleCamera(view, *cam), expected, 0.5)
                    << "projector " << j << " pixel " << px.x << "," << px.y;
                // The ground-truth accessor inverts the same path.
                auto back = trueProjectorPixelOfCameraPixel(rig, j, *cam);
                ASSERT_TRUE(back.has_value());
                EXPECT_NEAR(back->x, px.x, 1e-6);
                EXPECT_NEAR(back->y, px.y, 1e-6);
                ++checked;
            }
        }
    }
    EXPECT_GT(checked, 20);
    std::printf("round trip: %d projector pixels checked\n", checked);
}

TEST(WallSimTest, PoseErrorMovesTheFootprintByTheExpectedAngle) {
    const double sigmaDeg = 1.0;
    double sumSquares = 0.0;
    int samples = 0;
    for (int seed = 1; seed <= 20; ++seed) {
        const SimRig rig = rigFrom("[rig]\nseed = " + std::to_string(seed) + "\n" + kCamera +
                                   "[effects.pose_error]\nrotation_deg = 1\ntranslation_m = 0\n");
        for (int j = 0; j < static_cast<int>(rig.trueProjectors.size()); ++j) {
            const ProjectorModel& t = rig.trueProjectors[static_cast<size_t>(j)];
            const ProjectorModel& n = rig.nominalProjectors[static_cast<size_t>(j)];
            const glm::dvec2 centre(t.intrinsics().cx, t.intrinsics().cy);
            auto pt = domePointOfProjectorPixel(rig, j, centre, true);
            auto pn = domePointOfProjectorPixel(rig, j, centre, false);
            ASSERT_TRUE(pt && pn);
            const glm::dvec3 eye = n.pose().position;
            const double moved = angleBetween(*pt - eye, *pn - eye);
            // The centre pixel is on the axis: its footprint turns exactly with the axis.
            const double axisTurn = angleBetween(glm::transpose(t.pose().rotation)[2],
                                                 glm::transpose(n.pose().rotation)[2]);
            EXPECT_NEAR(moved, axisTurn, 1e-9);
            sumSquares += moved * moved;
            ++samples;
        }
    }
    // Pitch and yaw each have sigma 1 deg, so the axis turns by sigma * sqrt(2) RMS; 120
    // samples estimate that RMS to ~5% (1 sigma), so 20% is a > 4 sigma margin.
    const double rmsDeg = std::sqrt(sumSquares / samples) * 180.0 / std::numbers::pi;
    EXPECT_NEAR(rmsDeg, sigmaDeg * std::sqrt(2.0), 0.2 * sigmaDeg * std::sqrt(2.0));
}

TEST(WallSimTest, PhotometricEffectsActAsDocumented) {
    const SimRig plain = rigFrom(kCamera);
    const std::vector<GreyImage> white = allFilled(plain, 255.0f);
    const SimMapping plainMapping = buildSimMapping(plain);
    const GreyImage base = renderCameraView(plain, plainMapping, white);

    // Saturation and 8-bit quantisation.
    const GreyImage bright =
        renderCameraView(rigFrom(kCamera + "[effects.exposure]\ngain = 2\n"), white);
    for (size_t i = 0; i < bright.pixels.size(); ++i) {
        EXPECT_LE(bright.pixels[i], 255.0f);
        EXPECT_EQ(bright.pixels[i], std::round(bright.pixels[i]));
        if (base.pixels[i] >= 200.0f) {
            EXPECT_EQ(bright.pixels[i], 255.0f);
        }
    }

    // Vignetting darkens away from the axis, never brightens.
    const GreyImage vignetted =
        renderCameraView(rigFrom(kCamera + "[effects.vignetting]\nstrength = 0.5\n"), white);
    const size_t centre = 128 * 256 + 128;
    // Half a pixel off the axis: cos^4 differs from 1 by ~1e-4 there.
    EXPECT_NEAR(vignetted.pixels[centre], base.pixels[centre], 1e-3 * base.pixels[centre]);
    int darkened = 0;
    for (size_t i = 0; i < base.pixels.size(); ++i) {
        EXPECT_LE(vignetted.pixels[i], base.pixels[i] + 1e-3f);
        darkened += vignetted.pixels[i] < 0.8f * base.pixels[i] ? 1 : 0;
    }
    EXPECT_GT(darkened, 1000); // the wide field's outer part

    // Interreflection: a screen pixel no projector reaches (behind the zenith, at the camera's
    // top edge) gets factor * flux / hemisphere area. At full white the flux is the summed
    // footprint area, estimated independently here by sampling the hemisphere uniformly.
    const int n = 40000;
    double covered = 0.0;
    for (int i = 0; i < n; ++i) {
        // Uniform in area on the hemisphere: height uniform in [0, 1], golden-angle azimuth.
        const double h = (i + 0.5) / n;
        const double phi = i * std::numbers::pi * (3.0 - std::sqrt(5.0));
        const double r = std::sqrt(1.0 - h * h);
        const glm::dvec3 p =
            plain.dome.center +
            plain.dome.radius * (r * std::cos(phi) * plain.dome.right() +
                                 r * std::sin(phi) * plain.dome.forward + h * plain.dome.zenith);
        for (const ProjectorModel& proj : plain.trueProjectors) {
            auto px = proj.project(p);
            covered += (px && proj.contains(*px)) ? 1.0 : 0.0;
        }
    }
    const double expectedBounce = 0.1 * 255.0 * covered / n;
    std::printf("summed footprints: %.3f hemispheres, bounce %.2f DN\n", covered / n,
                expectedBounce);
    const SimRig bounce = rigFrom(kCamera + "[effects.interreflection]\nfactor = 0.1\n");
    const GreyImage bounced = renderCameraView(bounce, white);
    int unlitScreen = 0;
    for (size_t i = 0; i < base.pixels.size(); ++i) {
        if (!std::isnan(plainMapping.domePoints[i].x) &&
            plainMapping.tapStart[i] == plainMapping.tapStart[i + 1]) {
            ++unlitScreen;
            // 1%: pixel-quad areas vs sampling with 40000 points along the footprint edges.
            EXPECT_NEAR(bounced.pixels[i], expectedBounce, 0.01 * expectedBounce);
        }
    }
    EXPECT_GT(unlitScreen, 100);
}

TEST(WallSimTest, PlanarRigNominalProjectorsThrowExactlyTheirTiles) {
    const WallConfig wall = planarWall().scaledDown(8);
    auto rig = parseRig("[camera]\nwidth = 256\nheight = 256\nfov_deg = 64\n", "planar.toml", wall);
    ASSERT_TRUE(rig.ok()) << rig.error().message;
    ASSERT_TRUE(rig->planar.has_value());
    for (int id = 0; id < wall.nodeCount(); ++id) {
        const PixelRect r = wall.tileRect(id);
        // The image's outer corners land on the tile rectangle's corners (wall px).
        const double w = wall.tileWidth, h = wall.tileHeight;
        const std::pair<glm::dvec2, glm::dvec2> corners[] = {
            {{-0.5, -0.5}, {r.x, r.y}},
            {{w - 0.5, -0.5}, {r.x + r.width, r.y}},
            {{-0.5, h - 0.5}, {r.x, r.y + r.height}},
            {{w - 0.5, h - 0.5}, {r.x + r.width, r.y + r.height}}};
        for (const auto& [pixel, expected] : corners) {
            auto p = domePointOfProjectorPixel(rig.value(), id, pixel, false);
            ASSERT_TRUE(p.has_value()) << "tile " << id;
            const glm::dvec2 got = planarWallPixel(wall, *p);
            EXPECT_NEAR(got.x, expected.x, 1e-9) << "tile " << id;
            EXPECT_NEAR(got.y, expected.y, 1e-9) << "tile " << id;
        }
    }
    // Camera pixel -> screen -> projector pixel -> screen again lands on the same point.
    const ProjectorModel& cam = rig->camera;
    int hits = 0;
    for (int v = 0; v < 256; v += 16) {
        for (int u = 0; u < 256; u += 16) {
            auto px = trueProjectorPixelOfCameraPixel(rig.value(), 4, glm::dvec2(u, v));
            if (!px) {
                continue;
            }
            auto p = domePointOfProjectorPixel(rig.value(), 4, *px, true);
            ASSERT_TRUE(p.has_value());
            auto back = cam.project(*p);
            ASSERT_TRUE(back.has_value());
            EXPECT_LT(glm::length(*back - glm::dvec2(u, v)), 1e-6);
            ++hits;
        }
    }
    EXPECT_GT(hits, 10);
    // Interreflection is the dome's integrating-sphere bounce.
    EXPECT_FALSE(parseRig("[effects.interreflection]\nfactor = 0.1\n", "p.toml", wall).ok());
}

// Camera-based dome calibration, last step: correspondences -> fitted projector model +
// residual -> warp table, checked against the table of the projector that made the data.
#include "speculum/calibration/dome_fit.h"
#include "speculum/display/dome_projection.h"
#include "test_walls.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>

using namespace speculum;
using namespace speculum::calibration;
using namespace speculum::display;

namespace {

glm::dmat3 axisRotation(const glm::dvec3& axis, double angle) {
    const glm::dvec3 k = glm::normalize(axis);
    glm::dmat3 r;
    for (int i = 0; i < 3; ++i) {
        glm::dvec3 e(0.0);
        e[i] = 1.0;
        r[i] = e * std::cos(angle) + glm::cross(k, e) * std::sin(angle) +
               k * glm::dot(k, e) * (1.0 - std::cos(angle));
    }
    return r;
}

// The projector as mounted: the nominal one a little off in every way the model can express.
ProjectorModel trueProjector(const ProjectorModel& nominal) {
    Pose pose = nominal.pose();
    pose.rotation =
        axisRotation(glm::dvec3(1.0, 2.0, 3.0), 0.5 * std::numbers::pi / 180.0) * pose.rotation;
    pose.position += 0.005 * glm::normalize(glm::dvec3(1.0, -1.0, 1.0));
    Intrinsics in = nominal.intrinsics();
    in.fx *= 1.01;
    in.fy *= 1.01;
    Distortion d = nominal.distortion();
    d.k1 = -0.05;
    return ProjectorModel(in, d, pose);
}

// What a perfect structured-light decode would give: every 3rd projector pixel on the dome.
std::vector<DomeCorrespondence> correspondencesOf(const ProjectorModel& projector,
                                                  const DomeModel& dome) {
    std::vector<DomeCorrespondence> out;
    for (int y = 0; y < projector.intrinsics().height; y += 3) {
        for (int x = 0; x < projector.intrinsics().width; x += 3) {
            auto ray = projector.pixelRay(glm::dvec2(x, y));
            if (!ray) {
                continue;
            }
            if (auto p = dome.intersectScreen(ray->origin, ray->direction)) {
                out.push_back(DomeCorrespondence{glm::dvec2(x, y), *p, 1.0});
            }
        }
    }
    return out;
}

struct WarpError {
    double rmsPx = 0.0;
    double maxPx = 0.0;
    long pixels = 0;
};

// Direct table comparison: uv difference in tile pixels where both tables are confident.
WarpError tableDifference(const WallConfig& wall, const WarpLut& a, const WarpLut& b) {
    WarpError e;
    double sum = 0.0;
    for (int y = 0; y < a.height; ++y) {
        for (int x = 0; x < a.width; ++x) {
            const float* ta = a.at(x, y);
            const float* tb = b.at(x, y);
            if (ta[2] <= 0.0f || tb[2] <= 0.0f) {
                continue;
            }
            const double du = (double(ta[0]) - tb[0]) * wall.tileWidth;
            const double dv = (double(ta[1]) - tb[1]) * wall.tileHeight;
            const double d2 = du * du + dv * dv;
            sum += d2;
            e.maxPx = std::max(e.maxPx, std::sqrt(d2));
            ++e.pixels;
        }
    }
    e.rmsPx = e.pixels > 0 ? std::sqrt(sum / e.pixels) : 0.0;
    return e;
}

// Frustum-independent: each confident entry back through its frustum and the eye onto the
// dome, then into the true projector; the distance to the pixel it belongs to is how far off
// the projected image lands, in projector pixels.
WarpError landingError(const WallConfig& wall, const DomeFit& fit, const ProjectorModel& truth) {
    const DomeModel dome = makeDomeModel(wall);
    const glm::dmat4 rigFromClip = glm::inverse(fit.rigFrustum.projection * fit.rigFrustum.view);
    WarpError e;
    double sum = 0.0;
    for (int y = 0; y < fit.warp.height; ++y) {
        for (int x = 0; x < fit.warp.width; ++x) {
            const float* t = fit.warp.at(x, y);
            if (t[2] <= 0.0f) {
                continue;
            }
            glm::dvec4 far = rigFromClip * glm::dvec4(2.0 * t[0] - 1.0, 1.0 - 2.0 * t[1], 1.0, 1.0);
            auto p = dome.intersectScreen(wall.eye, glm::dvec3(far) / far.w - wall.eye);
            if (!p) {
                continue;
            }
            auto px = truth.project(*p);
            if (!px) {
                continue;
            }
            const double d = glm::length(*px - glm::dvec2(x, y));
            sum += d * d;
            e.maxPx = std::max(e.maxPx, d);
            ++e.pixels;
        }
    }
    e.rmsPx = e.pixels > 0 ? std::sqrt(sum / e.pixels) : 0.0;
    return e;
}

} // namespace

TEST(DomeFitTest, NoiseFreeCorrespondencesReproduceTheTrueWarp) {
    const WallConfig wall = test::domeWall();
    const DomeModel dome = makeDomeModel(wall);
    for (int id : {1, 4}) { // a top and a bottom tile (the bottom one loses pixels at the rim)
        const ProjectorModel nominal = nominalDomeProjector(wall, dome, id);
        const ProjectorModel truth = trueProjector(nominal);
        const auto data = correspondencesOf(truth, dome);
        ASSERT_GT(data.size(), 500u);
        // The nominal model is clearly off (~0.8 px at this resolution): the fit has work to do.
        EXPECT_GT(reprojectionRmsPx(nominal, data), 0.5);

        auto fit = fitDomeWarp(wall, id, data, nominal);
        ASSERT_TRUE(fit) << fit.error().message;
        EXPECT_LT(fit->rmsPx, 0.01) << "tile " << id;
        EXPECT_NEAR(fit->model.distortion().k1, -0.05, 1e-4);

        auto reference = domeProjection(wall, id, truth);
        ASSERT_TRUE(reference) << reference.error().message;
        const WarpError table = tableDifference(wall, fit->warp, reference->warp);
        const WarpError landing = landingError(wall, *fit, truth);
        std::printf("tile %d noise-free: model rms %.3g px; table vs truth rms %.3g max %.3g px "
                    "(%ld px); landing rms %.3g max %.3g px\n",
                    id, fit->rmsPx, table.rmsPx, table.maxPx, table.pixels, landing.rmsPx,
                    landing.maxPx);
        EXPECT_GT(table.pixels, wall.tileWidth * wall.tileHeight / 2);
        EXPECT_LT(table.rmsPx, 0.1) << "tile " << id;
        EXPECT_LT(table.maxPx, 0.5) << "tile " << id;
        EXPECT_LT(landing.rmsPx, 0.1) << "tile " << id;
        EXPECT_LT(landing.maxPx, 0.5) << "tile " << id;
        // Confident where the true table is, give or take the tile border.
        EXPECT_NEAR(double(fit->confidentPixels), double(reference->confidentPixels),
                    0.02 * wall.tileWidth * wall.tileHeight);
    }
}

TEST(DomeFitTest, NoisyCorrespondencesStayWithinTheNoise) {
    const WallConfig wall = test::domeWall();
    const DomeModel dome = makeDomeModel(wall);
    const int id = 1;
    const ProjectorModel nominal = nominalDomeProjector(wall, dome, id);
    const ProjectorModel truth = trueProjector(nominal);
    auto data = correspondencesOf(truth, dome);
    std::mt19937 rng(12345);
    std::normal_distribution<double> noise(0.0, 0.2);
    for (DomeCorrespondence& c : data) {
        c.projectorPixel += glm::dvec2(noise(rng), noise(rng));
        // The noise may push a border pixel just outside the image; a decode cannot.
        c.projectorPixel = glm::clamp(c.projectorPixel, glm::dvec2(-0.5),
                                      glm::dvec2(wall.tileWidth - 0.5, wall.tileHeight - 0.5));
    }
    auto fit = fitDomeWarp(wall, id, data, nominal);
    ASSERT_TRUE(fit) << fit.error().message;
    // The residual of the fit is the noise itself (~0.2 px per axis, ~0.28 px in 2D).
    EXPECT_GT(fit->rmsPx, 0.2);
    EXPECT_LT(fit->rmsPx, 0.35);
    auto reference = domeProjection(wall, id, truth);
    ASSERT_TRUE(reference);
    const WarpError table = tableDifference(wall, fit->warp, reference->warp);
    const WarpError landing = landingError(wall, *fit, truth);
    std::printf("tile %d noise 0.2 px: model rms %.3g px; table vs truth rms %.3g max %.3g px; "
                "landing rms %.3g max %.3g px\n",
                id, fit->rmsPx, table.rmsPx, table.maxPx, landing.rmsPx, landing.maxPx);
    EXPECT_LT(table.rmsPx, 0.25);
    EXPECT_LT(landing.rmsPx, 0.25);
}

TEST(DomeFitTest, TooFewOrNonFiniteCorrespondencesAreRejected) {
    const WallConfig wall = test::domeWall();
    const DomeModel dome = makeDomeModel(wall);
    const ProjectorModel nominal = nominalDomeProjector(wall, dome, 1);
    auto data = correspondencesOf(trueProjector(nominal), dome);

    std::vector<DomeCorrespondence> few(data.begin(), data.begin() + 19);
    auto tooFew = fitProjectorModel(few, nominal, dome);
    ASSERT_FALSE(tooFew);
    EXPECT_NE(tooFew.error().message.find("fitProjectorModel: 19 correspondences"),
              std::string::npos)
        << tooFew.error().message;
    // Zero-weight points do not count.
    std::vector<DomeCorrespondence> unweighted = data;
    for (size_t i = 10; i < unweighted.size(); ++i) {
        unweighted[i].weight = 0.0;
    }
    EXPECT_FALSE(fitProjectorModel(unweighted, nominal, dome));

    std::vector<DomeCorrespondence> bad = data;
    bad[7].domePoint.y = std::numeric_limits<double>::quiet_NaN();
    auto nan = fitDomeWarp(wall, 1, bad, nominal);
    ASSERT_FALSE(nan);
    EXPECT_NE(nan.error().message.find("fitDomeWarp"), std::string::npos);
    EXPECT_NE(nan.error().message.find("correspondence 7 is not finite"), std::string::npos)
        << nan.error().message;

    bad = data;
    bad[3].domePoint *= 1000.0; // millimetres where metres were meant
    auto units = fitProjectorModel(bad, nominal, dome);
    ASSERT_FALSE(units);
    EXPECT_NE(units.error().message.find("correspondence 3"), std::string::npos);

    bad = data;
    bad[5].weight = -1.0;
    EXPECT_FALSE(fitProjectorModel(bad, nominal, dome));
}

// A lens error the model cannot express (tangential terms, which the fit keeps at the initial
// zero): the residual has to carry it.
TEST(DomeFitTest, ResidualCorrectsWhatTheModelCannotExpress) {
    const WallConfig wall = test::domeWall();
    const DomeModel dome = makeDomeModel(wall);
    const int id = 1;
    const ProjectorModel nominal = nominalDomeProjector(wall, dome, id);
    const ProjectorModel perturbed = trueProjector(nominal);
    Distortion d = perturbed.distortion();
    d.p1 = 0.01;
    d.p2 = -0.008;
    const ProjectorModel truth(perturbed.intrinsics(), d, perturbed.pose());
    const auto data = correspondencesOf(truth, dome);
    auto fit = fitDomeWarp(wall, id, data, nominal);
    ASSERT_TRUE(fit) << fit.error().message;
    // Model only: the warp of the fitted model without the residual.
    auto modelOnly = domeProjection(wall, id, fit->model);
    ASSERT_TRUE(modelOnly);
    DomeFit withoutResidual = *fit;
    withoutResidual.warp = modelOnly->warp;
    const WarpError before = landingError(wall, withoutResidual, truth);
    const WarpError after = landingError(wall, *fit, truth);
    std::printf("tile %d tangential lens: model rms %.3g px; landing without residual rms %.3g "
                "max %.3g px, with residual rms %.3g max %.3g px\n",
                id, fit->rmsPx, before.rmsPx, before.maxPx, after.rmsPx, after.maxPx);
    EXPECT_GT(fit->rmsPx, 0.02); // the model really cannot fit it
    EXPECT_LT(after.rmsPx, 0.5 * before.rmsPx);
    EXPECT_LT(after.rmsPx, 0.1);
}

TEST(DomeFitTest, CellsFarFromDataAreExtrapolatedByTheModelAndCounted) {
    const WallConfig wall = test::domeWall();
    const DomeModel dome = makeDomeModel(wall);
    const int id = 1;
    const ProjectorModel nominal = nominalDomeProjector(wall, dome, id);
    const ProjectorModel truth = trueProjector(nominal);
    std::vector<DomeCorrespondence> data;
    // The camera saw only the left half of the image (x < 64: cells 0..3 of 8).
    for (const DomeCorrespondence& c : correspondencesOf(truth, dome)) {
        if (c.projectorPixel.x < 64.0) {
            data.push_back(c);
        }
    }
    auto fit = fitDomeWarp(wall, id, data, nominal);
    ASSERT_TRUE(fit) << fit.error().message;
    // Cells 5..7 (x >= 80) are more than one cell from the data: counted as extrapolated, still
    // shown (black would be a dark patch on the dome).
    EXPECT_GE(fit->extrapolatedPixels, 48L * wall.tileHeight * 9 / 10);
    EXPECT_LE(fit->extrapolatedPixels, 64L * wall.tileHeight);
    // The fitted model holds where nothing was measured: the extrapolated half still lands
    // where the true projector puts it on the dome.
    const WarpError landing = landingError(wall, *fit, truth);
    EXPECT_LT(landing.rmsPx, 0.1);
    EXPECT_LT(landing.maxPx, 0.5);
    for (int y = 0; y < wall.tileHeight; ++y) {
        EXPECT_GT(fit->warp.at(100, y)[2], 0.0f) << "y " << y;
        EXPECT_TRUE(std::isfinite(fit->warp.at(100, y)[0]));
    }
}

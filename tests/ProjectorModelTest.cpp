// Pinhole + Brown-Conrady projector model: project / pixelRay invert each other, undistort
// inverts distort over the image, and where the lens model folds (k1 = -0.3, k2 = 0.009, as in
// the field notes) undistort reports the valid radius instead of answering wrongly, where
// OpenCV 4.6's fixed 5 iterations do answer wrongly.
//
// OpenCV is not linked into the tests (tests/CMakeLists.txt links the speculum libraries only,
// and no speculum library uses OpenCV), so openCv46UndistortPoint below transcribes the loop of
// cvUndistortPointsInternal (modules/calib3d/src/undistort.dispatch.cpp, 4.6.0, default
// criteria = 5 iterations, k1 k2 p1 p2 only). It was checked outside this build against the
// real cv::undistortPoints of Debian's libopencv 4.6 on the points used here: they agreed to
// all 12 printed digits.
//
// Tolerances:
//  - kPixelTol 1e-9 px: project(pixelRay(p)) is a Newton solve to 1e-12 normalised (~1e-9 px
//    at f ~ 900 px) plus a few rounding steps; the brief's bound.
//  - kNormTol 1e-9 normalised: undistort round trips. Newton stops at residual < 1e-12 and the
//    Jacobian is ~1 for these lenses, so the point is good to ~1e-12; 1e-9 is the brief's bound.
//  - kDirTol 1e-12: ray directions are normalised double vectors (few eps).
//  - kResidualTol 1e-12: undistort's own convergence criterion.

#include "speculum/common/check.h"
#include "speculum/common/dome.h"
#include "speculum/common/projector.h"
#include "speculum/common/wall.h"

#include <gtest/gtest.h>

#include <glm/ext/matrix_transform.hpp>
#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>

#include <cmath>
#include <numbers>
#include <string>

namespace speculum {
namespace {

constexpr double kPixelTol = 1e-9;
constexpr double kNormTol = 1e-9;
constexpr double kDirTol = 1e-12;
constexpr double kResidualTol = 1e-12;

const Distortion kTypical{-0.1, 0.01, 1e-3, -5e-4};
const Distortion kFolding{-0.3, 0.009, 0.0, 0.0};

// OpenCV 4.6 cvUndistortPointsInternal for one point, identity camera matrix.
glm::dvec2 openCv46UndistortPoint(const glm::dvec2& xd, const Distortion& k) {
    const double x0 = xd.x;
    const double y0 = xd.y;
    double x = x0;
    double y = y0;
    for (int j = 0; j < 5; ++j) {
        const double r2 = x * x + y * y;
        const double icdist = 1.0 / (1.0 + (k.k2 * r2 + k.k1) * r2);
        if (icdist < 0) {
            x = x0;
            y = y0;
            break;
        }
        const double deltaX = 2.0 * k.p1 * x * y + k.p2 * (r2 + 2.0 * x * x);
        const double deltaY = k.p1 * (r2 + 2.0 * y * y) + 2.0 * k.p2 * x * y;
        x = (x0 - deltaX) * icdist;
        y = (y0 - deltaY) * icdist;
    }
    return {x, y};
}

Intrinsics testIntrinsics() {
    Intrinsics in;
    in.fx = 900.0;
    in.fy = 905.0;
    in.cx = 515.3;
    in.cy = 380.2;
    in.width = 1024;
    in.height = 768;
    return in;
}

Pose testPose() {
    glm::dmat4 r = glm::rotate(glm::dmat4(1.0), 0.7, glm::normalize(glm::dvec3(0.3, 1.0, -0.2)));
    r = glm::rotate(r, -0.4, glm::dvec3(1.0, 0.0, 0.0));
    Pose p;
    p.rotation = glm::dmat3(r);
    p.position = {1.5, -0.3, 2.0};
    return p;
}

TEST(ProjectorModelTest, ValidRadiusMatchesTheAnalyticFold) {
    // d/dr (r + k1 r^3 + k2 r^5) = 1 - 0.9 s + 0.045 s^2, s = r^2: s = (0.9 - sqrt(0.81 - 0.18))
    // / 0.09.
    const double expected = std::sqrt((0.9 - std::sqrt(0.63)) / 0.09);
    const std::optional<double> r = validRadius(kFolding);
    ASSERT_TRUE(r.has_value());
    EXPECT_NEAR(*r, expected, 1e-14); // two closed forms of the same root; rounding only
    EXPECT_NEAR(*r, 1.09, 0.005);     // the field notes' "~1.09": it is 1.08666
    auto slope = [](double rr, const Distortion& d) {
        return 1.0 + 3.0 * d.k1 * rr * rr + 5.0 * d.k2 * rr * rr * rr * rr;
    };
    EXPECT_GT(slope(*r - 1e-6, kFolding), 0.0);
    EXPECT_LT(slope(*r + 1e-6, kFolding), 0.0);

    EXPECT_FALSE(validRadius(Distortion{}).has_value());
    EXPECT_FALSE(validRadius(Distortion{0.1, 0.02, 0.0, 0.0}).has_value()); // pincushion
    // The "typical" lens: 9 k1^2 < 20 k2, so its radial model never folds.
    EXPECT_FALSE(validRadius(kTypical).has_value());
    EXPECT_NEAR(*validRadius(Distortion{-0.3, 0.0, 0.0, 0.0}), std::sqrt(1.0 / 0.9), 1e-15);
    // k2 < 0 always folds eventually.
    const std::optional<double> neg = validRadius(Distortion{0.05, -0.01, 0.0, 0.0});
    ASSERT_TRUE(neg.has_value());
    EXPECT_NEAR(slope(*neg, Distortion{0.05, -0.01, 0.0, 0.0}), 0.0, 1e-12);
}

TEST(ProjectorModelTest, UndistortInvertsTypicalLensOverTheImage) {
    const Intrinsics in = testIntrinsics();
    double worst = 0.0;
    // Distorted pixels over the whole image (corners included) and a margin beyond it.
    for (double u = -20.0; u <= in.width + 20.0; u += 32.0) {
        for (double v = -20.0; v <= in.height + 20.0; v += 32.0) {
            const glm::dvec2 xd((u - in.cx) / in.fx, (v - in.cy) / in.fy);
            Expected<glm::dvec2> xn = undistort(xd, kTypical);
            ASSERT_TRUE(xn.ok()) << xn.error().message;
            worst = std::max(worst, glm::length(distort(*xn, kTypical) - xd));
            // And back: the undistorted point distorts to itself.
            Expected<glm::dvec2> again = undistort(distort(*xn, kTypical), kTypical);
            ASSERT_TRUE(again.ok());
            EXPECT_LT(glm::length(*again - *xn), kNormTol);
        }
    }
    EXPECT_LT(worst, kNormTol);
}

TEST(ProjectorModelTest, FoldingLensInsideTheValidRadiusConverges) {
    const double rMax = *validRadius(kFolding);
    const Distortion withTangential{kFolding.k1, kFolding.k2, 1e-3, -5e-4};
    for (const Distortion& d : {kFolding, withTangential}) {
        for (double r : {0.0, 0.2, 0.6, 0.9, 1.0, 1.05, 0.999 * rMax}) {
            for (double a = 0.0; a < 2.0 * std::numbers::pi; a += 0.7) {
                const glm::dvec2 xn(r * std::cos(a), r * std::sin(a));
                if (d.p1 != 0.0 && r > 1.05) {
                    continue; // tangential terms move the 2-D fold inwards of r_max there
                }
                Expected<glm::dvec2> back = undistort(distort(xn, d), d);
                ASSERT_TRUE(back.ok()) << "r " << r << ": " << back.error().message;
                // Near the fold the Jacobian is small, so the point is good to residual / slope.
                EXPECT_LT(glm::length(*back - xn), r > 1.0 ? 1e-6 : kNormTol) << r;
                EXPECT_LT(glm::length(distort(*back, d) - distort(xn, d)), kResidualTol);
            }
        }
    }
}

TEST(ProjectorModelTest, FoldingLensBeyondTheValidRadiusIsAnError) {
    const double rMax = *validRadius(kFolding);
    const Distortion withTangential{kFolding.k1, kFolding.k2, 1e-3, -5e-4};
    // The valid sheet reaches distorted radius 0.7154 at most; these have no preimage on it.
    for (const Distortion& d : {kFolding, withTangential}) {
        for (double rd : {0.73, 0.75, 0.8, 1.0, 3.0}) {
            const glm::dvec2 xd(rd * 0.8, rd * 0.6);
            Expected<glm::dvec2> xn = undistort(xd, d);
            ASSERT_FALSE(xn.ok()) << "rd " << rd << " gave (" << xn->x << ", " << xn->y << ")";
            EXPECT_NE(xn.error().message.find("undistort"), std::string::npos);
            EXPECT_NE(xn.error().message.find("valid radius r_max = 1.0866"), std::string::npos)
                << xn.error().message;
        }
    }
    // A true point beyond the fold whose image is still reachable from inside: the model
    // cannot tell them apart, so the answer is the preimage on the valid sheet, consistent.
    const glm::dvec2 outside(1.2, 0.0);
    Expected<glm::dvec2> inside = undistort(distort(outside, kFolding), kFolding);
    ASSERT_TRUE(inside.ok()) << inside.error().message;
    EXPECT_LT(glm::length(*inside), rMax);
    EXPECT_LT(glm::length(distort(*inside, kFolding) - distort(outside, kFolding)), kResidualTol);
}

TEST(ProjectorModelTest, OpenCvSilentlyAnswersWrongWhereWeReport) {
    // Beyond the fold: OpenCV returns a point whose distortion is far from the input, with no
    // indication; undistort reports the valid radius.
    for (double rd : {0.75, 0.8, 1.0}) {
        const glm::dvec2 xd(rd * 0.8, rd * 0.6);
        const glm::dvec2 cv = openCv46UndistortPoint(xd, kFolding);
        EXPECT_TRUE(std::isfinite(cv.x) && std::isfinite(cv.y)); // silent: a normal-looking point
        EXPECT_GT(glm::length(distort(cv, kFolding) - xd), 0.03) << rd; // 0.038 .. 0.79 measured
        Expected<glm::dvec2> ours = undistort(xd, kFolding);
        ASSERT_FALSE(ours.ok());
        EXPECT_NE(ours.error().message.find("valid radius"), std::string::npos);
    }
    // Inside the valid range, near the fold: 5 fixed iterations have not converged (round trip
    // error 5e-3, ~5 px at f = 1000), ours has.
    const glm::dvec2 xd(0.7 * 0.8, 0.7 * 0.6);
    EXPECT_GT(glm::length(distort(openCv46UndistortPoint(xd, kFolding), kFolding) - xd), 1e-3);
    Expected<glm::dvec2> ours = undistort(xd, kFolding);
    ASSERT_TRUE(ours.ok()) << ours.error().message;
    EXPECT_LT(glm::length(distort(*ours, kFolding) - xd), kResidualTol);
}

TEST(ProjectorModelTest, ProjectAndPixelRayInvertEachOther) {
    const ProjectorModel p(testIntrinsics(), kTypical, testPose());
    double worst = 0.0;
    for (double u = -0.5; u <= 1023.5; u += 64.0) {
        for (double v = -0.5; v <= 767.5; v += 48.0) {
            Expected<Ray> ray = p.pixelRay({u, v});
            ASSERT_TRUE(ray.ok()) << ray.error().message;
            EXPECT_NEAR(glm::length(ray->direction), 1.0, kDirTol);
            EXPECT_EQ(ray->origin, p.pose().position);
            for (double depth : {0.3, 2.0, 40.0}) {
                const std::optional<glm::dvec2> px =
                    p.project(ray->origin + depth * ray->direction);
                ASSERT_TRUE(px.has_value());
                worst = std::max(worst, glm::length(*px - glm::dvec2(u, v)));
            }
        }
    }
    EXPECT_LT(worst, kPixelTol);

    // World -> pixel -> ray passes through the world point.
    const glm::dvec3 world =
        p.pose().position + glm::transpose(p.pose().rotation) * glm::dvec3(0.3, -0.2, 1.0) * 3.0;
    const std::optional<glm::dvec2> px = p.project(world);
    ASSERT_TRUE(px.has_value());
    EXPECT_TRUE(p.contains(*px));
    Expected<Ray> ray = p.pixelRay(*px);
    ASSERT_TRUE(ray.ok());
    EXPECT_LT(glm::length(ray->direction - glm::normalize(world - ray->origin)), kDirTol);
}

TEST(ProjectorModelTest, ProjectRefusesWhatTheModelCannotPlace) {
    const ProjectorModel p(testIntrinsics(), kFolding, testPose());
    const glm::dmat3 camToWorld = glm::transpose(p.pose().rotation);
    // Behind the lens.
    EXPECT_FALSE(p.project(p.pose().position + camToWorld * glm::dvec3(0.0, 0.0, -1.0)));
    // Normalised radius 1.2 > r_max: would land on the folded sheet.
    EXPECT_FALSE(p.project(p.pose().position + camToWorld * glm::dvec3(1.2, 0.0, 1.0)));
    EXPECT_TRUE(p.project(p.pose().position + camToWorld * glm::dvec3(1.0, 0.0, 1.0)));
    // A pixel beyond the valid sheet: an error naming the method and the radius.
    Expected<Ray> ray = p.pixelRay({515.3 + 900.0 * 0.8, 380.2});
    ASSERT_FALSE(ray.ok());
    EXPECT_NE(ray.error().message.find("ProjectorModel::pixelRay"), std::string::npos);
    EXPECT_NE(ray.error().message.find("valid radius"), std::string::npos);
}

TEST(ProjectorModelTest, ConstructorContracts) {
    Pose skewed = testPose();
    skewed.rotation[0] *= 1.01;
    EXPECT_THROW(ProjectorModel(testIntrinsics(), {}, skewed), ContractViolation);
    Pose mirrored = testPose();
    mirrored.rotation[0] *= -1.0;
    EXPECT_THROW(ProjectorModel(testIntrinsics(), {}, mirrored), ContractViolation);
    Intrinsics in = testIntrinsics();
    in.fx = 0.0;
    EXPECT_THROW(ProjectorModel(in, {}, testPose()), ContractViolation);
}

TEST(ProjectorModelTest, NominalDomeProjectorsCoverTheFrontHemisphere) {
    WallConfig wall = planarWall();
    wall.screenType = ScreenType::Dome;
    const DomeModel dome = makeDomeModel(wall);
    std::vector<ProjectorModel> projectors;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        projectors.push_back(nominalDomeProjector(wall, dome, id));
        const ProjectorModel& p = projectors.back();
        // Short throw: each image is zoomed to just bound its cell, throw ratio f / width
        // between 0.7 (the bottom row's 60 x 45 deg cells) and 1.0 (the top row's wedges, seen
        // from further away); measured 0.746..0.957.
        EXPECT_GT(p.intrinsics().fx / p.intrinsics().width, 0.7) << id;
        EXPECT_LT(p.intrinsics().fx / p.intrinsics().width, 1.0) << id;
        // The centre pixel's ray lands on the screen.
        Expected<Ray> ray = p.pixelRay({p.intrinsics().cx, p.intrinsics().cy});
        ASSERT_TRUE(ray.ok());
        ASSERT_TRUE(dome.intersectScreen(ray->origin, ray->direction).has_value()) << id;
    }
    // Top row centre tile looks up and forward, bottom row centre tile near the horizon.
    EXPECT_GT(dome.toDomeCoord(glm::transpose(projectors[1].pose().rotation)[2]).elevation,
              glm::radians(60.0));
    EXPECT_LT(dome.toDomeCoord(glm::transpose(projectors[4].pose().rotation)[2]).elevation,
              glm::radians(30.0));

    int overlapped = 0;
    for (double azDeg = -88.0; azDeg <= 88.0; azDeg += 4.0) {
        for (double elDeg = 1.0; elDeg <= 89.0; elDeg += 4.0) {
            const glm::dvec3 point = dome.pointAt({glm::radians(azDeg), glm::radians(elDeg)});
            int seen = 0;
            for (const ProjectorModel& p : projectors) {
                const std::optional<glm::dvec2> px = p.project(point);
                seen += px && p.contains(*px) ? 1 : 0;
            }
            EXPECT_GE(seen, 1) << "azimuth " << azDeg << " elevation " << elDeg;
            overlapped += seen >= 2 ? 1 : 0;
        }
    }
    EXPECT_GT(overlapped, 0);
    EXPECT_THROW(nominalDomeProjector(planarWall(), dome, 0), ContractViolation); // planar
    EXPECT_THROW(nominalDomeProjector(wall, dome, 6), ContractViolation);
}

} // namespace
} // namespace speculum

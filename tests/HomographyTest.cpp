#include "homography.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

using namespace speculum;
using namespace speculum::test;

namespace {

// A mildly projective map of the kind a projector-to-camera homography has: scale, rotation,
// translation and a small keystone. glm is column-major: h[col][row].
glm::dmat3 knownHomography() {
    glm::dmat3 h(0.0);
    h[0][0] = 0.93;
    h[1][0] = -0.12;
    h[2][0] = 35.0;
    h[0][1] = 0.08;
    h[1][1] = 1.07;
    h[2][1] = -20.0;
    h[0][2] = 2.1e-5;
    h[1][2] = -1.3e-5;
    h[2][2] = 1.0;
    return h;
}

double rmsError(const glm::dmat3& fit, const glm::dmat3& truth,
                const std::vector<glm::dvec2>& pts) {
    double sum = 0.0;
    for (const auto& p : pts) {
        glm::dvec2 d = applyHomography(fit, p) - applyHomography(truth, p);
        sum += glm::dot(d, d);
    }
    return std::sqrt(sum / static_cast<double>(pts.size()));
}

} // namespace

TEST(HomographyTest, RecoversKnownHomographyExactly) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> ux(0.0, 1920.0);
    std::uniform_real_distribution<double> uy(0.0, 1080.0);
    std::vector<glm::dvec2> src;
    std::vector<glm::dvec2> dst;
    glm::dmat3 truth = knownHomography();
    for (int i = 0; i < 20; ++i) {
        src.emplace_back(ux(rng), uy(rng));
        dst.push_back(applyHomography(truth, src.back()));
    }
    auto fit = fitHomography(src, dst);
    ASSERT_TRUE(fit.ok()) << fit.error().message;
    // Noise-free input: only rounding remains; 1e-9 px on coordinates ~2000 is ~1e-13
    // relative, a few hundred ulps of the SVD's work.
    EXPECT_LT(rmsError(*fit, truth, src), 1e-9);
    EXPECT_NEAR((*fit)[2][2], 1.0, 1e-15);
}

TEST(HomographyTest, NormalisationMattersOnSmallDistantPatch) {
    // Field notes' case: a 47 x 47 px patch (every pixel a point) at (1800, 1000) with 0.1 px
    // noise on the destination.
    glm::dmat3 truth = knownHomography();
    std::mt19937 rng(11);
    std::normal_distribution<double> noise(0.0, 0.1);
    std::vector<glm::dvec2> src;
    std::vector<glm::dvec2> dst;
    for (int y = 0; y < 47; ++y) {
        for (int x = 0; x < 47; ++x) {
            glm::dvec2 p(1800.0 + x, 1000.0 + y);
            src.push_back(p);
            dst.push_back(applyHomography(truth, p) + glm::dvec2(noise(rng), noise(rng)));
        }
    }
    auto normalised = fitHomography(src, dst);
    auto raw = fitHomography(src, dst, HomographyOptions{.normalize = false});
    ASSERT_TRUE(normalised.ok()) << normalised.error().message;
    ASSERT_TRUE(raw.ok()) << raw.error().message;
    double errNorm = rmsError(*normalised, truth, src);
    double errRaw = rmsError(*raw, truth, src);
    RecordProperty("normalisedRmsPx", std::to_string(errNorm));
    RecordProperty("unnormalisedRmsPx", std::to_string(errRaw));
    std::printf("patch fit RMS: normalised %.4g px, unnormalised %.4g px\n", errNorm, errRaw);
    // 2209 points with 0.1 px noise and 8 parameters: the expected fit error is about
    // 0.1 * sqrt(8 / 2209) = 0.006 px; 0.05 px leaves room for the seed.
    EXPECT_LT(errNorm, 0.05);
    // The unnormalised DLT weights the equations by coordinates ~2000: the field notes
    // measured 8.6 px; demand at least an order of magnitude worse than normalised.
    EXPECT_GT(errRaw, 10.0 * errNorm);
}

TEST(HomographyTest, RejectsNearlyCollinearPoints) {
    std::vector<glm::dvec2> src;
    std::vector<glm::dvec2> dst;
    for (int i = 0; i < 10; ++i) {
        // Off the line by 1e-9 px over a 900 px run: a spread ratio of ~1e-12.
        double t = 100.0 * i;
        src.emplace_back(t, 0.5 * t + ((i % 2) ? 1e-9 : -1e-9));
        dst.emplace_back(2.0 * t + 3.0, t - 7.0);
    }
    auto fit = fitHomography(src, dst);
    ASSERT_FALSE(fit.ok());
    EXPECT_NE(fit.error().message.find("fitHomography: points are (nearly) collinear"),
              std::string::npos)
        << fit.error().message;
}

TEST(HomographyTest, RejectsThreeOfFourCollinear) {
    // The scatter is two-dimensional, but three collinear points of four leave the DLT with a
    // two-dimensional null space.
    std::vector<glm::dvec2> src = {{0, 0}, {100, 0}, {200, 0}, {50, 80}};
    std::vector<glm::dvec2> dst = {{10, 10}, {110, 12}, {210, 14}, {60, 95}};
    auto fit = fitHomography(src, dst);
    ASSERT_FALSE(fit.ok());
    EXPECT_NE(fit.error().message.find("fitHomography: points are (nearly) collinear"),
              std::string::npos)
        << fit.error().message;
}

TEST(HomographyTest, RejectsTooFewPoints) {
    std::vector<glm::dvec2> src = {{0, 0}, {1, 0}, {0, 1}};
    auto fit = fitHomography(src, src);
    ASSERT_FALSE(fit.ok());
    EXPECT_NE(fit.error().message.find("at least 4"), std::string::npos) << fit.error().message;
}

TEST(HomographyTest, RejectsMismatchedSizes) {
    std::vector<glm::dvec2> src = {{0, 0}, {1, 0}, {0, 1}, {1, 1}, {2, 3}};
    std::vector<glm::dvec2> dst = {{0, 0}, {1, 0}, {0, 1}, {1, 1}};
    auto fit = fitHomography(src, dst);
    ASSERT_FALSE(fit.ok());
    EXPECT_NE(fit.error().message.find("fitHomography:"), std::string::npos);
}

TEST(HomographyTest, RejectsNaN) {
    std::vector<glm::dvec2> src = {{0, 0}, {1, 0}, {0, 1}, {1, 1}};
    std::vector<glm::dvec2> dst = src;
    dst[2].y = std::numeric_limits<double>::quiet_NaN();
    auto fit = fitHomography(src, dst);
    ASSERT_FALSE(fit.ok());
    EXPECT_NE(fit.error().message.find("not finite"), std::string::npos) << fit.error().message;
}

TEST(HomographyTest, ApplyOnVanishingLineIsContractViolation) {
    glm::dmat3 h(1.0);
    h[0][2] = 1.0; // w = x + 1: x = -1 is the vanishing line
    EXPECT_THROW(applyHomography(h, glm::dvec2(-1.0, 5.0)), ContractViolation);
}

#include "speculum/calibration/structured_light.h"

#include "opencv_gray_code.h"
#include "structured_light_sim.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

using namespace speculum;
using namespace speculum::calibration;
using namespace speculum::display;
using speculum::test::decodeGrayCodeWithOpenCv;
using speculum::test::generatePatterns;
using speculum::test::SimCamera;
using speculum::test::SimCameraParams;

namespace {

constexpr int kProjW = 256;
constexpr int kProjH = 192;

PatternConfig config() {
    PatternConfig c;
    c.projectorWidth = kProjW;
    c.projectorHeight = kProjH;
    return c; // period 16, 4 steps
}

// Projector -> camera: 1.35x magnification, 4 degrees of rotation and a mild keystone, so the
// local scale varies by a few percent across the image (the decoder estimates it locally).
glm::dmat3 cameraToProjector() {
    auto translate = [](double x, double y) {
        glm::dmat3 t(1.0);
        t[2][0] = x;
        t[2][1] = y;
        return t;
    };
    double a = 4.0 * 3.14159265358979 / 180.0;
    glm::dmat3 rs(1.0);
    rs[0][0] = 1.35 * std::cos(a);
    rs[0][1] = 1.35 * std::sin(a);
    rs[1][0] = -1.35 * std::sin(a);
    rs[1][1] = 1.35 * std::cos(a);
    glm::dmat3 keystone(1.0);
    keystone[0][2] = 1.5e-4;
    keystone[1][2] = -1.0e-4;
    glm::dmat3 projToCam = translate(192.0, 144.0) * rs * keystone * translate(-128.0, -96.0);
    return glm::inverse(projToCam);
}

SimCameraParams camera(double black, double white, double blur, double noise,
                       std::uint32_t seed = 1) {
    SimCameraParams p;
    p.cameraToProjector = cameraToProjector();
    p.black = black;
    p.white = white;
    p.blurSigma = blur;
    p.noiseSigma = noise;
    p.seed = seed;
    return p;
}

struct Stats {
    int valid = 0;
    int interior = 0; // camera pixels whose truth lies inside the projector (with margin)
    int validInterior = 0;
    double rms = 0.0;      // over valid pixels
    double maxError = 0.0; // over valid pixels
    int validOver1px = 0;
    int counts[4] = {0, 0, 0, 0};
    double coverage() const { return interior > 0 ? double(validInterior) / interior : 0.0; }
};

// Coverage counts pixels at least `margin` projector px inside the projector: the outermost
// pixels are blurred into the black surround and legitimately unconfident.
Stats evaluate(const CorrespondenceMap& map, const SimCamera& cam, double margin) {
    Stats s;
    double sum = 0.0;
    for (int v = 0; v < map.height; ++v) {
        for (int u = 0; u < map.width; ++u) {
            const Correspondence& c = map.at(u, v);
            glm::dvec2 t = cam.truth(u, v);
            bool inside =
                t.x >= margin && t.y >= margin && t.x <= kProjW - margin && t.y <= kProjH - margin;
            s.interior += inside ? 1 : 0;
            s.counts[static_cast<int>(c.flag)]++;
            if (c.flag != CorrespondenceFlag::Valid) {
                continue;
            }
            ++s.valid;
            s.validInterior += inside ? 1 : 0;
            double e = glm::length(c.projector - t);
            sum += e * e;
            s.maxError = std::max(s.maxError, e);
            s.validOver1px += e > 1.0 ? 1 : 0;
        }
    }
    s.rms = s.valid > 0 ? std::sqrt(sum / s.valid) : std::numeric_limits<double>::infinity();
    return s;
}

void report(const char* what, const Stats& s, const CorrespondenceMap& map) {
    std::printf("%-28s valid %6d  coverage %5.1f%%  RMS %.4f px  max %.3f px  >1px %d  "
                "[low %d sat %d incons %d]  noise %.2f DN\n",
                what, s.valid, 100.0 * s.coverage(), s.rms, s.maxError, s.validOver1px, s.counts[1],
                s.counts[2], s.counts[3], map.noiseSigma);
}

struct Scene {
    SimCamera cam;
    std::vector<GreyImage> captures;
};

Scene render(const SimCameraParams& params) {
    auto patterns = generatePatterns(config());
    EXPECT_TRUE(patterns.ok());
    SimCamera cam(params);
    auto captures = cam.captureAll(*patterns);
    return Scene{std::move(cam), std::move(captures)};
}

CorrespondenceMap decode(const std::vector<GreyImage>& captures) {
    auto map = decodeStructuredLight(config(), captures);
    EXPECT_TRUE(map.ok()) << (map.ok() ? "" : map.error().message);
    return std::move(map).value();
}

} // namespace

TEST(StructuredLightTest, PatternsFollowLayout) {
    auto layout = patternLayout(config());
    ASSERT_TRUE(layout.ok());
    EXPECT_EQ(layout->columnBits, 8);
    EXPECT_EQ(layout->rowBits, 8);
    auto patterns = generatePatterns(config());
    ASSERT_TRUE(patterns.ok()) << patterns.error().message;
    ASSERT_EQ(static_cast<int>(patterns->size()), layout->count());
    EXPECT_EQ(layout->count(), 2 + 2 * 16 + 8);
    const auto& p = *patterns;
    for (int x = 0; x < kProjW; x += 3) {
        int y = (x * 7) % kProjH;
        EXPECT_EQ(p[layout->white()].at(x, y), 255.0f);
        EXPECT_EQ(p[layout->black()].at(x, y), 0.0f);
        int gx = x ^ (x >> 1);
        int gy = y ^ (y >> 1);
        for (int plane = 0; plane < 8; ++plane) {
            float bx = ((gx >> (7 - plane)) & 1) ? 255.0f : 0.0f;
            float by = ((gy >> (7 - plane)) & 1) ? 255.0f : 0.0f;
            EXPECT_EQ(p[layout->grayColumn(plane, false)].at(x, y), bx) << x << " " << plane;
            EXPECT_EQ(p[layout->grayColumn(plane, true)].at(x, y), 255.0f - bx);
            EXPECT_EQ(p[layout->grayRow(plane, false)].at(x, y), by) << y << " " << plane;
            EXPECT_EQ(p[layout->grayRow(plane, true)].at(x, y), 255.0f - by);
        }
        double expected = std::round(255.0 * (0.5 + 0.5 * std::cos(2.0 * M_PI * (x + 0.5) / 16.0)));
        EXPECT_EQ(p[layout->phaseColumn(0)].at(x, y), static_cast<float>(expected));
    }
}

TEST(StructuredLightTest, RejectsBadConfigAndCaptures) {
    PatternConfig bad = config();
    bad.phasePeriod = 12;
    EXPECT_FALSE(generatePatterns(bad).ok());
    bad = config();
    bad.phaseSteps = 3;
    EXPECT_FALSE(patternLayout(bad).ok());

    auto patterns = generatePatterns(config());
    ASSERT_TRUE(patterns.ok());
    std::vector<GreyImage> caps = *patterns;
    caps.pop_back();
    auto r = decodeStructuredLight(config(), caps);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("decodeStructuredLight:"), std::string::npos);

    caps = *patterns;
    caps[5].pixels[17] = std::numeric_limits<float>::quiet_NaN();
    r = decodeStructuredLight(config(), caps);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("not finite"), std::string::npos) << r.error().message;

    caps = *patterns;
    caps[3].width = 10;
    EXPECT_FALSE(decodeStructuredLight(config(), caps).ok());
}

// The finest Gray planes left out (speculum-bench-calibration's gray sweep): the planes below
// period / 4 carry nothing the phase lacks, so dropping them changes no pixel; more than
// log2(period) would leave periods unnumbered and is refused.
TEST(StructuredLightTest, DroppedFinestGrayPlanes) {
    Scene s = render(camera(10.0, 240.0, 0.0, 0.0));
    const CorrespondenceMap full = decode(s.captures);
    DecodeOptions two;
    two.droppedGrayPlanes = 2; // period 16: bits 0 and 1
    auto dropped = decodeStructuredLight(config(), s.captures, two);
    ASSERT_TRUE(dropped.ok()) << dropped.error().message;
    ASSERT_EQ(dropped->pixels.size(), full.pixels.size());
    for (size_t i = 0; i < full.pixels.size(); ++i) {
        ASSERT_EQ(dropped->pixels[i].flag, full.pixels[i].flag) << i;
        if (full.pixels[i].flag == CorrespondenceFlag::Valid) {
            ASSERT_EQ(dropped->pixels[i].projector, full.pixels[i].projector) << i;
        }
    }
    DecodeOptions tooMany;
    tooMany.droppedGrayPlanes = 5;
    auto refused = decodeStructuredLight(config(), s.captures, tooMany);
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.error().message.find("dropped Gray planes"), std::string::npos)
        << refused.error().message;
}

TEST(StructuredLightTest, CleanCaptureIsSubPixel) {
    Scene s = render(camera(10.0, 240.0, 0.0, 0.0));
    CorrespondenceMap map = decode(s.captures);
    Stats st = evaluate(map, s.cam, 2.0);
    report("clean", st, map);
    // Only 8-bit quantisation (0.29 DN against a ~115 DN fringe) and the projector's pixel
    // staircase remain: the phase is good to a few hundredths of a pixel.
    EXPECT_LT(st.rms, 0.05);
    EXPECT_EQ(st.validOver1px, 0);
    // In focus and noise-free every interior pixel should decode.
    EXPECT_GT(st.coverage(), 0.97);
}

TEST(StructuredLightTest, LowContrastIsDecodedOrUnconfident) {
    for (double range : {10.0, 20.0, 40.0}) {
        Scene s = render(camera(20.0, 20.0 + range, 1.0, 1.0, 3));
        CorrespondenceMap map = decode(s.captures);
        Stats st = evaluate(map, s.cam, 2.0);
        char label[64];
        std::snprintf(label, sizeof label, "low contrast %.0f DN", range);
        report(label, st, map);
        // Never silently wrong: a confident pixel off by more than a pixel is a bug.
        EXPECT_EQ(st.validOver1px, 0) << range;
        if (st.valid > 0) {
            // At the accepted predicted sigma (<= 0.15 px) the RMS stays well below 0.3 px.
            EXPECT_LT(st.rms, 0.3) << range;
        }
        if (range >= 40.0) {
            // 40 DN with 1 DN noise predicts ~0.1 px per axis: most pixels must be usable.
            EXPECT_GT(st.coverage(), 0.8);
        }
    }
}

TEST(StructuredLightTest, SaturationIsFlagged) {
    Scene s = render(camera(20.0, 300.0, 1.0, 1.0, 5));
    CorrespondenceMap map = decode(s.captures);
    Stats st = evaluate(map, s.cam, 2.0);
    report("saturated (white 300 DN)", st, map);
    const auto& white = s.captures[0];
    int clipped = 0;
    int clippedFlagged = 0;
    double sum = 0.0;
    int n = 0;
    for (int v = 0; v < map.height; ++v) {
        for (int u = 0; u < map.width; ++u) {
            if (white.at(u, v) < 254.0f) {
                continue;
            }
            ++clipped;
            const Correspondence& c = map.at(u, v);
            clippedFlagged += c.flag == CorrespondenceFlag::Saturated ? 1 : 0;
            EXPECT_EQ(c.confidence, 0.0f);
            if (std::isfinite(c.projector.x)) {
                double e = glm::length(c.projector - s.cam.truth(u, v));
                sum += e * e;
                ++n;
            }
        }
    }
    std::printf("saturated pixels %d, flagged %d, best-effort RMS %.3f px\n", clipped,
                clippedFlagged, n > 0 ? std::sqrt(sum / n) : 0.0);
    EXPECT_GT(clipped, 50000);
    EXPECT_EQ(clippedFlagged, clipped);
    // Whatever remains Valid (unclipped pixels near the projector border) is still right.
    EXPECT_EQ(st.validOver1px, 0);
}

TEST(StructuredLightTest, DefocusAndNoise) {
    for (double blur : {1.0, 2.0}) {
        Scene s = render(camera(10.0, 240.0, blur, 2.0, 7));
        CorrespondenceMap map = decode(s.captures);
        Stats st = evaluate(map, s.cam, 3.0);
        char label[64];
        std::snprintf(label, sizeof label, "defocus %.0f px, noise 2 DN", blur);
        report(label, st, map);
        // The fringe (~23 camera px) loses only ~13% amplitude at sigma 2; 2 DN of noise
        // predicts ~0.04 px, so 0.25 px is the brief's bound with a wide margin.
        EXPECT_LT(st.rms, 0.25) << blur;
        EXPECT_GT(st.coverage(), 0.8) << blur;
        EXPECT_EQ(st.validOver1px, 0) << blur;
    }
}

TEST(StructuredLightTest, StripeBordersDecodeOrAreUnconfident) {
    Scene s = render(camera(10.0, 240.0, 2.0, 2.0, 9));
    CorrespondenceMap map = decode(s.captures);
    // Camera pixels within 0.5 projector px of a Gray edge of a plane the decoder uses (edges
    // at multiples of 4 px for period 16) or of a period border (multiples of 16), in x.
    int near = 0;
    int nearValid = 0;
    int nearPeriod = 0;
    int nearPeriodValid = 0;
    double worst = 0.0;
    for (int v = 0; v < map.height; ++v) {
        for (int u = 0; u < map.width; ++u) {
            glm::dvec2 t = s.cam.truth(u, v);
            if (t.x < 3.0 || t.y < 3.0 || t.x > kProjW - 3.0 || t.y > kProjH - 3.0) {
                continue;
            }
            double d4 = std::abs(t.x - 4.0 * std::round(t.x / 4.0));
            double d16 = std::abs(t.x - 16.0 * std::round(t.x / 16.0));
            if (d4 > 0.5) {
                continue;
            }
            ++near;
            nearPeriod += d16 <= 0.5 ? 1 : 0;
            const Correspondence& c = map.at(u, v);
            if (c.flag != CorrespondenceFlag::Valid) {
                continue;
            }
            ++nearValid;
            nearPeriodValid += d16 <= 0.5 ? 1 : 0;
            worst = std::max(worst, glm::length(c.projector - t));
        }
    }
    std::printf("stripe borders: %d pixels, %d valid (%.1f%%); period borders %d, %d valid; "
                "worst error %.3f px\n",
                near, nearValid, 100.0 * nearValid / std::max(1, near), nearPeriod, nearPeriodValid,
                worst);
    ASSERT_GT(near, 1000);
    // At a border the Gray plane is ambiguous by construction; the phase is not, so a valid
    // border pixel is as accurate as any other (no period slips of 16 px).
    EXPECT_LT(worst, 1.0);
    EXPECT_GT(double(nearValid) / near, 0.8);
    EXPECT_GT(double(nearPeriodValid) / std::max(1, nearPeriod), 0.8);
}

TEST(StructuredLightTest, PhaseContradictingGrayCodeIsInconsistent) {
    Scene s = render(camera(10.0, 240.0, 1.0, 1.0, 11));
    auto layout = patternLayout(config());
    ASSERT_TRUE(layout.ok());
    // Rotate the column phase steps by half: the phase now says x + 8 (half a period) where
    // the Gray code says x. No position satisfies both, so no pixel may come out Valid and
    // wrong; nearly all must be Inconsistent.
    std::vector<GreyImage> steps;
    for (int k = 0; k < 4; ++k) {
        steps.push_back(s.captures[static_cast<size_t>(layout->phaseColumn(k))]);
    }
    for (int k = 0; k < 4; ++k) {
        s.captures[static_cast<size_t>(layout->phaseColumn(k))] =
            steps[static_cast<size_t>((k + 2) % 4)];
    }
    CorrespondenceMap map = decode(s.captures);
    Stats st = evaluate(map, s.cam, 2.0);
    report("phase shifted by P/2", st, map);
    EXPECT_EQ(st.validOver1px, 0);
    EXPECT_GT(st.counts[static_cast<int>(CorrespondenceFlag::Inconsistent)], 80000);
}

TEST(StructuredLightTest, OpenCvDecoderRejectsDefocusedCapture) {
    Scene clean = render(camera(10.0, 240.0, 0.0, 0.0));
    auto cvClean = decodeGrayCodeWithOpenCv(config(), clean.captures);
    ASSERT_TRUE(cvClean.ok()) << cvClean.error().message;
    CorrespondenceMap ours = decode(clean.captures);
    // Cross-check on clean input: where OpenCV decodes, its integer pixel is the one that
    // contains our sub-pixel result (up to one pixel at stripe edges).
    int agree = 0;
    int both = 0;
    for (size_t i = 0; i < ours.pixels.size(); ++i) {
        if (!cvClean->decoded[i] || ours.pixels[i].flag != CorrespondenceFlag::Valid) {
            continue;
        }
        ++both;
        glm::dvec2 d = glm::dvec2(cvClean->projector[i]) + 0.5 - ours.pixels[i].projector;
        agree += (std::abs(d.x) <= 1.0 && std::abs(d.y) <= 1.0) ? 1 : 0;
    }
    double cleanFraction = double(cvClean->decodedPixels) / cvClean->triedPixels;
    std::printf("OpenCV clean: decoded %.1f%% of %d lit pixels, agrees with ours on %.2f%%\n",
                100.0 * cleanFraction, cvClean->triedPixels, 100.0 * agree / std::max(1, both));
    ASSERT_GT(both, 10000);
    EXPECT_GT(double(agree) / both, 0.99);

    for (double blur : {2.0, 3.0}) {
        Scene blurred = render(camera(10.0, 240.0, blur, 2.0, 7));
        auto cvBlur = decodeGrayCodeWithOpenCv(config(), blurred.captures);
        ASSERT_TRUE(cvBlur.ok()) << cvBlur.error().message;
        CorrespondenceMap oursBlur = decode(blurred.captures);
        Stats st = evaluate(oursBlur, blurred.cam, 3.0);
        // OpenCV's coverage over the same interior pixels, counting only decodes within a
        // pixel of the truth.
        int interior = 0;
        int cvGood = 0;
        for (int v = 0; v < cvBlur->height; ++v) {
            for (int u = 0; u < cvBlur->width; ++u) {
                glm::dvec2 t = blurred.cam.truth(u, v);
                if (t.x < 3.0 || t.y < 3.0 || t.x > kProjW - 3.0 || t.y > kProjH - 3.0) {
                    continue;
                }
                ++interior;
                size_t i = static_cast<size_t>(v) * static_cast<size_t>(cvBlur->width) +
                           static_cast<size_t>(u);
                glm::dvec2 d = glm::dvec2(cvBlur->projector[i]) + 0.5 - t;
                cvGood +=
                    (cvBlur->decoded[i] && std::abs(d.x) <= 1.0 && std::abs(d.y) <= 1.0) ? 1 : 0;
            }
        }
        double cvFraction = double(cvBlur->decodedPixels) / cvBlur->triedPixels;
        double cvCoverage = double(cvGood) / interior;
        std::printf("defocus %.0f px, noise 2 DN: OpenCV decodes %.1f%% of %d lit pixels "
                    "(rejects %.1f%%), correct on %.1f%% of the interior; ours valid on %.1f%% "
                    "(RMS %.3f px)\n",
                    blur, 100.0 * cvFraction, cvBlur->triedPixels, 100.0 * (1.0 - cvFraction),
                    100.0 * cvCoverage, 100.0 * st.coverage(), st.rms);
        EXPECT_GT(st.coverage(), 0.8) << blur;
        if (blur == 2.0) {
            // At this magnification the finest plane's stripes are 2.7 camera px: sigma 2
            // leaves ~10 DN of pattern/inverse difference, close to OpenCV's 5 DN threshold,
            // so it drops about half the pixels (measured 42%); all-or-nothing, it has no way
            // back.
            EXPECT_LT(cvCoverage, 0.7);
        } else {
            // At sigma 3 the finest planes are gone and OpenCV decodes almost nothing.
            EXPECT_LT(cvCoverage, 0.2);
        }
    }
}

// generatePattern makes one frame without the rest: it must be generatePatterns' frame exactly,
// for every index, on sizes that are not powers of two (the Gray code's top plane only partly
// used) and with more than four phase steps; and say what is wrong with a bad index.
TEST(StructuredLightTest, GeneratePatternIsBitExactPerIndex) {
    for (const PatternConfig& c : {PatternConfig{100, 37, 8, 5}, PatternConfig{64, 48, 16, 4},
                                   PatternConfig{kProjW, kProjH, 32, 6}}) {
        auto all = generatePatterns(c);
        ASSERT_TRUE(all) << all.error().message;
        auto layout = patternLayout(c);
        ASSERT_TRUE(layout);
        ASSERT_EQ(static_cast<int>(all->size()), layout->count());
        for (int k = 0; k < layout->count(); ++k) {
            auto one = generatePattern(c, k);
            ASSERT_TRUE(one) << one.error().message;
            const GreyImage& expected = (*all)[static_cast<size_t>(k)];
            ASSERT_EQ(one->width, expected.width);
            ASSERT_EQ(one->height, expected.height);
            long differ = 0;
            for (size_t i = 0; i < expected.pixels.size(); ++i) {
                differ += one->pixels[i] != expected.pixels[i];
            }
            EXPECT_EQ(differ, 0) << c.projectorWidth << "x" << c.projectorHeight << " frame " << k;
        }
        auto past = generatePattern(c, layout->count());
        ASSERT_FALSE(past);
        EXPECT_NE(past.error().message.find("generatePattern: index " +
                                            std::to_string(layout->count()) + " outside 0.." +
                                            std::to_string(layout->count() - 1)),
                  std::string::npos)
            << past.error().message;
        EXPECT_FALSE(generatePattern(c, -1));
    }
    auto bad = generatePattern(PatternConfig{64, 48, 12, 4}, 0);
    ASSERT_FALSE(bad);
    EXPECT_NE(bad.error().message.find("generatePattern: patternLayout: phasePeriod 12"),
              std::string::npos)
        << bad.error().message;
}

#pragma once
// A tiny synthetic camera for the structured-light tests: what a camera sees of a projector
// pattern through a known camera-to-projector homography, with defocus, black/white levels,
// noise and 8-bit quantisation. Deliberately simple and deterministic (seeded per frame).

#include "speculum/calibration/structured_light.h"
#include "speculum/calibration/wall_sim.h"
#include "homography.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

namespace speculum::test {

struct SimCameraParams {
    int width = 384;
    int height = 288;
    glm::dmat3 cameraToProjector{1.0};
    double black = 10.0;     // DN where the projector shows 0 (and outside the projector)
    double white = 240.0;    // DN where it shows 255; may exceed 255 to saturate
    double blurSigma = 0.0;  // defocus, camera px (Gaussian)
    double noiseSigma = 0.0; // additive Gaussian noise, DN
    std::uint32_t seed = 1;
    int supersample = 3; // n x n samples per camera pixel (area sampling)
};

class SimCamera {
public:
    explicit SimCamera(const SimCameraParams& params) : mParams(params) {
        int n = mParams.supersample;
        mSamples.reserve(static_cast<size_t>(mParams.width) * static_cast<size_t>(mParams.height) *
                         static_cast<size_t>(n * n));
        for (int v = 0; v < mParams.height; ++v) {
            for (int u = 0; u < mParams.width; ++u) {
                for (int sy = 0; sy < n; ++sy) {
                    for (int sx = 0; sx < n; ++sx) {
                        glm::dvec2 c(u + (sx + 0.5) / n, v + (sy + 0.5) / n);
                        mSamples.push_back(applyHomography(mParams.cameraToProjector, c));
                    }
                }
            }
        }
    }

    // Where camera pixel (u, v)'s centre lands on the projector (continuous, pixel i spans
    // [i, i + 1)): the ground truth a decoder should return.
    glm::dvec2 truth(int u, int v) const {
        return applyHomography(mParams.cameraToProjector, glm::dvec2(u + 0.5, v + 0.5));
    }

    GreyImage capture(const GreyImage& pattern, int frame) const {
        int w = mParams.width;
        int h = mParams.height;
        int n2 = mParams.supersample * mParams.supersample;
        std::vector<double> img(static_cast<size_t>(w) * static_cast<size_t>(h));
        for (size_t i = 0; i < img.size(); ++i) {
            double sum = 0.0;
            for (int s = 0; s < n2; ++s) {
                sum += sampleBilinear(
                    pattern, mSamples[i * static_cast<size_t>(n2) + static_cast<size_t>(s)]);
            }
            double p = sum / n2 / 255.0;
            img[i] = mParams.black + (mParams.white - mParams.black) * p;
        }
        if (mParams.blurSigma > 0.0) {
            blur(img, w, h, mParams.blurSigma);
        }
        std::mt19937 rng(mParams.seed * 7919u + static_cast<std::uint32_t>(frame));
        std::normal_distribution<double> noise(0.0,
                                               mParams.noiseSigma > 0.0 ? mParams.noiseSigma : 1.0);
        GreyImage out{w, h, std::vector<float>(img.size())};
        for (size_t i = 0; i < img.size(); ++i) {
            double v = img[i] + (mParams.noiseSigma > 0.0 ? noise(rng) : 0.0);
            out.pixels[i] = static_cast<float>(std::clamp(std::round(v), 0.0, 255.0));
        }
        return out;
    }

    std::vector<GreyImage> captureAll(const std::vector<GreyImage>& patterns) const {
        std::vector<GreyImage> out;
        out.reserve(patterns.size());
        for (size_t f = 0; f < patterns.size(); ++f) {
            out.push_back(capture(patterns[f], static_cast<int>(f)));
        }
        return out;
    }

private:
    // Bilinear between projector pixel centres, black outside: models the projector's own
    // pixel spread (a 2 px triangle) so the sinusoid reaches the camera as a sinusoid rather
    // than a staircase.
    // The decoder's pixel i spans [i, i + 1): its centre is at i + 0.5.
    static double sampleBilinear(const GreyImage& img, glm::dvec2 p) {
        return calibration::bilinear(img, p - glm::dvec2(0.5));
    }

    static void blur(std::vector<double>& img, int w, int h, double sigma) {
        calibration::gaussianBlur(img, w, h, sigma);
    }

    SimCameraParams mParams;
    std::vector<glm::dvec2> mSamples;
};

} // namespace speculum::test

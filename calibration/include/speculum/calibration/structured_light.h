#pragma once
// Projector-to-camera correspondences by structured light: Gray-code stripes (with inverses)
// give each camera pixel the projector column/row coarsely and robustly, an N-step phase-shift
// sinusoid refines it to a fraction of a projector pixel.
//
// Coordinates: projector pixel i covers [i, i + 1) (its centre is i + 0.5); a decoded position
// is continuous in that frame. Result pixel (u, v) refers to the camera pixel centre
// (u + 0.5, v + 0.5). Captures are linear camera DN (0..255 after 8-bit quantisation); a
// non-linear camera must be linearised first (the phase assumes a linear response).
//
// Thread use: all functions are pure; call them from any thread.

#include "speculum/common/expected.h"
#include "speculum/common/image.h"
#include "speculum/display/pattern.h"

#include <glm/glm.hpp>

#include <cstdint>
#include <vector>

namespace speculum::calibration {

struct DecodeOptions {
    // White - black below this (DN) is not lit by the projector well enough to decode: with
    // ~1 DN of camera noise a pattern/inverse difference under 8 DN has < 4 sigma of margin.
    double minContrast = 8.0;
    // A white capture at or above this (DN) is clipped; the phase is then biased by the
    // clipped harmonics, so the pixel is flagged Saturated (coordinates still reported).
    double saturationLevel = 254.0;
    // A Gray bit is "strong" when |pattern - inverse| >= bitMargin * (white - black); weaker
    // bits are near a stripe edge (or blurred away) and only take part as soft votes.
    double bitMargin = 0.2;
    // Gray planes whose stripes are narrower than this many camera pixels are ignored: at
    // that width defocus and the camera's own sampling leave them unreadable or aliased.
    double minStripeWidth = 2.0;
    // Projector pixels per camera pixel, per axis, for that stripe test. <= 0: estimated per
    // camera pixel from the local spatial frequency of the phase.
    double projectorPixelsPerCameraPixel = 0.0;
    // Lower bound on the camera noise (DN) used to predict the phase error. The actual noise
    // is estimated from the phase-fit residuals; the floor covers 8-bit quantisation
    // (0.29 DN) with margin, so a perfectly clean synthetic capture is not over-trusted.
    double noiseFloor = 0.5;
    // A pixel whose predicted coordinate standard deviation (from noise and modulation)
    // exceeds this (projector px) is LowContrast: 0.15 puts a 1 px error beyond 6 sigma.
    double maxCoordinateStdDev = 0.15;
    // Phase modulation (fringe amplitude over half the white - black range) below this is
    // LowContrast: the fringe is washed out by defocus, mixed pixels or inter-reflection.
    double minModulation = 0.25;
    // Pixels lit less than this fraction of the brightest white - black within
    // partialLitRadius camera px are mixed pixels (the projector's edge, an occlusion
    // boundary, blurred into the pixel): their fringe is truncated on one side, which pulls
    // the phase inwards by up to a pixel, so they are LowContrast. 0.9 is reached ~1.3 blur
    // sigmas inside an edge, where the remaining pull is a few hundredths of a pixel.
    double partialLitFraction = 0.9;
    // Should cover ~2 defocus sigmas plus a projector pixel's footprint.
    int partialLitRadius = 5;
    // The finest Gray planes of each axis that were not shown (0..log2(phase period)): the
    // decoder ignores them, as if their captures were absent. Planes below period / 4 add
    // nothing the phase lacks and are ignored anyway; the two above resolve period borders.
    // speculum-bench-calibration measures what dropping them costs.
    int droppedGrayPlanes = 0;
};

enum class CorrespondenceFlag : std::uint8_t {
    Valid,
    LowContrast,  // not (enough) lit, washed-out fringe, or too noisy for the phase
    Saturated,    // white capture clipped
    Inconsistent, // Gray code and phase disagree (or cannot be reconciled unambiguously)
};

const char* toString(CorrespondenceFlag flag);

struct Correspondence {
    glm::dvec2 projector{0.0}; // best estimate, also for flagged pixels (NaN if none)
    float confidence = 0.0f;   // in [0, 1]; 0 unless flag == Valid
    CorrespondenceFlag flag = CorrespondenceFlag::LowContrast;
    glm::dvec2 stdDev{0.0}; // predicted standard deviation of projector x, y (projector px)
};

struct CorrespondenceMap {
    int width = 0;
    int height = 0;
    std::vector<Correspondence> pixels; // row-major camera pixels
    double noiseSigma = 0.0;            // camera noise (DN) the decoder used

    const Correspondence& at(int x, int y) const {
        return pixels[static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)];
    }
};

// Decodes captures taken in display::PatternLayout order. Fails on a wrong frame count, frames of
// different or empty size, or non-finite pixels.
Expected<CorrespondenceMap> decodeStructuredLight(const display::PatternConfig& config,
                                                  const std::vector<GreyImage>& captures,
                                                  const DecodeOptions& options = {});

} // namespace speculum::calibration

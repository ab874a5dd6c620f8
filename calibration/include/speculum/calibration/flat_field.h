#pragma once
// The calibration camera's flat field: its gain per pixel (lens fall-off, vignetting), which
// photometric calibration divides out of every capture (PhotometricOptions::cameraFlatField)
// so that the camera's own fall-off is not taken for the wall's. Measured once per camera,
// lens, zoom and aperture, like its geometric model: images of a target that is uniformly lit
// across the whole view (a diffuser held over the lens against an evenly lit surface, or an
// evenly lit white card filling the frame), linearised by the camera's response, averaged in
// blocks and smoothed: a lens's fall-off is smooth, the images' noise and 8-bit steps are not.

#include "speculum/common/expected.h"
#include "speculum/common/image.h"

#include <filesystem>
#include <vector>

namespace speculum::calibration {

struct FlatFieldOptions {
    // Pixels are averaged in blocks of this many pixels a side (the noise, the 8-bit steps) ...
    int blockPx = 2;
    // ... and the blocks smoothed by a Gaussian of this sigma, in blocks (dust, texture), then
    // interpolated bilinearly to every pixel. No model of the lens is assumed: a fisheye's
    // fall-off is not a low-order polynomial near its rim.
    double smoothBlocks = 1.0;
};

struct FlatFieldFit {
    int width = 0;
    int height = 0;
    std::vector<double> gain; // per camera pixel, row-major, in (0, 1], 1 at the brightest
    double rmsResidual = 0.0; // blocks against their smoothed value (relative), over those used
    double minGain = 1.0;     // the darkest fitted gain over the pixels used
    long usedPixels = 0;      // pixels neither saturated nor dark
};

// Fits the flat field to `images` (DN, 0..255, all of the camera's size; averaged), whose DN
// are linearised as 255 (DN / 255)^cameraGamma (the response photometry measured). Pixels at
// 254 DN or more (saturated) or under 10 % of the brightest block (outside the image circle,
// the diffuser's edge) are left out. Errors name fitCameraFlatField: no image, sizes that
// differ, a target mostly saturated or too dark to fit.
Expected<FlatFieldFit> fitCameraFlatField(const std::vector<GreyImage>& images, double cameraGamma,
                                          const FlatFieldOptions& options = {});

// Reads a flat-field image (8- or 16-bit PNG or TIFF, grey or colour: the channels' mean; a
// 16-bit file holds DN x 257, as writeColourCapture writes captures) of a camera of
// `width` x `height` and fits it. Errors name loadCameraFlatField: a missing or unreadable
// file, another size than the camera's, and the fit's.
Expected<FlatFieldFit> loadCameraFlatField(const std::filesystem::path& file, int width, int height,
                                           double cameraGamma,
                                           const FlatFieldOptions& options = {});

} // namespace speculum::calibration

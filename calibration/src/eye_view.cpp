#include "speculum/calibration/eye_view.h"

#include "speculum/common/check.h"
#include "speculum/common/dome.h"
#include "speculum/common/projector.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <string>
#include <cmath>
#include <limits>
#include <numbers>

namespace speculum::calibration {

SimRig viewerRig(const SimRig& rig, const WallConfig& wall, const display::ViewerCamera& camera) {
    SimRig out = rig;
    out.camera = rig.planar ? makePlanarSimCamera(wall, camera.width, camera.height, camera.fovDeg)
                            : display::makeViewerCamera(rig.dome, wall.eye, camera);
    return out;
}

SimRig idealRig(const WallConfig& wall, const display::ViewerCamera& camera) {
    const bool planar = wall.screenType == ScreenType::Planar;
    const DomeModel dome =
        makeDomeModel(wall); // a planar wall: its unused [screen.dome], as parseRig
    std::vector<ProjectorModel> nominal;
    if (planar) {
        for (int id = 0; id < wall.nodeCount(); ++id) {
            nominal.push_back(nominalPlanarProjector(wall, id));
        }
    } else {
        nominal = nominalDomeProjectors(wall, dome);
    }
    // The camera is replaced at once; nominal[0] only fills the slot.
    SimRig rig{dome, nominal, nominal, nominal.front(), RigEffects{}, 1, {}, std::nullopt};
    if (planar) {
        rig.planar = wall.planar;
    }
    return viewerRig(rig, wall, camera);
}

RigEffects geometricEffects(const RigEffects& effects) {
    RigEffects out;
    out.poseError = effects.poseError;
    out.lensDistortion = effects.lensDistortion;
    out.projectorGamma = effects.projectorGamma;
    out.projectorBlack = effects.projectorBlack;
    out.projectorWhite = effects.projectorWhite;
    out.projectorCrosstalk = effects.projectorCrosstalk;
    out.projectorVignetting = effects.projectorVignetting;
    return out;
}

ImageRGBF renderCameraViewRgb(const SimRig& rig, const SimMapping& mapping,
                              const std::vector<ImageRGBF>& projectorImages, int frameIndex) {
    return renderCameraViewRgb(rig, mapping, projectorImages, frameIndex, 1.0);
}

ImageRGBF renderCameraViewRgb(const SimRig& rig, const SimMapping& mapping,
                              const std::vector<ImageRGBF>& projectorImagesIn, int frameIndex,
                              double exposureScale) {
    // Projector photometry mixes channels (crosstalk), so it runs here in colour, once.
    std::vector<ImageRGBF> lit;
    if (!rig.photometry.empty()) {
        for (size_t j = 0; j < projectorImagesIn.size(); ++j) {
            lit.push_back(projectorLight(rig, static_cast<int>(j), projectorImagesIn[j]));
        }
    }
    const std::vector<ImageRGBF>& projectorImages = lit.empty() ? projectorImagesIn : lit;
    SPECULUM_CHECK(projectorImages.size() == rig.trueProjectors.size())
        << "renderCameraViewRgb: " << projectorImages.size() << " images for "
        << rig.trueProjectors.size() << " projectors";
    std::vector<GreyImage> channel(projectorImages.size());
    for (size_t j = 0; j < projectorImages.size(); ++j) {
        const ImageRGBF& img = projectorImages[j];
        SPECULUM_CHECK(img.width >= 0 && img.height >= 0 &&
                       img.pixels.size() ==
                           static_cast<size_t>(img.width) * static_cast<size_t>(img.height) * 3)
            << "renderCameraViewRgb: image " << j << " has " << img.pixels.size() << " values for "
            << img.width << "x" << img.height << " RGB";
        // renderCameraView checks each image against its projector's size.
        channel[j] = GreyImage{
            img.width, img.height,
            std::vector<float>(static_cast<size_t>(img.width) * static_cast<size_t>(img.height))};
    }
    const int w = rig.camera.intrinsics().width;
    const int h = rig.camera.intrinsics().height;
    ImageRGBF out{w, h, std::vector<float>(static_cast<size_t>(w) * static_cast<size_t>(h) * 3)};
    for (size_t c = 0; c < 3; ++c) {
        for (size_t j = 0; j < projectorImages.size(); ++j) {
            const std::vector<float>& src = projectorImages[j].pixels;
            std::vector<float>& dst = channel[j].pixels;
            for (size_t k = 0; k < dst.size(); ++k) {
                dst[k] = src[k * 3 + c];
            }
        }
        // Same frame index for every channel: see the header.
        const GreyImage view =
            renderCameraView(rig, mapping, channel, frameIndex, exposureScale, false);
        for (size_t k = 0; k < view.pixels.size(); ++k) {
            out.pixels[k * 3 + c] = view.pixels[k];
        }
    }
    return out;
}

} // namespace speculum::calibration

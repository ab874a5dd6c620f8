#pragma once
// A projector's image on its screen as the geometric calibration fitted it: which screen point
// (rig space, metres) each pixel lights and which pixel lights a screen point. Photometric
// calibration (photometric.h) measures blend distances, coverage and each pixel's light through
// it, so the dome (a ProjectorModel and the DomeModel, DomeScreenImage) and a planar wall (a
// homography plus residual polynomial, PlanarScreenImage in planar_fit.h) share one pipeline.
//
// Thread use: immutable after construction; share between threads freely.

#include "speculum/common/dome.h"
#include "speculum/common/projector.h"

#include <glm/glm.hpp>

#include <memory>
#include <utility>
#include <optional>
#include <vector>

namespace speculum::calibration {

class ScreenImage {
public:
    virtual ~ScreenImage() = default;
    // The projector's image size in pixels (ProjectorModel's convention: centres at integers,
    // the image spans [-0.5, width - 0.5] x [-0.5, height - 0.5]).
    virtual int width() const = 0;
    virtual int height() const = 0;
    // The screen point `pixel` lights; nullopt where its light leaves the screen or the model
    // has no answer for it.
    virtual std::optional<glm::dvec3> screenPoint(const glm::dvec2& pixel) const = 0;
    // The pixel that lights screen point `point`, not clipped to the image (see contains);
    // nullopt where the model cannot say.
    virtual std::optional<glm::dvec2> pixelOf(const glm::dvec3& point) const = 0;
    // Inside the image rectangle.
    bool contains(const glm::dvec2& pixel) const {
        return pixel.x >= -0.5 && pixel.y >= -0.5 && pixel.x <= width() - 0.5 &&
               pixel.y <= height() - 0.5;
    }
};

// Every projector of a wall, in tile order.
using ScreenImages = std::vector<std::shared_ptr<const ScreenImage>>;

// A projector model on the dome: ProjectorModel::screenPoint and project.
class DomeScreenImage : public ScreenImage {
public:
    DomeScreenImage(ProjectorModel projector, const DomeModel& dome)
        : mProjector(std::move(projector)), mDome(dome) {}
    int width() const override { return mProjector.intrinsics().width; }
    int height() const override { return mProjector.intrinsics().height; }
    std::optional<glm::dvec3> screenPoint(const glm::dvec2& pixel) const override {
        return mProjector.screenPoint(mDome, pixel);
    }
    std::optional<glm::dvec2> pixelOf(const glm::dvec3& point) const override {
        return mProjector.project(point);
    }

private:
    ProjectorModel mProjector;
    DomeModel mDome;
};

inline ScreenImages domeScreenImages(const std::vector<ProjectorModel>& projectors,
                                     const DomeModel& dome) {
    ScreenImages out;
    for (const ProjectorModel& p : projectors) {
        out.push_back(std::make_shared<DomeScreenImage>(p, dome));
    }
    return out;
}

} // namespace speculum::calibration

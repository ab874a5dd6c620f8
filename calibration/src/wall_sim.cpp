#include "speculum/common/bounded_read.h"
#include "speculum/calibration/wall_sim.h"

#include "speculum/common/check.h"
#include "speculum/common/toml_reader.h"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>

namespace speculum::calibration {

namespace {

// Independent random streams per purpose and projector, so switching one effect on or off does
// not change what the others draw.
enum class Stream : std::uint64_t { Pose = 1, Lens = 2, Noise = 3, Photometry = 4 };

std::uint64_t splitmix64(std::uint64_t x) {
    x += 0x9e3779b97f4a7c15ull;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
    return x ^ (x >> 31);
}

// Portable draws: std::normal_distribution's algorithm differs between standard libraries.
class Rng {
public:
    Rng(std::uint64_t seed, Stream stream, std::uint64_t index)
        : mEngine(splitmix64(splitmix64(seed ^ splitmix64(static_cast<std::uint64_t>(stream))) ^
                             index)) {}

    // (0, 1]: never 0, so log() below is finite.
    double uniform() { return (static_cast<double>(mEngine() >> 11) + 1.0) * 0x1.0p-53; }

    double normal() {
        if (mHaveSpare) {
            mHaveSpare = false;
            return mSpare;
        }
        const double r = std::sqrt(-2.0 * std::log(uniform()));
        const double a = 2.0 * std::numbers::pi * uniform();
        mSpare = r * std::sin(a);
        mHaveSpare = true;
        return r * std::cos(a);
    }

private:
    std::mt19937_64 mEngine;
    double mSpare = 0.0;
    bool mHaveSpare = false;
};

// Rodrigues: rotation by |w| radians about w.
glm::dmat3 rotationFromVector(const glm::dvec3& w) {
    const double angle = glm::length(w);
    if (angle == 0.0) {
        return glm::dmat3(1.0);
    }
    const glm::dvec3 k = w / angle;
    const glm::dmat3 kx(0.0, k.z, -k.y, -k.z, 0.0, k.x, k.y, -k.x, 0.0); // column-major
    return glm::dmat3(1.0) + std::sin(angle) * kx + (1.0 - std::cos(angle)) * (kx * kx);
}

// A present effect needs every key: half a table is more likely a typo than a wish for a
// default.
Status effectKey(TomlTable& t, std::string_view key, double& out, TomlRange range) {
    if (t.present() && !t.has(key)) {
        return t.error(t.keyName(key) + " is missing (an effect's table needs all its keys)");
    }
    return t.getNumber(key, out, range, TomlNeed::Required);
}

// The effect's table, its keys checked before any is read; absent reads as !present().
Expected<TomlTable> effectTable(TomlTable& effects, std::string_view name,
                                std::initializer_list<std::string_view> keys) {
    Expected<TomlTable> t = effects.table(name);
    if (t) {
        SPECULUM_TRY(t->allowOnly(keys));
    }
    return t;
}

// An effect described by one number: on (with that number) when its table is present.
template <typename Effect>
Status oneKeyEffect(TomlTable& effects, std::string_view name, std::string_view key,
                    TomlRange range, double Effect::*field, std::optional<Effect>& out) {
    Expected<TomlTable> section = effectTable(effects, name, {key});
    SPECULUM_TRY(section);
    if (section->present()) {
        Effect v;
        SPECULUM_TRY(effectKey(*section, key, v.*field, range));
        out = v;
    }
    return {};
}

// Larger camera sizes are typos: the per-pixel mapping alone would take gigabytes.
constexpr int kMaxCameraSize = 16384;

struct CameraSettings {
    int width = 1024;
    int height = 1024;
    double fovDeg = 150.0;
};

Expected<SimRig> parseRoot(TomlTable& root, const WallConfig& wall, double cameraScale) {
    const bool planar = wall.screenType == ScreenType::Planar;
    SPECULUM_TRY(root.allowOnly({"rig", "camera", "effects"}));

    std::int64_t seedValue = 1;
    Expected<TomlTable> rigTable = root.table("rig");
    SPECULUM_TRY(rigTable);
    SPECULUM_TRY(rigTable->allowOnly({"seed"}));
    SPECULUM_TRY(
        rigTable->getInt64("seed", seedValue, 0, std::numeric_limits<std::int64_t>::max()));
    const auto seed = static_cast<std::uint64_t>(seedValue);

    CameraSettings cam;
    Expected<TomlTable> camTable = root.table("camera");
    SPECULUM_TRY(camTable);
    SPECULUM_TRY(camTable->allowOnly({"width", "height", "fov_deg"}));
    SPECULUM_TRY(camTable->getInt("width", cam.width, 1, kMaxCameraSize));
    SPECULUM_TRY(camTable->getInt("height", cam.height, 1, kMaxCameraSize));
    // Beyond ~170 deg a pinhole's tan() makes the model useless at the border.
    SPECULUM_TRY(camTable->getNumber("fov_deg", cam.fovDeg, TomlRange::closed(1.0, 170.0)));
    SPECULUM_CHECK(cameraScale > 0.0) << "SimRig::parse: camera scale " << cameraScale;
    if (cameraScale != 1.0) {
        cam.width =
            std::clamp(static_cast<int>(std::lround(cam.width * cameraScale)), 1, kMaxCameraSize);
        cam.height =
            std::clamp(static_cast<int>(std::lround(cam.height * cameraScale)), 1, kMaxCameraSize);
    }

    RigEffects fx;
    Expected<TomlTable> effects = root.table("effects");
    SPECULUM_TRY(effects);
    TomlTable& e = effects.value();
    SPECULUM_TRY(e.allowOnly({"pose_error", "lens_distortion", "defocus", "vignetting",
                              "camera_noise", "exposure", "interreflection", "projector_gamma",
                              "projector_black", "projector_white", "projector_crosstalk",
                              "projector_vignetting", "camera_response"}));
    Expected<TomlTable> section = effectTable(e, "pose_error", {"rotation_deg", "translation_m"});
    SPECULUM_TRY(section);
    if (section->present()) {
        // Larger errors are not "calibration errors" any more but a different rig.
        RigEffects::PoseError v;
        SPECULUM_TRY(
            effectKey(*section, "rotation_deg", v.rotationDeg, TomlRange::closed(0.0, 10.0)));
        SPECULUM_TRY(effectKey(*section, "translation_m", v.translationM,
                               TomlRange::closed(0.0, 0.1 * wall.dome.radius)));
        fx.poseError = v;
    }
    section = effectTable(e, "lens_distortion", {"k1", "k2"});
    SPECULUM_TRY(section);
    if (section->present()) {
        RigEffects::LensDistortion v;
        SPECULUM_TRY(effectKey(*section, "k1", v.k1, TomlRange::closed(-1.0, 1.0)));
        SPECULUM_TRY(effectKey(*section, "k2", v.k2, TomlRange::closed(-1.0, 1.0)));
        fx.lensDistortion = v;
    }
    // Below 1: a bounce that returns all the light would never converge.
    SPECULUM_TRY(oneKeyEffect(e, "interreflection", "factor", TomlRange::aboveTo(0.0, 0.99),
                              &RigEffects::Interreflection::factor, fx.interreflection));
    if (planar && fx.interreflection) {
        // The integrating-sphere bounce is the dome's; a flat screen sends its light away.
        return root.error("effects.interreflection needs a dome wall (screen.type = \"dome\")");
    }
    SPECULUM_TRY(oneKeyEffect(e, "vignetting", "strength", TomlRange::aboveTo(0.0, 1.0),
                              &RigEffects::Vignetting::strength, fx.vignetting));
    // The kernel is 8 sigma wide; more than 50 px is a lens cap, not a defocus.
    SPECULUM_TRY(oneKeyEffect(e, "defocus", "sigma_px", TomlRange::aboveTo(0.0, 50.0),
                              &RigEffects::Defocus::sigmaPx, fx.defocus));
    SPECULUM_TRY(oneKeyEffect(e, "camera_noise", "sigma_dn", TomlRange::aboveTo(0.0, 255.0),
                              &RigEffects::CameraNoise::sigmaDn, fx.cameraNoise));
    SPECULUM_TRY(oneKeyEffect(e, "exposure", "gain", TomlRange::aboveTo(0.0, 100.0),
                              &RigEffects::Exposure::gain, fx.exposure));

    // Ranges: what real projectors span (the colour issue's 1.8-2.6 gamma, 0.1-0.5 % black,
    // +-20 % white), widened a little; beyond them it is a broken projector, not a calibration.
    section = effectTable(e, "projector_gamma", {"min", "max"});
    SPECULUM_TRY(section);
    if (section->present()) {
        RigEffects::ProjectorGamma v;
        SPECULUM_TRY(effectKey(*section, "min", v.min, TomlRange::closed(1.0, 3.5)));
        SPECULUM_TRY(effectKey(*section, "max", v.max, TomlRange::closed(1.0, 3.5)));
        if (v.max < v.min) {
            return section->error("max must be >= min");
        }
        fx.projectorGamma = v;
    }
    section = effectTable(e, "projector_black", {"min", "max"});
    SPECULUM_TRY(section);
    if (section->present()) {
        RigEffects::ProjectorBlack v;
        SPECULUM_TRY(effectKey(*section, "min", v.min, TomlRange::closed(0.0, 0.05)));
        SPECULUM_TRY(effectKey(*section, "max", v.max, TomlRange::closed(0.0, 0.05)));
        if (v.max < v.min) {
            return section->error("max must be >= min");
        }
        fx.projectorBlack = v;
    }
    SPECULUM_TRY(oneKeyEffect(e, "projector_white", "spread", TomlRange::closed(0.0, 0.5),
                              &RigEffects::ProjectorWhite::spread, fx.projectorWhite));
    SPECULUM_TRY(oneKeyEffect(e, "projector_crosstalk", "amount", TomlRange::closed(0.0, 0.3),
                              &RigEffects::ProjectorCrosstalk::amount, fx.projectorCrosstalk));
    SPECULUM_TRY(oneKeyEffect(e, "projector_vignetting", "strength", TomlRange::aboveTo(0.0, 1.0),
                              &RigEffects::ProjectorVignetting::strength, fx.projectorVignetting));
    SPECULUM_TRY(oneKeyEffect(e, "camera_response", "gamma", TomlRange::closed(0.3, 3.0),
                              &RigEffects::CameraResponse::gamma, fx.cameraResponse));

    const DomeModel dome = makeDomeModel(wall);
    std::vector<ProjectorPhotometry> photometry;
    std::vector<ProjectorModel> nominal;
    std::vector<ProjectorModel> truth;
    for (int id = 0; id < wall.nodeCount(); ++id) {
        const ProjectorModel n =
            planar ? nominalPlanarProjector(wall, id) : nominalDomeProjector(wall, dome, id);
        nominal.push_back(n);
        Pose pose = n.pose();
        Distortion dist = n.distortion();
        if (fx.poseError) {
            Rng rng(seed, Stream::Pose, static_cast<std::uint64_t>(id));
            const double s = fx.poseError->rotationDeg * std::numbers::pi / 180.0;
            const glm::dvec3 w(s * rng.normal(), s * rng.normal(), s * rng.normal());
            // The rotation error is about the projector's own axes, hence applied after the
            // world -> camera rotation.
            pose.rotation = rotationFromVector(w) * pose.rotation;
            const double t = fx.poseError->translationM;
            pose.position += glm::dvec3(t * rng.normal(), t * rng.normal(), t * rng.normal());
            // Projection from outside the sphere breaks the dome model's ray intersection.
            if (!planar && glm::length(pose.position - dome.center) >= 0.95 * dome.radius) {
                return root.error("effects.pose_error.translation_m = " + formatShortest(t) +
                                  " moves projector " + std::to_string(id) +
                                  " (nearly) out of the dome");
            }
        }
        if (fx.lensDistortion) {
            Rng rng(seed, Stream::Lens, static_cast<std::uint64_t>(id));
            dist.k1 = fx.lensDistortion->k1 * (0.5 + rng.uniform());
            dist.k2 = fx.lensDistortion->k2 * (0.5 + rng.uniform());
            // Every image corner must still have a ray, or the projector's image would fold.
            const Intrinsics& in = n.intrinsics();
            for (const glm::dvec2 c :
                 {glm::dvec2(-0.5, -0.5), glm::dvec2(in.width - 0.5, -0.5),
                  glm::dvec2(-0.5, in.height - 0.5), glm::dvec2(in.width - 0.5, in.height - 0.5)}) {
                const glm::dvec2 xd((c.x - in.cx) / in.fx, (c.y - in.cy) / in.fy);
                if (!undistort(xd, dist)) {
                    return root.error(
                        "effects.lens_distortion.k1 = " + formatShortest(fx.lensDistortion->k1) +
                        ", k2 = " + formatShortest(fx.lensDistortion->k2) + " fold projector " +
                        std::to_string(id) + "'s lens model inside its image");
                }
            }
        }
        truth.emplace_back(n.intrinsics(), dist, pose);
        if (fx.projectorPhotometry()) {
            Rng rng(seed, Stream::Photometry, static_cast<std::uint64_t>(id));
            // Drawn in a fixed order whichever effects are on, so switching one on does not
            // change what the others draw.
            ProjectorPhotometry ph;
            glm::dvec3 white(1.0);
            glm::dmat3 cross(1.0);
            for (int c = 0; c < 3; ++c) {
                const double ug = rng.uniform(), uw = rng.uniform();
                if (fx.projectorGamma) {
                    ph.gamma[c] = fx.projectorGamma->min +
                                  (fx.projectorGamma->max - fx.projectorGamma->min) * ug;
                }
                if (fx.projectorWhite) {
                    white[c] = 1.0 + fx.projectorWhite->spread * (2.0 * uw - 1.0);
                }
                for (int r = 0; r < 3; ++r) {
                    const double ux = rng.uniform();
                    if (r != c && fx.projectorCrosstalk) {
                        cross[c][r] = fx.projectorCrosstalk->amount * ux;
                    }
                }
            }
            const double ub = rng.uniform();
            ph.srgbResponse = !fx.projectorGamma;
            if (fx.projectorBlack) {
                ph.black =
                    fx.projectorBlack->min + (fx.projectorBlack->max - fx.projectorBlack->min) * ub;
            }
            // Crosstalk spreads a channel's light over the others; white scales each channel.
            for (int c = 0; c < 3; ++c) {
                ph.primaries[c] = cross[c] * white[c];
            }
            ph.vignetting = fx.projectorVignetting ? fx.projectorVignetting->strength : 0.0;
            photometry.push_back(ph);
        }
    }
    return SimRig{dome,
                  std::move(truth),
                  std::move(nominal),
                  planar ? makePlanarSimCamera(wall, cam.width, cam.height, cam.fovDeg)
                         : makeSimCamera(dome, cam.width, cam.height, cam.fovDeg),
                  fx,
                  seed,
                  std::move(photometry),
                  planar ? std::optional<PlanarScreen>(wall.planar) : std::nullopt};
}

} // namespace

double bilinear(const GreyImage& img, const glm::dvec2& p) {
    return bilinearBlackOutside(img.pixels, img.width, img.height, 1, 0, p.x, p.y);
}

void gaussianBlur(std::vector<double>& img, int w, int h, double sigma) {
    SPECULUM_CHECK(w >= 1 && h >= 1 &&
                   img.size() == static_cast<size_t>(w) * static_cast<size_t>(h))
        << "gaussianBlur: " << img.size() << " pixels for a " << w << "x" << h << " image";
    SPECULUM_CHECK(sigma > 0.0 && std::isfinite(sigma)) << "gaussianBlur: sigma " << sigma;
    // 4 sigma each side leaves < 1e-4 of the weight out. Given explicitly: from sigma alone
    // OpenCV would round 4 sigma to the nearest pixel instead of up.
    const int r = static_cast<int>(std::ceil(4.0 * sigma));
    std::vector<double> out(img.size());
    const cv::Mat src(h, w, CV_64F, img.data());
    cv::Mat dst(h, w, CV_64F, out.data());
    // For double images OpenCV computes the kernel and the sums in double; a replicated border
    // is a tap clamped at the border.
    cv::GaussianBlur(src, dst, cv::Size(2 * r + 1, 2 * r + 1), sigma, sigma, cv::BORDER_REPLICATE);
    img.swap(out);
}

std::vector<std::string> RigEffects::enabled() const {
    std::vector<std::string> names;
    auto add = [&names](bool on, const char* name) {
        if (on) {
            names.emplace_back(name);
        }
    };
    add(poseError.has_value(), "pose_error");
    add(lensDistortion.has_value(), "lens_distortion");
    add(interreflection.has_value(), "interreflection");
    add(vignetting.has_value(), "vignetting");
    add(defocus.has_value(), "defocus");
    add(cameraNoise.has_value(), "camera_noise");
    add(exposure.has_value(), "exposure");
    add(projectorGamma.has_value(), "projector_gamma");
    add(projectorBlack.has_value(), "projector_black");
    add(projectorWhite.has_value(), "projector_white");
    add(projectorCrosstalk.has_value(), "projector_crosstalk");
    add(projectorVignetting.has_value(), "projector_vignetting");
    add(cameraResponse.has_value(), "camera_response");
    return names;
}

namespace {

// The planar screen's frame: right, up (orthonormal, in the plane) and the normal.
struct PlaneFrame {
    glm::dvec3 right, up, normal, topLeft;
};

PlaneFrame planeFrame(const PlanarScreen& s) {
    PlaneFrame f;
    f.normal = glm::normalize(s.normal);
    // As planarPixelRect: `up` projected onto the plane.
    f.right = glm::normalize(glm::cross(s.up, f.normal));
    f.up = glm::cross(f.normal, f.right);
    f.topLeft = s.center - 0.5 * s.width * f.right + 0.5 * s.height * f.up;
    return f;
}

// Camera-style pose at `position` looking along `forward`, image up along `up`.
glm::dmat3 lookRotation(const glm::dvec3& forward, const glm::dvec3& up) {
    const glm::dvec3 z = glm::normalize(forward);
    const glm::dvec3 x = glm::normalize(glm::cross(z, up));
    const glm::dvec3 y = glm::cross(z, x);
    return glm::transpose(glm::dmat3(x, y, z)); // rows x, y, z
}

} // namespace

std::optional<glm::dvec3> planarScreenPoint(const PlanarScreen& screen, const Ray& ray) {
    const PlaneFrame f = planeFrame(screen);
    const double denom = glm::dot(ray.direction, f.normal);
    // A ray grazing the plane closer than 1e-12 has no useful intersection.
    constexpr double kParallel = 1e-12;
    if (std::abs(denom) < kParallel) {
        return std::nullopt;
    }
    const double t = glm::dot(screen.center - ray.origin, f.normal) / denom;
    if (!(t > 0.0)) {
        return std::nullopt;
    }
    const glm::dvec3 p = ray.origin + t * ray.direction;
    const glm::dvec3 d = p - screen.center;
    // 1e-9 of the size, as DomeModel::onScreen's rim: points computed on the edge itself count.
    constexpr double kEdge = 1e-9;
    if (std::abs(glm::dot(d, f.right)) > 0.5 * screen.width * (1.0 + kEdge) ||
        std::abs(glm::dot(d, f.up)) > 0.5 * screen.height * (1.0 + kEdge)) {
        return std::nullopt;
    }
    return p;
}

glm::dvec2 planarWallPixel(const WallConfig& wall, const glm::dvec3& point) {
    const PlaneFrame f = planeFrame(wall.planar);
    const glm::dvec3 d = point - f.topLeft;
    return glm::dvec2(glm::dot(d, f.right) * wall.totalWidth() / wall.planar.width,
                      -glm::dot(d, f.up) * wall.totalHeight() / wall.planar.height);
}

glm::dvec3 planarWallPoint(const WallConfig& wall, const glm::dvec2& wallPixel) {
    const PlaneFrame f = planeFrame(wall.planar);
    return f.topLeft + wallPixel.x * wall.planar.width / wall.totalWidth() * f.right -
           wallPixel.y * wall.planar.height / wall.totalHeight() * f.up;
}

ProjectorModel nominalPlanarProjector(const WallConfig& wall, int tileId) {
    SPECULUM_CHECK(wall.screenType == ScreenType::Planar && tileId >= 0 &&
                   tileId < wall.nodeCount())
        << "nominalPlanarProjector: tile " << tileId << " of a " << wall.nodeCount()
        << "-tile wall (planar walls only)";
    const PlaneFrame f = planeFrame(wall.planar);
    const PixelRect r = wall.tileRect(tileId);
    const double mx = wall.planar.width / wall.totalWidth();
    const double my = wall.planar.height / wall.totalHeight();
    const glm::dvec3 centre =
        f.topLeft + (r.x + 0.5 * r.width) * mx * f.right - (r.y + 0.5 * r.height) * my * f.up;
    // A 1.5 throw ratio: an ordinary short-throw-free projector lens.
    constexpr double kThrowRatio = 1.5;
    const double distance = kThrowRatio * r.width * mx;
    Intrinsics in;
    in.width = wall.tileWidth;
    in.height = wall.tileHeight;
    in.fx = wall.tileWidth * distance / (r.width * mx);
    in.fy = wall.tileHeight * distance / (r.height * my);
    in.cx = 0.5 * (wall.tileWidth - 1);
    in.cy = 0.5 * (wall.tileHeight - 1);
    return ProjectorModel(in, Distortion{},
                          Pose{lookRotation(-f.normal, f.up), centre + distance * f.normal});
}

ProjectorModel makePlanarSimCamera(const WallConfig& wall, int width, int height, double fovDeg) {
    Intrinsics in;
    in.width = width;
    in.height = height;
    in.fx = in.fy = 0.5 * width / std::tan(0.5 * fovDeg * std::numbers::pi / 180.0);
    in.cx = 0.5 * (width - 1);
    in.cy = 0.5 * (height - 1);
    const PlaneFrame f = planeFrame(wall.planar);
    return ProjectorModel(in, Distortion{},
                          Pose{lookRotation(wall.planar.center - wall.eye, f.up), wall.eye});
}

ProjectorModel makeSimCamera(const DomeModel& dome, int width, int height, double fovDeg) {
    return display::makeWideCamera(dome, dome.center, width, height, fovDeg, 0.0,
                                   0.25 * std::numbers::pi);
}

Expected<SimRig> parseRig(const std::string& tomlText, const std::string& origin,
                          const WallConfig& wall, double cameraScale) {
    Expected<TomlTable> root = TomlTable::parse(tomlText, "SimRig::parse", origin);
    if (!root) {
        return root.error();
    }
    return parseRoot(root.value(), wall, cameraScale);
}

Expected<SimRig> loadRig(const std::filesystem::path& file, const WallConfig& wall,
                         double cameraScale) {
    // A rig file is a few dozen lines of TOML.
    Expected<std::string> text = readFileBounded(file, kMiB, "SimRig::load", "rig file");
    SPECULUM_TRY(text);
    return parseRig(*text, file.string(), wall, cameraScale);
}

namespace {

// display::buildDomeViewMapping for the planar screen.
display::DomeViewMapping buildPlanarViewMapping(const SimRig& rig) {
    const Intrinsics& ci = rig.camera.intrinsics();
    display::DomeViewMapping m;
    m.cameraWidth = ci.width;
    m.cameraHeight = ci.height;
    m.projectorCount = static_cast<int>(rig.trueProjectors.size());
    const size_t n = static_cast<size_t>(ci.width) * static_cast<size_t>(ci.height);
    m.domePoints.assign(n, glm::dvec3(std::numeric_limits<double>::quiet_NaN()));
    m.tapStart.reserve(n + 1);
    m.tapStart.push_back(0);
    for (int v = 0; v < ci.height; ++v) {
        for (int u = 0; u < ci.width; ++u) {
            const size_t i =
                static_cast<size_t>(v) * static_cast<size_t>(ci.width) + static_cast<size_t>(u);
            Expected<Ray> ray = rig.camera.pixelRay(glm::dvec2(u, v));
            std::optional<glm::dvec3> point;
            if (ray) {
                point = planarScreenPoint(*rig.planar, *ray);
            }
            if (point) {
                m.domePoints[i] = *point;
                for (int j = 0; j < m.projectorCount; ++j) {
                    const ProjectorModel& proj = rig.trueProjectors[static_cast<size_t>(j)];
                    auto px = proj.project(*point);
                    if (px && proj.contains(*px)) {
                        m.taps.push_back({j, *px});
                    }
                }
            }
            m.tapStart.push_back(static_cast<std::uint32_t>(m.taps.size()));
        }
    }
    return m;
}

// Where the camera's or a projector's pixel meets the rig's screen.
std::optional<glm::dvec3> rigScreenPoint(const SimRig& rig, const ProjectorModel& model,
                                         const glm::dvec2& pixel) {
    if (!rig.planar) {
        return model.screenPoint(rig.dome, pixel);
    }
    Expected<Ray> ray = model.pixelRay(pixel);
    if (!ray) {
        return std::nullopt;
    }
    return planarScreenPoint(*rig.planar, *ray);
}

} // namespace

SimMapping buildSimMapping(const SimRig& rig) {
    SimMapping m;
    static_cast<display::DomeViewMapping&>(m) =
        rig.planar ? buildPlanarViewMapping(rig)
                   : display::buildDomeViewMapping(rig.dome, rig.camera, rig.trueProjectors);
    if (rig.effects.vignetting) {
        const Intrinsics& ci = rig.camera.intrinsics();
        m.vignetting.assign(m.domePoints.size(), 1.0);
        const glm::dvec3 axis = glm::transpose(rig.camera.pose().rotation)[2];
        for (int v = 0; v < ci.height; ++v) {
            for (int u = 0; u < ci.width; ++u) {
                Expected<Ray> ray = rig.camera.pixelRay(glm::dvec2(u, v));
                if (ray) {
                    const double c = std::max(0.0, glm::dot(ray->direction, axis));
                    m.vignetting[static_cast<size_t>(v) * static_cast<size_t>(ci.width) +
                                 static_cast<size_t>(u)] =
                        1.0 - rig.effects.vignetting->strength * (1.0 - c * c * c * c);
                }
            }
        }
    }
    if (rig.effects.interreflection) {
        for (const ProjectorModel& proj : rig.trueProjectors) {
            const Intrinsics& pi = proj.intrinsics();
            const int cw = pi.width + 1;
            std::vector<glm::dvec3> corners(static_cast<size_t>(cw) *
                                            static_cast<size_t>(pi.height + 1));
            std::vector<std::uint8_t> hit(corners.size(), 0);
            for (int y = 0; y <= pi.height; ++y) {
                for (int x = 0; x <= pi.width; ++x) {
                    const size_t k =
                        static_cast<size_t>(y) * static_cast<size_t>(cw) + static_cast<size_t>(x);
                    if (auto p = proj.screenPoint(rig.dome, glm::dvec2(x - 0.5, y - 0.5))) {
                        corners[k] = *p;
                        hit[k] = 1;
                    }
                }
            }
            std::vector<double> area(static_cast<size_t>(pi.width) *
                                     static_cast<size_t>(pi.height));
            for (int y = 0; y < pi.height; ++y) {
                for (int x = 0; x < pi.width; ++x) {
                    const size_t a =
                        static_cast<size_t>(y) * static_cast<size_t>(cw) + static_cast<size_t>(x);
                    const size_t b = a + 1;
                    const size_t c = a + static_cast<size_t>(cw);
                    const size_t d = c + 1;
                    if (hit[a] && hit[b] && hit[c] && hit[d]) {
                        // Quad area from its diagonals; pixels are tiny against the radius.
                        area[static_cast<size_t>(y) * static_cast<size_t>(pi.width) +
                             static_cast<size_t>(x)] =
                            0.5 * glm::length(
                                      glm::cross(corners[d] - corners[a], corners[c] - corners[b]));
                    }
                }
            }
            m.projectorPixelArea.push_back(std::move(area));
        }
    }
    return m;
}

GreyImage renderCameraView(const SimRig& rig, const SimMapping& mapping,
                           const std::vector<GreyImage>& projectorImages, int frameIndex) {
    return renderCameraView(rig, mapping, projectorImages, frameIndex, 1.0, true);
}

namespace {
GreyImage cameraCapture(const SimRig& rig, const SimMapping& mapping, std::vector<double> light,
                        int frameIndex, double exposureScale);
} // namespace

GreyImage renderCameraView(const SimRig& rig, const SimMapping& mapping,
                           const std::vector<GreyImage>& projectorImagesIn, int frameIndex,
                           double exposureScale, bool applyProjectorPhotometry) {
    SPECULUM_CHECK(exposureScale > 0.0 && std::isfinite(exposureScale))
        << "renderCameraView: exposure scale " << exposureScale;
    // Grey content is the same drive on every channel; the grey camera sees the channels'
    // mean. Only with projector photometry listed: otherwise the images are used as they are.
    std::vector<GreyImage> lit;
    if (applyProjectorPhotometry && !rig.photometry.empty()) {
        lit = projectorImagesIn;
        for (size_t j = 0; j < lit.size() && j < rig.photometry.size(); ++j) {
            ImageRGBF rgb{lit[j].width, lit[j].height,
                          std::vector<float>(lit[j].pixels.size() * 3)};
            for (size_t k = 0; k < lit[j].pixels.size(); ++k) {
                rgb.pixels[k * 3] = rgb.pixels[k * 3 + 1] = rgb.pixels[k * 3 + 2] =
                    lit[j].pixels[k];
            }
            const ImageRGBF out = projectorLight(rig, static_cast<int>(j), rgb);
            for (size_t k = 0; k < lit[j].pixels.size(); ++k) {
                lit[j].pixels[k] =
                    (out.pixels[k * 3] + out.pixels[k * 3 + 1] + out.pixels[k * 3 + 2]) / 3.0f;
            }
        }
    }
    const std::vector<GreyImage>& projectorImages = lit.empty() ? projectorImagesIn : lit;
    const Intrinsics& ci = rig.camera.intrinsics();
    SPECULUM_CHECK(mapping.cameraWidth == ci.width && mapping.cameraHeight == ci.height &&
                   mapping.projectorCount == static_cast<int>(rig.trueProjectors.size()))
        << "renderCameraView: the mapping was built for another rig";
    SPECULUM_CHECK(projectorImages.size() == rig.trueProjectors.size())
        << "renderCameraView: " << projectorImages.size() << " images for "
        << rig.trueProjectors.size() << " projectors";
    for (size_t j = 0; j < projectorImages.size(); ++j) {
        const Intrinsics& pi = rig.trueProjectors[j].intrinsics();
        SPECULUM_CHECK(projectorImages[j].width == pi.width &&
                       projectorImages[j].height == pi.height &&
                       projectorImages[j].pixels.size() ==
                           static_cast<size_t>(pi.width) * static_cast<size_t>(pi.height))
            << "renderCameraView: image " << j << " is " << projectorImages[j].width << "x"
            << projectorImages[j].height << ", projector is " << pi.width << "x" << pi.height;
    }
    SPECULUM_CHECK(frameIndex >= 0) << "renderCameraView: frame index " << frameIndex;

    const size_t n = static_cast<size_t>(ci.width) * static_cast<size_t>(ci.height);
    // Linear light: 1 = one projector's full white.
    std::vector<double> light(n, 0.0);
    for (size_t i = 0; i < n; ++i) {
        double sum = 0.0;
        for (std::uint32_t t = mapping.tapStart[i]; t < mapping.tapStart[i + 1]; ++t) {
            const display::DomeViewMapping::Tap& tap = mapping.taps[t];
            sum += bilinear(projectorImages[static_cast<size_t>(tap.projector)], tap.pixel);
        }
        light[i] = sum / 255.0;
    }

    if (rig.effects.interreflection) {
        // One diffuse bounce inside a sphere lights it uniformly with (flux / area) times the
        // albedo: the dome is a hemisphere, so this is the integrating-sphere approximation.
        double flux = 0.0;
        for (size_t j = 0; j < projectorImages.size(); ++j) {
            const std::vector<double>& area = mapping.projectorPixelArea[j];
            const std::vector<float>& px = projectorImages[j].pixels;
            for (size_t k = 0; k < px.size(); ++k) {
                flux += area[k] * px[k] / 255.0;
            }
        }
        const double domeArea = 2.0 * std::numbers::pi * rig.dome.radius * rig.dome.radius;
        const double bounce = rig.effects.interreflection->factor * flux / domeArea;
        for (size_t i = 0; i < n; ++i) {
            if (!std::isnan(mapping.domePoints[i].x)) {
                light[i] += bounce;
            }
        }
    }
    return cameraCapture(rig, mapping, std::move(light), frameIndex, exposureScale);
}

GreyImage renderFlatFieldCapture(const SimRig& rig, const SimMapping& mapping, double level,
                                 int frameIndex, double exposureScale) {
    SPECULUM_CHECK(level >= 0.0 && std::isfinite(level))
        << "renderFlatFieldCapture: level " << level;
    SPECULUM_CHECK(exposureScale > 0.0 && std::isfinite(exposureScale))
        << "renderFlatFieldCapture: exposure scale " << exposureScale;
    const Intrinsics& ci = rig.camera.intrinsics();
    SPECULUM_CHECK(mapping.cameraWidth == ci.width && mapping.cameraHeight == ci.height)
        << "renderFlatFieldCapture: the mapping was built for another rig";
    SPECULUM_CHECK(frameIndex >= 0) << "renderFlatFieldCapture: frame index " << frameIndex;
    std::vector<double> light(static_cast<size_t>(ci.width) * static_cast<size_t>(ci.height),
                              level);
    return cameraCapture(rig, mapping, std::move(light), frameIndex, exposureScale);
}

namespace {

// The camera's own effects on the light reaching each of its pixels (1 = one projector's full
// white): lens fall-off, defocus, exposure, sensor noise, response, 8-bit quantisation.
GreyImage cameraCapture(const SimRig& rig, const SimMapping& mapping, std::vector<double> light,
                        int frameIndex, double exposureScale) {
    const Intrinsics& ci = rig.camera.intrinsics();
    const size_t n = light.size();
    if (rig.effects.vignetting) {
        for (size_t i = 0; i < n; ++i) {
            light[i] *= mapping.vignetting[i];
        }
    }
    if (rig.effects.defocus) {
        gaussianBlur(light, ci.width, ci.height, rig.effects.defocus->sigmaPx);
    }
    // Exposure scales the signal before the sensor adds its noise.
    const double scale =
        255.0 * exposureScale * (rig.effects.exposure ? rig.effects.exposure->gain : 1.0);
    for (double& v : light) {
        v *= scale;
    }
    if (rig.effects.cameraNoise) {
        Rng rng(rig.seed, Stream::Noise, static_cast<std::uint64_t>(frameIndex));
        const double sigma = rig.effects.cameraNoise->sigmaDn;
        for (double& v : light) {
            v += sigma * rng.normal();
        }
    }
    if (rig.effects.cameraResponse) {
        // The sensor saturates at 255 DN of exposure; the response bends what is below.
        const double inv = 1.0 / rig.effects.cameraResponse->gamma;
        for (double& v : light) {
            v = 255.0 * std::pow(std::clamp(v / 255.0, 0.0, 1.0), inv);
        }
    }
    if (rig.effects.exposure) {
        for (double& v : light) {
            v = std::clamp(std::round(v), 0.0, 255.0);
        }
    }
    GreyImage out{ci.width, ci.height, std::vector<float>(n)};
    for (size_t i = 0; i < n; ++i) {
        out.pixels[i] = static_cast<float>(light[i]);
    }
    return out;
}

} // namespace

glm::dvec3 projectorResponse(const ProjectorPhotometry& p, const glm::dvec3& drive) {
    glm::dvec3 l;
    for (int c = 0; c < 3; ++c) {
        const double d = std::clamp(drive[c], 0.0, 1.0);
        const double curve = p.srgbResponse
                                 ? (d <= 0.04045 ? d / 12.92 : std::pow((d + 0.055) / 1.055, 2.4))
                                 : std::pow(d, p.gamma[c]);
        l[c] = p.black + (1.0 - p.black) * curve;
    }
    return p.primaries * l;
}

ImageRGBF projectorLight(const SimRig& rig, int projector, const ImageRGBF& image) {
    SPECULUM_CHECK(projector >= 0 && projector < static_cast<int>(rig.trueProjectors.size()))
        << "projectorLight: projector " << projector;
    const ProjectorModel& proj = rig.trueProjectors[static_cast<size_t>(projector)];
    const Intrinsics& in = proj.intrinsics();
    SPECULUM_CHECK(image.width == in.width && image.height == in.height &&
                   image.pixels.size() == static_cast<size_t>(in.width) * in.height * 3)
        << "projectorLight: image " << image.width << "x" << image.height << " for a " << in.width
        << "x" << in.height << " projector";
    if (rig.photometry.empty()) {
        return image;
    }
    const ProjectorPhotometry& p = rig.photometry[static_cast<size_t>(projector)];
    ImageRGBF out = image;
    for (int y = 0; y < in.height; ++y) {
        double gain = 1.0;
        for (int x = 0; x < in.width; ++x) {
            if (p.vignetting > 0.0) {
                // Off-axis angle of the pixel's ray in the projector's own frame.
                const double nx = (x - in.cx) / in.fx, ny = (y - in.cy) / in.fy;
                const double c2 = 1.0 / (1.0 + nx * nx + ny * ny);
                gain = 1.0 - p.vignetting * (1.0 - c2 * c2);
            }
            float* px = &out.pixels[(static_cast<size_t>(y) * in.width + x) * 3];
            glm::dvec3 drive;
            for (int c = 0; c < 3; ++c) {
                const double l = std::clamp(px[c] / 255.0, 0.0, 1.0);
                drive[c] = l <= 0.0031308 ? l * 12.92 : 1.055 * std::pow(l, 1.0 / 2.4) - 0.055;
            }
            const glm::dvec3 light = gain * projectorResponse(p, drive);
            for (int c = 0; c < 3; ++c) {
                px[c] = static_cast<float>(255.0 * light[c]);
            }
        }
    }
    return out;
}

GreyImage renderCameraView(const SimRig& rig, const std::vector<GreyImage>& projectorImages,
                           int frameIndex) {
    return renderCameraView(rig, buildSimMapping(rig), projectorImages, frameIndex);
}

std::optional<glm::dvec2> trueProjectorPixelOfCameraPixel(const SimRig& rig, int projector,
                                                          const glm::dvec2& cameraPixel) {
    SPECULUM_CHECK(projector >= 0 && projector < static_cast<int>(rig.trueProjectors.size()))
        << "trueProjectorPixelOfCameraPixel: projector " << projector << " out of range";
    auto point = rigScreenPoint(rig, rig.camera, cameraPixel);
    if (!point) {
        return std::nullopt;
    }
    const ProjectorModel& proj = rig.trueProjectors[static_cast<size_t>(projector)];
    auto px = proj.project(*point);
    if (!px || !proj.contains(*px)) {
        return std::nullopt;
    }
    return px;
}

std::optional<glm::dvec3> domePointOfProjectorPixel(const SimRig& rig, int projector,
                                                    const glm::dvec2& pixel, bool trueModel) {
    const auto& models = trueModel ? rig.trueProjectors : rig.nominalProjectors;
    SPECULUM_CHECK(projector >= 0 && projector < static_cast<int>(models.size()))
        << "domePointOfProjectorPixel: projector " << projector << " out of range";
    return rigScreenPoint(rig, models[static_cast<size_t>(projector)], pixel);
}

} // namespace speculum::calibration

#include "speculum/raytrace/sky.h"

#include "speculum/common/color.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace speculum::raytrace {

double smoothstep(double edge0, double edge1, double x) {
    double t = std::clamp((x - edge0) / (edge1 - edge0), 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

namespace {

// The sun direction the renderer bakes into its programs: normalised in double, +Y if zero.
glm::dvec3 sunDirection(const Sky& sky) {
    glm::dvec3 d(sky.sunDirection);
    return glm::length(d) > 0.0 ? glm::normalize(d) : glm::dvec3(0.0, 1.0, 0.0);
}

// The disk is much brighter than the sky so it saturates after tone mapping (sky.glsl).
constexpr double kSunDiskIntensity = 12.0;

} // namespace

glm::dvec3 proceduralSky(const Sky& sky, glm::dvec3 dir, double cosRadius, double cosOuter) {
    dir = glm::normalize(dir);
    glm::dvec3 color;
    if (dir.y >= 0.0) {
        color = glm::mix(glm::dvec3(sky.horizon), glm::dvec3(sky.zenith), std::sqrt(dir.y));
    } else {
        color = glm::mix(glm::dvec3(sky.horizon), glm::dvec3(sky.ground),
                         std::clamp(-dir.y * 4.0, 0.0, 1.0));
    }
    double c = glm::dot(dir, sunDirection(sky));
    color += glm::dvec3(sky.sunColor) * (0.35 * std::pow(std::max(c, 0.0), 200.0));
    color += glm::dvec3(sky.sunColor) * (kSunDiskIntensity * smoothstep(cosOuter, cosRadius, c));
    return color;
}

double sunCosRadius(const Sky& sky) {
    return std::cos(glm::radians(static_cast<double>(sky.sunSizeDeg)) * 0.5);
}

double sunCosOuter(const Sky& sky, double pixelAngle) {
    return std::cos(glm::radians(static_cast<double>(sky.sunSizeDeg)) * 0.5 + 1.5 * pixelAngle);
}

double toneMap(double c) {
    const double knee = 0.8;
    c = std::max(c, 0.0);
    if (c >= knee) {
        c = knee + (1.0 - knee) * (1.0 - std::exp(-(c - knee) / (1.0 - knee)));
    }
    return c;
}

int displayByte(double linear) {
    return srgb8FromLinear(toneMap(linear));
}

std::array<std::uint8_t, 3> displayColor(const glm::dvec3& linear) {
    for (int i = 0; i < 3; ++i) {
        if (!std::isfinite(linear[i])) {
            return {255, 0, 255};
        }
    }
    return {static_cast<std::uint8_t>(displayByte(linear.x)),
            static_cast<std::uint8_t>(displayByte(linear.y)),
            static_cast<std::uint8_t>(displayByte(linear.z))};
}

Expected<SkyModel> SkyModel::create(const Sky& sky) {
    SkyModel m;
    m.mSky = sky;
    m.mCosRadius = sunCosRadius(sky);
    if (sky.type == SkyType::Probe) {
        auto probe = readImageRGBF(sky.probe);
        if (!probe) {
            return Error{"SkyModel::create: probe '" + sky.probe.string() +
                         "': " + probe.error().message};
        }
        if (probe.value().width < 1 || probe.value().height < 1) {
            return Error{"SkyModel::create: probe '" + sky.probe.string() + "' is empty"};
        }
        m.mProbe = std::make_shared<ImageRGBF>(std::move(probe.value()));
    }
    return m;
}

glm::dvec3 SkyModel::radiance(glm::dvec3 dir, double cosOuter) const {
    dir = glm::normalize(dir);
    if (!mProbe) {
        return proceduralSky(mSky, dir, mCosRadius, cosOuter);
    }
    // sky.glsl's probeSky, then GL_LINEAR at LOD 0: texel centres at (i + 0.5) / size.
    const double pi = std::numbers::pi;
    const double phi = std::atan2(dir.x, -dir.z) + glm::radians(double(mSky.rotationDeg));
    const double u = phi / (2.0 * pi) + 0.5;
    const double v = std::acos(std::clamp(dir.y, -1.0, 1.0)) / pi;
    const ImageRGBF& img = *mProbe;
    const double x = u * img.width - 0.5, y = v * img.height - 0.5;
    const double x0 = std::floor(x), y0 = std::floor(y);
    const double fx = x - x0, fy = y - y0;
    auto texel = [&](long i, long j) {
        long w = img.width, h = img.height;
        i = ((i % w) + w) % w;        // longitude repeats
        j = std::clamp(j, 0L, h - 1); // the poles clamp
        const float* p = &img.pixels[(static_cast<std::size_t>(j) * w + i) * 3];
        return glm::dvec3(p[0], p[1], p[2]);
    };
    const long i0 = static_cast<long>(x0), j0 = static_cast<long>(y0);
    glm::dvec3 c = glm::mix(glm::mix(texel(i0, j0), texel(i0 + 1, j0), fx),
                            glm::mix(texel(i0, j0 + 1), texel(i0 + 1, j0 + 1), fx), fy);
    return c * static_cast<double>(mSky.exposure);
}

} // namespace speculum::raytrace

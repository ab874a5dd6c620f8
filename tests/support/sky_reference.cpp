#include "sky_reference.h"

#include <algorithm>
#include <cmath>

namespace speculum::test {

namespace {

double smoothstep(double e0, double e1, double x) {
    double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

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
    double c = glm::dot(dir, glm::normalize(glm::dvec3(sky.sunDirection)));
    color += glm::dvec3(sky.sunColor) * (0.35 * std::pow(std::max(c, 0.0), 200.0));
    color += glm::dvec3(sky.sunColor) * (12.0 * smoothstep(cosOuter, cosRadius, c));
    return color;
}

int displayByte(double linear) {
    const double knee = 0.8;
    double c = std::max(linear, 0.0);
    if (c >= knee) {
        c = knee + (1.0 - knee) * (1.0 - std::exp(-(c - knee) / (1.0 - knee)));
    }
    c = std::clamp(c, 0.0, 1.0);
    double s = c < 0.0031308 ? c * 12.92 : 1.055 * std::pow(c, 1.0 / 2.4) - 0.055;
    return static_cast<int>(std::lround(s * 255.0));
}

glm::dvec3 pixelDirection(const Frustum& f, int x, int y, int width, int height) {
    glm::dmat4 inv = glm::inverse(f.projection * f.viewRotation);
    double ndcX = (x + 0.5) / width * 2.0 - 1.0;
    double ndcY = (height - 1 - y + 0.5) / height * 2.0 - 1.0;
    glm::dvec4 p = inv * glm::dvec4(ndcX, ndcY, 1.0, 1.0);
    return glm::normalize(glm::dvec3(p) / p.w);
}

} // namespace speculum::test

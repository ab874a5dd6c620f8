#include "sky_reference.h"

namespace speculum::test {

glm::dvec3 pixelDirection(const Frustum& f, int x, int y, int width, int height) {
    glm::dmat4 inv = glm::inverse(f.projection * f.viewRotation);
    double ndcX = (x + 0.5) / width * 2.0 - 1.0;
    double ndcY = (height - 1 - y + 0.5) / height * 2.0 - 1.0;
    glm::dvec4 p = inv * glm::dvec4(ndcX, ndcY, 1.0, 1.0);
    return glm::normalize(glm::dvec3(p) / p.w);
}

} // namespace speculum::test

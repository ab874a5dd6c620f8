#include "speculum/common/mesh.h"

#include <tiny_obj_loader.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <sstream>
#include <tuple>

namespace speculum {

void Mesh::computeBounds() {
    if (vertices.empty()) {
        boundsMin = boundsMax = glm::vec3(0.0f);
        return;
    }
    boundsMin = boundsMax = vertices.front().position;
    for (const Vertex& v : vertices) {
        boundsMin = glm::min(boundsMin, v.position);
        boundsMax = glm::max(boundsMax, v.position);
    }
}

namespace {

constexpr float kPi = std::numbers::pi_v<float>;

void addQuad(Mesh& m, std::uint32_t a, std::uint32_t b, std::uint32_t c, std::uint32_t d) {
    m.indices.insert(m.indices.end(), {a, b, c, a, c, d});
}

// A ring of vertices around +Y at height y, with outward normal n(angle).
void addRing(Mesh& m, int segments, float radius, float y, glm::vec3 normalAxis, float v) {
    for (int i = 0; i <= segments; ++i) {
        float a = 2.0f * kPi * static_cast<float>(i) / static_cast<float>(segments);
        glm::vec3 dir(std::cos(a), 0.0f, -std::sin(a));
        glm::vec3 n = normalAxis.y != 0.0f ? normalAxis : dir;
        m.vertices.push_back({glm::vec3(dir.x * radius, y, dir.z * radius), n,
                              glm::vec2(static_cast<float>(i) / static_cast<float>(segments), v)});
    }
}

} // namespace

Mesh makeSphere(float radius, int segments, int rings) {
    SPECULUM_CHECK(radius > 0.0f && segments >= 3 && rings >= 2)
        << "makeSphere: radius " << radius << ", segments " << segments << ", rings " << rings;
    Mesh m;
    for (int r = 0; r <= rings; ++r) {
        float v = static_cast<float>(r) / static_cast<float>(rings);
        float theta = v * kPi; // from +Y down
        for (int s = 0; s <= segments; ++s) {
            float u = static_cast<float>(s) / static_cast<float>(segments);
            float phi = u * 2.0f * kPi;
            glm::vec3 n(std::sin(theta) * std::cos(phi), std::cos(theta),
                        -std::sin(theta) * std::sin(phi));
            m.vertices.push_back({n * radius, n, glm::vec2(u, v)});
        }
    }
    auto idx = [&](int r, int s) { return static_cast<std::uint32_t>(r * (segments + 1) + s); };
    for (int r = 0; r < rings; ++r) {
        for (int s = 0; s < segments; ++s) {
            // Counter-clockwise seen from outside.
            addQuad(m, idx(r, s), idx(r + 1, s), idx(r + 1, s + 1), idx(r, s + 1));
        }
    }
    m.computeBounds();
    return m;
}

Mesh makeDisk(float radius, float thickness, int segments) {
    SPECULUM_CHECK(radius > 0.0f && thickness > 0.0f && segments >= 3)
        << "makeDisk: radius " << radius << ", thickness " << thickness;
    Mesh m;
    float h = thickness * 0.5f;
    auto cap = [&](float y, float ny) {
        auto centre = static_cast<std::uint32_t>(m.vertices.size());
        m.vertices.push_back({glm::vec3(0, y, 0), glm::vec3(0, ny, 0), glm::vec2(0.5f)});
        auto first = static_cast<std::uint32_t>(m.vertices.size());
        addRing(m, segments, radius, y, glm::vec3(0, ny, 0), 0.0f);
        for (int i = 0; i < segments; ++i) {
            auto a = first + static_cast<std::uint32_t>(i);
            if (ny > 0) {
                m.indices.insert(m.indices.end(), {centre, a, a + 1});
            } else {
                m.indices.insert(m.indices.end(), {centre, a + 1, a});
            }
        }
    };
    cap(h, 1.0f);
    cap(-h, -1.0f);
    auto bottom = static_cast<std::uint32_t>(m.vertices.size());
    addRing(m, segments, radius, -h, glm::vec3(0), 0.0f);
    auto top = static_cast<std::uint32_t>(m.vertices.size());
    addRing(m, segments, radius, h, glm::vec3(0), 1.0f);
    for (int i = 0; i < segments; ++i) {
        auto k = static_cast<std::uint32_t>(i);
        addQuad(m, bottom + k, bottom + k + 1, top + k + 1, top + k);
    }
    m.computeBounds();
    return m;
}

Mesh makeTorus(float majorRadius, float minorRadius, int segments, int rings) {
    SPECULUM_CHECK(majorRadius > 0.0f && minorRadius > 0.0f && segments >= 3 && rings >= 3)
        << "makeTorus: radii " << majorRadius << ", " << minorRadius;
    Mesh m;
    for (int s = 0; s <= segments; ++s) {
        float u = static_cast<float>(s) / static_cast<float>(segments);
        float a = u * 2.0f * kPi;
        glm::vec3 dir(std::cos(a), 0.0f, -std::sin(a));
        for (int r = 0; r <= rings; ++r) {
            float v = static_cast<float>(r) / static_cast<float>(rings);
            float b = v * 2.0f * kPi;
            glm::vec3 n = dir * std::cos(b) + glm::vec3(0, std::sin(b), 0);
            m.vertices.push_back({dir * majorRadius + n * minorRadius, n, glm::vec2(u, v)});
        }
    }
    auto idx = [&](int s, int r) { return static_cast<std::uint32_t>(s * (rings + 1) + r); };
    for (int s = 0; s < segments; ++s) {
        for (int r = 0; r < rings; ++r) {
            addQuad(m, idx(s, r), idx(s + 1, r), idx(s + 1, r + 1), idx(s, r + 1));
        }
    }
    m.computeBounds();
    return m;
}

Mesh makeBox(glm::vec3 size, bool inward) {
    SPECULUM_CHECK(size.x > 0 && size.y > 0 && size.z > 0) << "makeBox: size must be positive";
    Mesh m;
    glm::vec3 h = size * 0.5f;
    // Each face: normal, and two in-plane axes whose cross product is the normal.
    const glm::vec3 normals[6] = {{1, 0, 0},  {-1, 0, 0}, {0, 1, 0},
                                  {0, -1, 0}, {0, 0, 1},  {0, 0, -1}};
    for (const glm::vec3& n : normals) {
        glm::vec3 u = std::abs(n.y) > 0.5f ? glm::vec3(1, 0, 0) : glm::vec3(0, 1, 0);
        glm::vec3 v = glm::cross(n, u);
        auto base = static_cast<std::uint32_t>(m.vertices.size());
        glm::vec3 faceNormal = inward ? -n : n;
        const glm::vec2 corners[4] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
        for (const glm::vec2& c : corners) {
            glm::vec3 p = (n + u * c.x + v * c.y) * h;
            m.vertices.push_back({p, faceNormal, (c + 1.0f) * 0.5f});
        }
        // u x v = n, so (c0,c1,c2,c3) runs counter-clockwise seen from outside.
        if (inward) {
            addQuad(m, base, base + 3, base + 2, base + 1);
        } else {
            addQuad(m, base, base + 1, base + 2, base + 3);
        }
    }
    m.computeBounds();
    return m;
}

Mesh makeFloor(glm::vec2 size) {
    SPECULUM_CHECK(size.x > 0 && size.y > 0) << "makeFloor: size must be positive";
    Mesh m;
    glm::vec2 h = size * 0.5f;
    glm::vec3 n(0, 1, 0);
    m.vertices = {{{-h.x, 0, h.y}, n, {0, 0}},
                  {{h.x, 0, h.y}, n, {1, 0}},
                  {{h.x, 0, -h.y}, n, {1, 1}},
                  {{-h.x, 0, -h.y}, n, {0, 1}}};
    addQuad(m, 0, 1, 2, 3);
    m.computeBounds();
    return m;
}

Expected<Mesh> loadObj(const std::filesystem::path& file) {
    if (!std::filesystem::exists(file)) {
        return makeError("loadObj: mesh file '" + file.string() + "' does not exist");
    }
    tinyobj::ObjReaderConfig config;
    config.triangulate = true; // quads and n-gons become fans
    config.vertex_color = false;
    config.mtl_search_path = file.parent_path().string();
    tinyobj::ObjReader reader;
    if (!reader.ParseFromFile(file.string(), config)) {
        return makeError("loadObj: cannot parse '" + file.string() + "': " + reader.Error());
    }
    const tinyobj::attrib_t& attrib = reader.GetAttrib();
    Mesh m;
    bool hasAllNormals = true;
    // Deduplicate (position, normal, uv) index triples so shared vertices stay shared.
    std::map<std::tuple<int, int, int>, std::uint32_t> remap;
    for (const tinyobj::shape_t& shape : reader.GetShapes()) {
        for (const tinyobj::index_t& idx : shape.mesh.indices) {
            if (idx.vertex_index < 0 ||
                static_cast<size_t>(idx.vertex_index) * 3 + 2 >= attrib.vertices.size()) {
                return makeError("loadObj: '" + file.string() + "' has a face with vertex index " +
                                 std::to_string(idx.vertex_index) + " out of range");
            }
            if (idx.normal_index < 0) {
                hasAllNormals = false;
            }
            auto key = std::make_tuple(idx.vertex_index, idx.normal_index, idx.texcoord_index);
            auto it = remap.find(key);
            if (it == remap.end()) {
                Vertex v{};
                auto vi = static_cast<size_t>(idx.vertex_index);
                v.position = {attrib.vertices[3 * vi], attrib.vertices[3 * vi + 1],
                              attrib.vertices[3 * vi + 2]};
                if (idx.normal_index >= 0 &&
                    static_cast<size_t>(idx.normal_index) * 3 + 2 < attrib.normals.size()) {
                    auto ni = static_cast<size_t>(idx.normal_index);
                    v.normal = {attrib.normals[3 * ni], attrib.normals[3 * ni + 1],
                                attrib.normals[3 * ni + 2]};
                }
                if (idx.texcoord_index >= 0 &&
                    static_cast<size_t>(idx.texcoord_index) * 2 + 1 < attrib.texcoords.size()) {
                    auto ti = static_cast<size_t>(idx.texcoord_index);
                    v.uv = {attrib.texcoords[2 * ti], attrib.texcoords[2 * ti + 1]};
                }
                if (!std::isfinite(v.position.x) || !std::isfinite(v.position.y) ||
                    !std::isfinite(v.position.z)) {
                    return makeError("loadObj: '" + file.string() +
                                     "' has a non-finite vertex position");
                }
                it = remap.emplace(key, static_cast<std::uint32_t>(m.vertices.size())).first;
                m.vertices.push_back(v);
            }
            m.indices.push_back(it->second);
        }
    }
    if (m.indices.empty()) {
        return makeError("loadObj: '" + file.string() + "' contains no faces");
    }
    if (!hasAllNormals) {
        computeSmoothNormals(m);
    }
    m.computeBounds();
    return m;
}

void computeSmoothNormals(Mesh& m) {
    // Weld by position first: a file without normals usually also splits vertices by UV, and
    // normals must be smooth across such seams.
    std::map<std::tuple<float, float, float>, std::vector<std::uint32_t>> byPosition;
    for (std::uint32_t i = 0; i < m.vertices.size(); ++i) {
        const glm::vec3& p = m.vertices[i].position;
        byPosition[{p.x, p.y, p.z}].push_back(i);
    }
    std::vector<glm::dvec3> accum(m.vertices.size(), glm::dvec3(0.0));
    for (size_t t = 0; t + 2 < m.indices.size(); t += 3) {
        const glm::dvec3 p[3] = {m.vertices[m.indices[t]].position,
                                 m.vertices[m.indices[t + 1]].position,
                                 m.vertices[m.indices[t + 2]].position};
        glm::dvec3 n = glm::cross(p[1] - p[0], p[2] - p[0]);
        double len = glm::length(n);
        // Degenerate (zero-area) triangles carry no direction; skipping them avoids 0/0.
        constexpr double kMinArea = 1e-300;
        if (len < kMinArea) {
            continue;
        }
        n /= len;
        // Angle weighting (Thurmer & Wuthrich): unlike area weighting, the result does not
        // depend on how a polygon was split into triangles (quads in OBJ files).
        for (int k = 0; k < 3; ++k) {
            glm::dvec3 a = p[(k + 1) % 3] - p[k];
            glm::dvec3 b = p[(k + 2) % 3] - p[k];
            double la = glm::length(a), lb = glm::length(b);
            if (la < kMinArea || lb < kMinArea) {
                continue;
            }
            double angle = std::acos(std::clamp(glm::dot(a, b) / (la * lb), -1.0, 1.0));
            accum[m.indices[t + static_cast<size_t>(k)]] += angle * n;
        }
    }
    for (const auto& [pos, group] : byPosition) {
        glm::dvec3 sum(0.0);
        for (std::uint32_t i : group) {
            sum += accum[i];
        }
        double len = glm::length(sum);
        // Below this the vertex only touches degenerate triangles: leave a zero normal, which
        // the shader treats as "use the face normal" instead of producing NaN.
        constexpr double kMinNormalLength = 1e-30;
        glm::vec3 n = len > kMinNormalLength ? glm::vec3(sum / len) : glm::vec3(0.0f);
        for (std::uint32_t i : group) {
            m.vertices[i].normal = n;
        }
    }
}

Expected<Mesh> buildMesh(const MeshSpec& spec) {
    auto r = static_cast<float>(spec.radius);
    switch (spec.kind) {
    case MeshKind::Sphere:
        return makeSphere(r, spec.segments, spec.rings);
    case MeshKind::Disk:
        return makeDisk(r, static_cast<float>(spec.thickness), spec.segments);
    case MeshKind::Torus:
        return makeTorus(r, static_cast<float>(spec.minorRadius), spec.segments, spec.rings);
    case MeshKind::Box:
        return makeBox(glm::vec3(spec.size), false);
    case MeshKind::BoxRoom:
        return makeBox(glm::vec3(spec.size), true);
    case MeshKind::CheckerFloor:
        return makeFloor(glm::vec2(spec.size.x, spec.size.z));
    case MeshKind::File:
        return loadObj(spec.file);
    }
    return makeError("buildMesh: unknown mesh kind");
}

} // namespace speculum

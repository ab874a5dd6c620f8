#include "speculum/common/mesh.h"

#include "speculum/common/bounded_read.h"

#include <tiny_obj_loader.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <numbers>
#include <string_view>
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

namespace {

// An OBJ line is a keyword and a few numbers; a polygon of a few thousand corners is still under
// 64 KiB. A longer line is not a mesh, and bounding it bounds what one getline may allocate.
constexpr std::size_t kMaxObjLineBytes = 64u << 10;

bool isObjSpace(char c) {
    return c == ' ' || c == '\t' || c == '\r';
}

std::vector<std::string_view> objTokens(std::string_view line) {
    std::vector<std::string_view> tokens;
    std::size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && isObjSpace(line[i])) {
            ++i;
        }
        std::size_t start = i;
        while (i < line.size() && !isObjSpace(line[i])) {
            ++i;
        }
        if (i > start) {
            tokens.push_back(line.substr(start, i - start));
        }
    }
    return tokens;
}

// tinyobjloader reads "nan", "inf" and other non-numbers as 0 and keeps going, and resolves a
// face's indices without checking them against the vertices read so far (its triangulation then
// reads positions through them). So every line that matters is checked here first, by the
// same rules (1-based, negative = relative to the count so far), with the file's line number.
Status checkObjText(const std::filesystem::path& file) {
    const std::string name = "loadObj: '" + file.string() + "'";
    std::ifstream in(file, std::ios::binary);
    if (!in) {
        return makeError(name + " cannot be opened");
    }
    std::int64_t counts[3] = {0, 0, 0}; // v, vt, vn
    std::string line;
    std::size_t lineNumber = 0;
    // Read in blocks and cut lines out of them, so a line with no end allocates nothing big.
    std::vector<char> block(1u << 16);
    std::size_t blockPos = 0;
    std::size_t blockEnd = 0;
    for (;;) {
        line.clear();
        bool any = false;
        bool ended = false;
        while (!ended) {
            if (blockPos == blockEnd) {
                in.read(block.data(), static_cast<std::streamsize>(block.size()));
                blockEnd = static_cast<std::size_t>(in.gcount());
                blockPos = 0;
                if (blockEnd == 0) {
                    break;
                }
            }
            const char* begin = block.data() + blockPos;
            const char* stop = block.data() + blockEnd;
            const char* nl = std::find(begin, stop, '\n');
            if (line.size() + static_cast<std::size_t>(nl - begin) > kMaxObjLineBytes) {
                return makeError(name + " line " + std::to_string(lineNumber + 1) +
                                 " is longer than " + byteSizeText(kMaxObjLineBytes));
            }
            line.append(begin, nl);
            any = true;
            ended = nl != stop;
            blockPos = static_cast<std::size_t>(nl - block.data()) + (ended ? 1 : 0);
        }
        if (!any) {
            break;
        }
        ++lineNumber;
        const std::string where = name + " line " + std::to_string(lineNumber);
        const auto tokens = objTokens(line);
        if (tokens.empty() || tokens[0].front() == '#') {
            continue;
        }
        const std::string_view key = tokens[0];
        if (key == "v" || key == "vt" || key == "vn") {
            const std::size_t needed = key == "vt" ? 1 : 3;
            if (tokens.size() < needed + 1) {
                return makeError(where + ": '" + std::string(key) + "' needs " +
                                 std::to_string(needed) + " numbers");
            }
            // Positions (and normals, texture coordinates) bounded like the scene's lengths:
            // a million metres is beyond any mesh the renderer can draw in float (its step
            // there is 0.06 m), and 1e30 is a broken exporter or a hostile file.
            constexpr double kMaxCoordinate = 1e6;
            const std::size_t checked = key == "v" ? 3 : tokens.size() - 1;
            for (std::size_t i = 1; i <= checked && i < tokens.size(); ++i) {
                const std::string text(tokens[i]);
                char* end = nullptr;
                const double value = std::strtod(text.c_str(), &end);
                if (end != text.c_str() + text.size()) {
                    return makeError(where + ": '" + text + "' is not a number");
                }
                if (!std::isfinite(value)) {
                    return makeError(where + ": vertex coordinate '" + text + "' is not finite");
                }
                if (std::abs(value) > kMaxCoordinate) {
                    return makeError(where + ": vertex coordinate " + text +
                                     " is beyond the 1e6 limit");
                }
            }
            ++counts[key == "v" ? 0 : key == "vt" ? 1 : 2];
            continue;
        }
        if (key != "f") {
            continue;
        }
        if (tokens.size() < 4) {
            return makeError(where + ": a face needs at least 3 corners");
        }
        for (std::size_t i = 1; i < tokens.size(); ++i) {
            const std::string_view corner = tokens[i];
            // v, v/vt, v//vn or v/vt/vn
            std::size_t part = 0;
            std::size_t start = 0;
            for (std::size_t pos = 0; pos <= corner.size(); ++pos) {
                if (pos < corner.size() && corner[pos] != '/') {
                    continue;
                }
                const std::string text(corner.substr(start, pos - start));
                start = pos + 1;
                const std::size_t slot = part++;
                if (slot > 2) {
                    return makeError(where + ": face corner '" + std::string(corner) +
                                     "' has more than three indices");
                }
                if (text.empty()) {
                    if (slot == 0) {
                        return makeError(where + ": face corner '" + std::string(corner) +
                                         "' has no vertex index");
                    }
                    continue;
                }
                char* end = nullptr;
                const long long index = std::strtoll(text.c_str(), &end, 10);
                const std::int64_t count = counts[slot == 0 ? 0 : slot == 1 ? 1 : 2];
                const char* what = slot == 0 ? "vertex" : slot == 1 ? "texture" : "normal";
                const char* counted = slot == 0   ? "vertices"
                                      : slot == 1 ? "texture coordinates"
                                                  : "normals";
                if (end != text.c_str() + text.size()) {
                    return makeError(where + ": face corner '" + std::string(corner) + "' has a " +
                                     what + " index that is not a whole number");
                }
                // strtoll saturates at LLONG_MIN on a huge negative index: compare against
                // -count (count >= 0, so that negation is safe), never negate the index.
                const bool inRange = index > 0 ? index <= count : (index < 0 && index >= -count);
                if (!inRange) {
                    return makeError(where + ": face " + what + " index " + text +
                                     " is out of range (" + std::to_string(count) + " " + counted +
                                     " so far)");
                }
            }
        }
    }
    if (in.bad()) {
        return makeError(name + " cannot be read");
    }
    return {};
}

} // namespace

Expected<Mesh> loadObj(const std::filesystem::path& file) {
    // Checked before anything is read: the scene bundle carries files of up to 512 MiB, and
    // an OBJ that size already holds tens of millions of triangles.
    if (auto size = checkFileSize(file, kMaxObjFileBytes, "loadObj", "mesh file"); !size) {
        return size.error();
    }
    if (auto s = checkObjText(file); !s) {
        return s.error();
    }
    tinyobj::ObjReaderConfig config;
    config.triangulate = true; // quads and n-gons become fans
    config.vertex_color = false;
    // Speculum's scene file sets every material, so a mesh's mtllib is never needed; and an
    // mtllib naming "/dev/zero" or a huge file would be read unbounded, outside the OBJ's size
    // check. Under the OBJ itself (a regular file) no path resolves: no .mtl is ever opened.
    config.mtl_search_path = file.string();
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

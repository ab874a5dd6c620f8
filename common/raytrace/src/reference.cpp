#include "speculum/raytrace/reference.h"

#include "speculum/common/check.h"
#include "speculum/common/color.h"
#include "speculum/common/mesh.h"
#include "speculum/raytrace/sky.h"

#include <embree3/rtcore.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <string>
#include <thread>

namespace speculum::raytrace {

// The reflected ray starts on the triangle's plane, so it must leave it by more than the
// intersector's error there, or it finds its own triangle at t ~ 0 ("acne"). The hit point is
// interpolated in double from the triangle's float vertices, so it lies on that triangle to
// double rounding; Embree's watertight test computes the plane crossing in float from vertices
// and origin, an error of a few ulps of the largest coordinate involved (2^-23 relative each).
// 2^-16 of that magnitude is 128 such ulps: a margin of more than 10 over the error, yet at
// 10 m from the eye it is 0.15 mm, far below what any pixel resolves, so the offset itself
// moves no reflection. Because the frame is eye-relative (as mesh.vert's), the magnitude is
// the distance from the eye, not from the world origin: at 1e5 units from the origin it is
// still millimetres (a world-frame build would need a 1.5-unit offset there, and float
// vertices 8 mm apart). The floor covers hits at the eye itself: 2^-23 of a millimetre scene.
double selfIntersectionOffset(double magnitude) {
    constexpr double kRelative = 1.0 / 65536.0;
    constexpr double kFloor = 1e-7;
    return std::max(kFloor, kRelative * magnitude);
}

namespace {

double positiveMod(double x, double period) {
    double r = std::fmod(x, period);
    return r < 0.0 ? r + period : r;
}

// mesh.frag's checkerFiltered.
double checkerFiltered(glm::dvec2 p, double w) {
    auto fr = [](glm::dvec2 x) { return x - glm::floor(x); };
    glm::dvec2 a = glm::abs(fr((p - 0.5 * w) * 0.5) - 0.5);
    glm::dvec2 b = glm::abs(fr((p + 0.5 * w) * 0.5) - 0.5);
    glm::dvec2 i = 2.0 * (a - b) / w;
    return 0.5 - 0.5 * i.x * i.y;
}

struct Texture {
    int width = 0, height = 0;
    std::vector<glm::vec3> linear; // decoded sRGB
    // LOD 0 bilinear with REPEAT: the GPU's level-0 lookup (it may pick a coarser mip).
    glm::dvec3 sample(glm::dvec2 uv) const {
        double x = uv.x * width - 0.5, y = (1.0 - uv.y) * height - 0.5;
        double x0 = std::floor(x), y0 = std::floor(y);
        double fx = x - x0, fy = y - y0;
        auto at = [&](long i, long j) {
            i = ((i % width) + width) % width;
            j = ((j % height) + height) % height;
            return glm::dvec3(linear[static_cast<std::size_t>(j) * width + i]);
        };
        long i0 = static_cast<long>(x0), j0 = static_cast<long>(y0);
        return glm::mix(glm::mix(at(i0, j0), at(i0 + 1, j0), fx),
                        glm::mix(at(i0, j0 + 1), at(i0 + 1, j0 + 1), fx), fy);
    }
};

struct Object {
    std::string name;
    Mesh mesh;
    glm::dmat4 model{1.0};
    MaterialType type = MaterialType::Diffuse;
    glm::dvec3 color{0.8}, color2{0.2};
    double checkerScale = 1.0;
    std::shared_ptr<const Texture> texture;
    glm::dvec3 boundsCenter{0.0}; // object space
};

// A hit resolved to what the shaders see: eye-relative position, normals, checker position.
struct Surface {
    int object = -1;
    glm::dvec3 p{0.0};        // eye-relative world position
    glm::dvec3 nShading{0.0}; // normal matrix x interpolated vertex normal (unnormalised)
    glm::dvec3 ng{0.0};       // unit geometric normal (unoriented)
    glm::dvec3 checkerPos{0.0};
    glm::dvec2 uv{0.0};
    double magnitude = 0.0; // largest |coordinate| of the point and its triangle's vertices
};

} // namespace

struct ReferenceRenderer::Impl {
    RTCDevice device = nullptr;
    std::vector<Object> objects;
    SkyModel sky;

    ~Impl() {
        if (device) {
            rtcReleaseDevice(device);
        }
    }
};

// Everything one render() builds: the eye-relative scene and its float vertices.
namespace {

struct Built {
    RTCScene scene = nullptr;
    std::vector<int> geomToObject;
    std::vector<const float*> vertices; // per object: the float3 (padded to 4) positions
    std::vector<const std::uint32_t*> indices;
    std::vector<glm::dmat3> normalMatrix;
    std::vector<glm::dvec3> checkerOffset;
    std::vector<glm::dvec3> centre; // eye-relative bounds centre
    ~Built() {
        if (scene) {
            rtcReleaseScene(scene);
        }
    }
};

} // namespace

ReferenceRenderer::ReferenceRenderer() : mImpl(std::make_unique<Impl>()) {}
ReferenceRenderer::~ReferenceRenderer() = default;
ReferenceRenderer::ReferenceRenderer(ReferenceRenderer&&) noexcept = default;
ReferenceRenderer& ReferenceRenderer::operator=(ReferenceRenderer&&) noexcept = default;

Expected<ReferenceRenderer> ReferenceRenderer::create(const Scene& scene, double timeSec) {
    ReferenceRenderer r;
    Impl& m = *r.mImpl;
    auto sky = SkyModel::create(scene.sky);
    if (!sky) {
        return Error{"ReferenceRenderer::create: " + sky.error().message};
    }
    m.sky = std::move(sky.value());
    m.device = rtcNewDevice(nullptr);
    if (!m.device) {
        return Error{"ReferenceRenderer::create: rtcNewDevice failed (Embree error " +
                     std::to_string(static_cast<int>(rtcGetDeviceError(nullptr))) + ")"};
    }
    for (const SceneObject& so : scene.objects) {
        Object o;
        o.name = so.name;
        auto mesh = buildMesh(so.mesh);
        if (!mesh) {
            return Error{"ReferenceRenderer::create: object '" + so.name +
                         "': " + mesh.error().message};
        }
        o.mesh = std::move(mesh.value());
        o.model = so.modelAt(timeSec);
        const Material* mat = scene.findMaterial(so.material);
        if (!mat) {
            return Error{"ReferenceRenderer::create: object '" + so.name + "': no material '" +
                         so.material + "'"};
        }
        o.type = mat->type;
        o.color = glm::dvec3(mat->color);
        o.color2 = glm::dvec3(mat->color2);
        o.checkerScale = mat->checkerScale;
        if (!mat->texture.empty() && mat->type != MaterialType::Mirror) {
            auto img = readImageRGBA8(mat->texture);
            if (!img) {
                return Error{"ReferenceRenderer::create: material '" + mat->name +
                             "' texture: " + img.error().message};
            }
            auto t = std::make_shared<Texture>();
            t->width = img.value().width;
            t->height = img.value().height;
            t->linear.resize(static_cast<std::size_t>(t->width) * t->height);
            for (int y = 0; y < t->height; ++y) {
                for (int x = 0; x < t->width; ++x) {
                    const std::uint8_t* p = img.value().at(x, y);
                    t->linear[static_cast<std::size_t>(y) * t->width + x] = {
                        linearFromSrgb8(p[0]), linearFromSrgb8(p[1]), linearFromSrgb8(p[2])};
                }
            }
            o.texture = std::move(t);
        }
        o.boundsCenter = 0.5 * (glm::dvec3(o.mesh.boundsMin) + glm::dvec3(o.mesh.boundsMax));
        m.objects.push_back(std::move(o));
    }
    return r;
}

std::size_t ReferenceRenderer::objectCount() const {
    return mImpl->objects.size();
}

void ReferenceRenderer::setModelMatrix(std::size_t index, const glm::dmat4& model) {
    SPECULUM_CHECK(index < mImpl->objects.size())
        << "ReferenceRenderer::setModelMatrix: index " << index << " of " << mImpl->objects.size();
    mImpl->objects[index].model = model;
}

namespace {

void build(RTCDevice device, const std::vector<Object>& objects, const glm::dvec3& eye, Built& b) {
    b.scene = rtcNewScene(device);
    rtcSetSceneBuildQuality(b.scene, RTC_BUILD_QUALITY_HIGH);
    const std::size_t n = objects.size();
    b.vertices.assign(n, nullptr);
    b.indices.assign(n, nullptr);
    b.normalMatrix.assign(n, glm::dmat3(1.0));
    b.checkerOffset.assign(n, glm::dvec3(0.0));
    b.centre.assign(n, glm::dvec3(0.0));
    for (std::size_t i = 0; i < n; ++i) {
        const Object& o = objects[i];
        glm::dmat4 rel = o.model;
        rel[3] -= glm::dvec4(eye, 0.0); // before float: large world coordinates keep precision
        const glm::dmat3 linear(o.model);
        b.normalMatrix[i] = std::abs(glm::determinant(linear)) > 1e-300
                                ? glm::transpose(glm::inverse(linear))
                                : linear;
        const double period = 2.0 / o.checkerScale;
        b.checkerOffset[i] = {positiveMod(o.model[3].x, period), positiveMod(o.model[3].y, period),
                              positiveMod(o.model[3].z, period)};
        b.centre[i] = glm::dvec3(rel * glm::dvec4(o.boundsCenter, 1.0));
        if (o.mesh.indices.size() < 3 || o.mesh.vertices.empty()) {
            continue;
        }
        RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
        auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0,
                                                              RTC_FORMAT_FLOAT3, 4 * sizeof(float),
                                                              o.mesh.vertices.size()));
        for (std::size_t k = 0; k < o.mesh.vertices.size(); ++k) {
            glm::vec3 p(rel * glm::dvec4(glm::dvec3(o.mesh.vertices[k].position), 1.0));
            v[4 * k + 0] = p.x;
            v[4 * k + 1] = p.y;
            v[4 * k + 2] = p.z;
            v[4 * k + 3] = 0.0f;
        }
        const std::size_t tris = o.mesh.indices.size() / 3;
        auto* idx = static_cast<std::uint32_t*>(rtcSetNewGeometryBuffer(
            g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(std::uint32_t), tris));
        std::copy(o.mesh.indices.begin(), o.mesh.indices.begin() + 3 * tris, idx);
        rtcCommitGeometry(g);
        const unsigned id = rtcAttachGeometry(b.scene, g);
        rtcReleaseGeometry(g);
        if (b.geomToObject.size() <= id) {
            b.geomToObject.resize(id + 1, -1);
        }
        b.geomToObject[id] = static_cast<int>(i);
        b.vertices[i] = v;
        b.indices[i] = idx;
    }
    rtcCommitScene(b.scene);
}

struct Hit {
    int object = -1;
    unsigned prim = 0;
    double u = 0, v = 0, t = 0;
};

Hit intersect(RTCScene scene, const Built& b, const glm::dvec3& org, const glm::dvec3& dir,
              double tnear, double tfar) {
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    RTCRayHit rh{};
    rh.ray.org_x = static_cast<float>(org.x);
    rh.ray.org_y = static_cast<float>(org.y);
    rh.ray.org_z = static_cast<float>(org.z);
    rh.ray.dir_x = static_cast<float>(dir.x);
    rh.ray.dir_y = static_cast<float>(dir.y);
    rh.ray.dir_z = static_cast<float>(dir.z);
    rh.ray.tnear = static_cast<float>(tnear);
    rh.ray.tfar = static_cast<float>(tfar);
    rh.ray.mask = 0xFFFFFFFFu;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(scene, &ctx, &rh);
    Hit h;
    if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) {
        h.object = b.geomToObject[rh.hit.geomID];
        h.prim = rh.hit.primID;
        h.u = rh.hit.u;
        h.v = rh.hit.v;
        h.t = rh.ray.tfar;
    }
    return h;
}

Surface surfaceAt(const std::vector<Object>& objects, const Built& b, const Hit& h) {
    Surface s;
    s.object = h.object;
    const Object& o = objects[static_cast<std::size_t>(h.object)];
    const std::uint32_t* tri = b.indices[static_cast<std::size_t>(h.object)] + 3 * h.prim;
    const float* vb = b.vertices[static_cast<std::size_t>(h.object)];
    const double w0 = 1.0 - h.u - h.v, w1 = h.u, w2 = h.v;
    glm::dvec3 pv[3];
    for (int k = 0; k < 3; ++k) {
        const float* p = vb + 4 * tri[k];
        pv[k] = glm::dvec3(p[0], p[1], p[2]);
        s.magnitude =
            std::max({s.magnitude, std::abs(pv[k].x), std::abs(pv[k].y), std::abs(pv[k].z)});
    }
    s.p = w0 * pv[0] + w1 * pv[1] + w2 * pv[2];
    const Vertex& a = o.mesh.vertices[tri[0]];
    const Vertex& bb = o.mesh.vertices[tri[1]];
    const Vertex& c = o.mesh.vertices[tri[2]];
    const glm::dvec3 nObj =
        w0 * glm::dvec3(a.normal) + w1 * glm::dvec3(bb.normal) + w2 * glm::dvec3(c.normal);
    s.nShading = b.normalMatrix[static_cast<std::size_t>(h.object)] * nObj;
    const glm::dvec3 pObj =
        w0 * glm::dvec3(a.position) + w1 * glm::dvec3(bb.position) + w2 * glm::dvec3(c.position);
    s.checkerPos = glm::dmat3(o.model) * pObj + b.checkerOffset[static_cast<std::size_t>(h.object)];
    s.uv = w0 * glm::dvec2(a.uv) + w1 * glm::dvec2(bb.uv) + w2 * glm::dvec2(c.uv);
    glm::dvec3 ng = glm::cross(pv[1] - pv[0], pv[2] - pv[0]);
    const double len = glm::length(ng);
    s.ng = len > 0.0 ? ng / len : glm::dvec3(0.0);
    s.magnitude = std::max({s.magnitude, std::abs(s.p.x), std::abs(s.p.y), std::abs(s.p.z)});
    return s;
}

// surface.glsl's surfaceFrame for a surface seen along `dir` (unit): the geometric normal
// turned towards the viewer, the shading normal turned to its side.
void orient(const Surface& s, const glm::dvec3& dir, glm::dvec3& v, glm::dvec3& n, glm::dvec3& ng) {
    v = -dir;
    ng = glm::length(s.ng) > 0.0 ? s.ng : v;
    if (glm::dot(ng, v) < 0.0) {
        ng = -ng;
    }
    const double nLen = glm::length(s.nShading);
    n = nLen > 1e-8 ? s.nShading / nLen : ng;
    if (glm::dot(n, ng) < 0.0) {
        n = -n;
    }
}

glm::dvec3 reflectDir(const glm::dvec3& v, const glm::dvec3& n) {
    return -v + 2.0 * glm::dot(n, v) * n; // GLSL reflect(-v, n)
}

struct Tracer {
    const std::vector<Object>& objects;
    const Built& b;
    const SkyModel& sky;
    double pixelAngle = 0.0;
    double farPlane = 0.0;

    // mesh.frag for a non-mirror surface: `width` is the pixel's footprint at the hit (metres).
    glm::dvec3 shadeDiffuse(const Surface& s, const glm::dvec3& dir, double width) const {
        const Object& o = objects[static_cast<std::size_t>(s.object)];
        glm::dvec3 v, n, ng;
        orient(s, dir, v, n, ng);
        glm::dvec3 albedo = o.color;
        if (o.type == MaterialType::Checker) {
            const double w = width * o.checkerScale / std::max(std::abs(glm::dot(n, v)), 0.05);
            const double t = checkerFiltered(
                glm::dvec2(s.checkerPos.x, s.checkerPos.z) * o.checkerScale, std::max(w, 1e-3));
            albedo = glm::mix(o.color, o.color2, t);
        }
        if (o.texture) {
            albedo *= o.texture->sample(s.uv);
        }
        const Sky& k = sky.sky();
        glm::dvec3 sunDir(k.sunDirection);
        sunDir = glm::length(sunDir) > 0.0 ? glm::normalize(sunDir) : glm::dvec3(0.0, 1.0, 0.0);
        const double lambert = std::max(glm::dot(n, sunDir), 0.0);
        const glm::dvec3 ambient =
            glm::mix(glm::dvec3(k.ground), glm::dvec3(k.zenith), 0.5 + 0.5 * n.y);
        return albedo * (glm::dvec3(k.sunColor) * lambert + 0.6 * ambient);
    }

    // What a mirror shows along `r` from `origin`: the environment at one bounce. `width0`
    // is the footprint at the origin and `spread` the reflected cone's angle per pixel.
    glm::dvec3 reflection(int self, const glm::dvec3& origin, const glm::dvec3& r, double width0,
                          double spread, bool excludeSelf, ReferenceStats& st) const {
        double tnear = 0.0;
        for (int tries = 0; tries < 16; ++tries) {
            Hit h = intersect(b.scene, b, origin, r, tnear, farPlane);
            if (h.object < 0) {
                break;
            }
            if (h.object == self && excludeSelf) {
                // The cube map leaves its own mirror out: step past this triangle.
                tnear = h.t + selfIntersectionOffset(h.t + glm::length(origin));
                continue;
            }
            const Object& o = objects[static_cast<std::size_t>(h.object)];
            Surface s = surfaceAt(objects, b, h);
            if (o.type == MaterialType::Mirror) {
                // One bounce: the mirror seen here shows the sky along its own reflection.
                if (h.object == self) {
                    ++st.selfHits;
                }
                glm::dvec3 v, n, ng;
                orient(s, r, v, n, ng);
                return o.color * sky.radiance(reflectDir(v, n), sunCosOuter(sky.sky(), spread));
            }
            return shadeDiffuse(s, r, width0 + h.t * spread);
        }
        return sky.radiance(r, sunCosOuter(sky.sky(), spread));
    }
};

} // namespace

ReferenceImage ReferenceRenderer::render(const Frustum& frustum, int width, int height,
                                         const ReferenceOptions& options) const {
    SPECULUM_CHECK(width >= 1 && height >= 1)
        << "ReferenceRenderer::render: size " << width << "x" << height;
    const Impl& m = *mImpl;
    Built b;
    build(m.device, m.objects, frustum.eyeWorld, b);

    const std::size_t count = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
    ReferenceImage out;
    out.image.width = width;
    out.image.height = height;
    out.image.pixels.assign(count * 4, 255);
    out.object.assign(count, -1);
    out.mirror.assign(count, 0);

    // Eye space -> world orientation: the rotation's transpose. Forward is eye -Z.
    const glm::dmat3 rot(frustum.viewRotation);
    const glm::dmat3 toWorld = glm::transpose(rot);
    const glm::dvec3 forward = toWorld * glm::dvec3(0.0, 0.0, -1.0);
    // The renderer's frame block: angular size of a pixel at the view centre.
    const double pixelAngle = (frustum.top - frustum.bottom) / frustum.nearPlane / height;
    Tracer tracer{m.objects, b, m.sky, pixelAngle, frustum.farPlane};

    auto primaryDir = [&](int x, int y) {
        const double ex = frustum.left + (x + 0.5) / width * (frustum.right - frustum.left);
        const double ey = frustum.top - (y + 0.5) / height * (frustum.top - frustum.bottom);
        return glm::normalize(toWorld * glm::dvec3(ex, ey, -frustum.nearPlane));
    };

    // Pass 1: primary hits; mirrors keep their reflection so pass 2 can measure the spread.
    std::vector<Hit> hits(count);
    std::vector<glm::dvec3> reflected(count, glm::dvec3(0.0));
    std::vector<Surface> surfaces(count);
    const int threads = options.threads > 0
                            ? options.threads
                            : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    auto parallelRows = [&](auto&& body) {
        std::atomic<int> next{0};
        std::vector<ReferenceStats> stats(static_cast<std::size_t>(threads));
        std::vector<std::thread> pool;
        for (int t = 0; t < threads; ++t) {
            pool.emplace_back([&, t] {
                for (int y = next++; y < height; y = next++) {
                    body(y, stats[static_cast<std::size_t>(t)]);
                }
            });
        }
        for (auto& th : pool) {
            th.join();
        }
        for (const ReferenceStats& s : stats) {
            out.stats.mirrorPixels += s.mirrorPixels;
            out.stats.bentReflections += s.bentReflections;
            out.stats.selfHits += s.selfHits;
            out.stats.nonFinite += s.nonFinite;
        }
    };
    parallelRows([&](int y, ReferenceStats& st) {
        for (int x = 0; x < width; ++x) {
            const std::size_t i = static_cast<std::size_t>(y) * width + x;
            const glm::dvec3 d = primaryDir(x, y);
            // The near and far planes are planes: their distance along the ray grows off-axis.
            const double c = glm::dot(d, forward);
            Hit h = intersect(b.scene, b, glm::dvec3(0.0), d, frustum.nearPlane / c,
                              frustum.farPlane / c);
            hits[i] = h;
            if (h.object < 0) {
                continue;
            }
            out.object[i] = h.object;
            surfaces[i] = surfaceAt(m.objects, b, h);
            if (m.objects[static_cast<std::size_t>(h.object)].type == MaterialType::Mirror) {
                out.mirror[i] = 1;
                ++st.mirrorPixels;
                glm::dvec3 v, n, ng;
                orient(surfaces[i], d, v, n, ng);
                reflected[i] = reflectDir(v, n);
            }
        }
    });

    parallelRows([&](int y, ReferenceStats& st) {
        for (int x = 0; x < width; ++x) {
            const std::size_t i = static_cast<std::size_t>(y) * width + x;
            const glm::dvec3 d = primaryDir(x, y);
            const Hit& h = hits[i];
            glm::dvec3 color;
            if (h.object < 0) {
                color = m.sky.radiance(d, sunCosOuter(m.sky.sky(), pixelAngle));
            } else if (!out.mirror[i]) {
                color = tracer.shadeDiffuse(surfaces[i], d, h.t * pixelAngle);
            } else {
                // Ray cone: the angle to the neighbouring pixels' reflections on this mirror.
                const glm::dvec3 r0 = reflected[i];
                double spread = 0.0;
                bool any = false;
                auto along = [&](int nx, int ny) {
                    if (nx < 0 || ny < 0 || nx >= width || ny >= height) {
                        return;
                    }
                    const std::size_t j = static_cast<std::size_t>(ny) * width + nx;
                    if (out.object[j] != h.object) {
                        return;
                    }
                    const double cosA = std::clamp(glm::dot(r0, reflected[j]), -1.0, 1.0);
                    spread = std::max(spread, std::acos(cosA));
                    any = true;
                };
                along(x + 1, y);
                along(x - 1, y);
                along(x, y + 1);
                along(x, y - 1);
                spread = any ? std::max(spread, pixelAngle) : pixelAngle;
                const Surface& s = surfaces[i];
                const Object& o = m.objects[static_cast<std::size_t>(h.object)];
                glm::dvec3 v, n, ng;
                orient(s, d, v, n, ng);
                glm::dvec3 r = r0;
                glm::dvec3 env;
                if (options.reflections == Reflections::FromCentre) {
                    env = tracer.reflection(h.object, b.centre[static_cast<std::size_t>(h.object)],
                                            r, h.t * pixelAngle, spread, true, st);
                } else {
                    // Interpolated normals reflect some grazing rays below the flat triangle:
                    // bend them into its plane (the least change that lets the ray leave).
                    const double below = glm::dot(r, ng);
                    constexpr double kLeave = 1e-6; // radians above the plane: float-safe
                    if (below < kLeave) {
                        r = glm::normalize(r - (below - kLeave) * ng);
                        ++st.bentReflections;
                    }
                    const glm::dvec3 origin = s.p + ng * selfIntersectionOffset(s.magnitude);
                    env =
                        tracer.reflection(h.object, origin, r, h.t * pixelAngle, spread, false, st);
                }
                color = o.color * env;
            }
            auto px = displayColor(color);
            if (px[0] == 255 && px[1] == 0 && px[2] == 255 &&
                !(std::isfinite(color.x) && std::isfinite(color.y) && std::isfinite(color.z))) {
                ++st.nonFinite;
            }
            std::uint8_t* p = &out.image.pixels[i * 4];
            p[0] = px[0];
            p[1] = px[1];
            p[2] = px[2];
            p[3] = 255;
        }
    });
    return out;
}

} // namespace speculum::raytrace

#include <epoxy/gl.h>

#include "env_map.h"

#include "speculum/common/check.h"
#include "speculum/common/cube_map.h"

#include <glm/gtc/matrix_transform.hpp>

#include <algorithm>
#include <bit>
#include <cmath>
#include <numbers>

namespace speculum::node {

namespace {

// Cells of the generation (texel granularity): small enough that a moving object's cap costs
// little more than its area, large enough that a region's edge, moving a texel a frame, stays
// inside cells rendered already for a dozen frames.
constexpr int kTexelCell = 16;

int blockSizeOf(RegionMode mode) {
    switch (mode) {
    case RegionMode::Block8:
        return 8;
    case RegionMode::Block16:
        return 16;
    case RegionMode::Block64:
        return 64;
    default:
        return 0;
    }
}

constexpr glm::ivec4 kEmptyRect(1 << 30, 1 << 30, -1, -1);

void grow(glm::ivec4& r, int x, int y) {
    r = glm::ivec4(std::min(r.x, x), std::min(r.y, y), std::max(r.z, x), std::max(r.w, y));
}

bool empty(const glm::ivec4& r) {
    return r.z < r.x || r.w < r.y;
}

// Face-plane coordinate range (tan of the azimuth about `pole`, measured from `forward`
// towards `axis`) of a cap of angular radius alpha around `dir`, clipped to the face's
// [-1, 1]. False when the cap misses the face's wedge. A cap of radius alpha around a point at
// polar angle theta spans azimuths within asin(sin alpha / sin theta) of its own, unless it
// contains the pole, when it spans all of them.
bool capRange(const glm::dvec3& dir, const glm::dvec3& forward, const glm::dvec3& axis,
              const glm::dvec3& pole, double alpha, double& lo, double& hi) {
    constexpr double kPi = std::numbers::pi;
    constexpr double kQuarter = kPi / 4.0;
    const double polar = std::acos(std::clamp(glm::dot(dir, pole), -1.0, 1.0));
    if (alpha >= polar || alpha >= kPi - polar) {
        lo = -1.0;
        hi = 1.0;
        return true;
    }
    const double delta = std::asin(std::min(1.0, std::sin(alpha) / std::sin(polar)));
    const double phi = std::atan2(glm::dot(dir, axis), glm::dot(dir, forward));
    bool any = false;
    double a0 = kQuarter, a1 = -kQuarter;
    for (int k = -1; k <= 1; ++k) {
        const double a = std::max(phi - delta + 2.0 * kPi * k, -kQuarter);
        const double b = std::min(phi + delta + 2.0 * kPi * k, kQuarter);
        if (a <= b) {
            any = true;
            a0 = std::min(a0, a);
            a1 = std::max(a1, b);
        }
    }
    if (!any) {
        return false;
    }
    lo = std::tan(a0);
    hi = std::tan(a1);
    return true;
}

// What a rectangle of generate() costs beyond its texels, in texels of this scene's environment
// on llvmpipe (measured at 512 texels a face: a face drawn as four 256 x 256 rectangles cost
// 1.3x one 512 x 512 draw, as 64 tiles of 64 x 64 1.9x): per draw, the environment's transform
// and set-up, taken as 1/32 of the face's texels (its primitives cover the face: the floor and
// sky span it), and per 64 x 64 bin the draw touches, its binning and the partial blocks at the
// scissor's edges, kBinTexels. Rectangles are merged into their bounds (with every rectangle
// those bounds then touch: they stay disjoint) wherever the texels that adds cost less than
// what it saves, cheapest merge first: a disc of cells is one draw, not one per cell row
// (sphere tile 1 at 512: 1.31 -> 1.19 x e x full).
constexpr std::int64_t kBinTexels = 1024;
constexpr int kBinSize = 64;
std::int64_t rectCost(const glm::ivec4& r, std::int64_t drawTexels) {
    const std::int64_t bins = static_cast<std::int64_t>(r.z / kBinSize - r.x / kBinSize + 1) *
                              (r.w / kBinSize - r.y / kBinSize + 1);
    return static_cast<std::int64_t>(r.z - r.x + 1) * (r.w - r.y + 1) + kBinTexels * bins +
           drawTexels;
}
bool overlaps(const glm::ivec4& a, const glm::ivec4& b) {
    return a.x <= b.z && b.x <= a.z && a.y <= b.w && b.y <= a.w;
}
glm::ivec4 bounds(const glm::ivec4& a, const glm::ivec4& b) {
    return {std::min(a.x, b.x), std::min(a.y, b.y), std::max(a.z, b.z), std::max(a.w, b.w)};
}
// The search is cubic in the rectangles: past kMergeRects they are left as they are, and past
// kMaxRects (scattered cells) one draw over their bounds costs less than many small ones.
constexpr std::size_t kMergeRects = 24;
constexpr std::size_t kMaxRects = 48;
void limitRects(std::vector<glm::ivec4>& rects, int res) {
    const std::int64_t draw = static_cast<std::int64_t>(res) * res / 32;
    if (rects.size() > kMaxRects) {
        glm::ivec4 all = kEmptyRect;
        for (const glm::ivec4& q : rects) {
            grow(all, q.x, q.y);
            grow(all, q.z, q.w);
        }
        rects.assign(1, all);
        return;
    }
    if (rects.size() > kMergeRects) {
        return;
    }
    std::vector<char> taken(rects.size()), bestTaken;
    for (;;) {
        std::int64_t bestGain = 0;
        glm::ivec4 bestRect{};
        for (std::size_t i = 0; i < rects.size(); ++i) {
            for (std::size_t j = i + 1; j < rects.size(); ++j) {
                std::fill(taken.begin(), taken.end(), 0);
                taken[i] = taken[j] = 1;
                glm::ivec4 u = bounds(rects[i], rects[j]);
                std::int64_t before = rectCost(rects[i], draw) + rectCost(rects[j], draw);
                for (bool grew = true; grew;) {
                    grew = false;
                    for (std::size_t k = 0; k < rects.size(); ++k) {
                        if (!taken[k] && overlaps(u, rects[k])) {
                            taken[k] = 1;
                            u = bounds(u, rects[k]);
                            before += rectCost(rects[k], draw);
                            grew = true;
                        }
                    }
                }
                if (const std::int64_t gain = before - rectCost(u, draw); gain > bestGain) {
                    bestGain = gain;
                    bestRect = u;
                    bestTaken = taken;
                }
            }
        }
        if (bestGain <= 0) {
            return;
        }
        std::vector<glm::ivec4> kept{bestRect};
        for (std::size_t k = 0; k < rects.size(); ++k) {
            if (!bestTaken[k]) {
                kept.push_back(rects[k]);
            }
        }
        rects = std::move(kept);
        taken.resize(rects.size());
    }
}

// A scissored depth clear is drawn as a quad on llvmpipe (Mesa's state tracker does so for a
// driver without scissored clears), about as dear per texel as the sky: a whole face with its
// scissor one row short cost ~20 % more than the whole face, ~3 ns a texel at 512. A whole-face
// clear, the first command of the face's scene, is a memset and a clear command per 64 x 64 bin,
// paid whatever the rectangles cover: for the thin disk's small rectangles (one face of 36,864
// texels at 512, 14 %) the two could not be told apart. From a quarter of the face on the whole
// clear wins (the sphere's faces, 37 % and more: tile 4 1.60 -> 1.50 x e x full).
constexpr double kWholeClearShare = 1.0 / 4.0;
bool wholeFaceClear(const std::vector<glm::ivec4>& rects, int res) {
    std::int64_t texels = 0;
    for (const glm::ivec4& r : rects) {
        texels += static_cast<std::int64_t>(r.z - r.x + 1) * (r.w - r.y + 1);
    }
    return static_cast<double>(texels) >= kWholeClearShare * res * res;
}

int texelOf(double u, int res) {
    // Face-plane coordinate u in [-1, 1] to texel column; one texel of padding on either side
    // (the caller) absorbs the rounding of both this and the rasteriser.
    return static_cast<int>(std::floor((u + 1.0) * 0.5 * res));
}

} // namespace

Frustum cubeFaceFrustum(int face, const glm::dvec3& center, double nearPlane, double farPlane) {
    SPECULUM_CHECK(face >= 0 && face < 6) << "cubeFaceFrustum: face " << face;
    // Up = the face's t axis puts texel row 0 (t = 0) at the bottom of the framebuffer, and
    // right = forward x up is then its s axis: the layer is written the way GL samples it.
    const CubeFaceBasis basis = cubeFaceBasis(static_cast<CubeFace>(face));
    Frustum f;
    f.viewRotation = glm::lookAt(glm::dvec3(0.0), basis.forward, basis.tAxis);
    f.eyeWorld = center;
    f.view = f.viewRotation * glm::translate(glm::dmat4(1.0), -center);
    f.left = f.bottom = -nearPlane;
    f.right = f.top = nearPlane;
    f.nearPlane = nearPlane;
    f.farPlane = farPlane;
    f.projection = glm::frustum(f.left, f.right, f.bottom, f.top, nearPlane, farPlane);
    return f;
}

Frustum cubeFaceSubFrustum(int face, const glm::dvec3& center, double nearPlane, double farPlane,
                           int res, const glm::ivec4& rect) {
    Frustum f = cubeFaceFrustum(face, center, nearPlane, farPlane);
    const double r = static_cast<double>(res);
    f.left = nearPlane * (2.0 * rect.x / r - 1.0);
    f.right = nearPlane * (2.0 * (rect.z + 1) / r - 1.0);
    f.bottom = nearPlane * (2.0 * rect.y / r - 1.0);
    f.top = nearPlane * (2.0 * (rect.w + 1) / r - 1.0);
    f.projection = glm::frustum(f.left, f.right, f.bottom, f.top, nearPlane, farPlane);
    return f;
}

glm::ivec4 capFaceRect(int face, const glm::dvec3& dir, double alpha, int res) {
    const CubeFaceBasis b = cubeFaceBasis(static_cast<CubeFace>(face));
    double s0, s1, t0, t1;
    if (!capRange(dir, b.forward, b.sAxis, b.tAxis, alpha, s0, s1) ||
        !capRange(dir, b.forward, b.tAxis, b.sAxis, alpha, t0, t1)) {
        return kEmptyRect;
    }
    return glm::ivec4(std::max(0, texelOf(s0, res) - 1), std::max(0, texelOf(t0, res) - 1),
                      std::min(res - 1, texelOf(s1, res) + 1),
                      std::min(res - 1, texelOf(t1, res) + 1));
}

EnvProbe::EnvProbe(std::size_t object, int slot, std::string name, const RenderSettings& settings)
    : mObject(object), mSlot(slot), mName(std::move(name)), mSettings(settings),
      mRes(settings.envResolution), mBlock(blockSizeOf(settings.region)),
      mCell(std::min(mRes, mBlock > 0 ? mBlock : kTexelCell)) {
    SPECULUM_CHECK(mRes >= 1 && mRes <= 8192) << "EnvProbe: resolution " << mRes;
    mCube = gl::createTexture(GL_TEXTURE_CUBE_MAP);
    const GLuint cube = mCube.get();
    // Half float: radiance above 1 (the sun) survives to the mirror's tone mapping. RGBA8 is
    // sRGB-encoded (GL_FRAMEBUFFER_SRGB while rendering, decoded by the sampler before
    // filtering): 8 bits keep their precision near black; radiance above 1 clips.
    mLevels =
        mSettings.envFilter == EnvFilter::Mipmap ? std::bit_width(static_cast<unsigned>(mRes)) : 1;
    glTextureStorage2D(cube, mLevels, srgbTarget() ? GL_SRGB8_ALPHA8 : GL_RGBA16F, mRes, mRes);
    glTextureParameteri(cube, GL_TEXTURE_MIN_FILTER,
                        mLevels > 1 ? GL_LINEAR_MIPMAP_LINEAR : GL_LINEAR);
    glTextureParameteri(cube, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTextureParameteri(cube, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTextureParameteri(cube, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    // Texels outside the region are never read with a non-zero weight; zero (not garbage, which
    // could be NaN and poison a 0-weight tap) keeps that harmless. Later, stale texels of an
    // older environment stay there: finite, so just as harmless.
    const float zero[4] = {0, 0, 0, 0};
    for (int level = 0; level < mLevels; ++level) {
        glClearTexImage(cube, level, GL_RGBA, GL_FLOAT, zero);
    }
    mDepth = gl::createRenderbuffer();
    glNamedRenderbufferStorage(mDepth.get(), GL_DEPTH_COMPONENT24, mRes, mRes);
    mFbo = gl::createFramebuffer();
    glNamedFramebufferRenderbuffer(mFbo.get(), GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, mDepth.get());
    mSamplesQuery = gl::createQuery(GL_SAMPLES_PASSED);

    mWords = (mRes + 63) / 64;
    // Texels just beyond each edge, as runs on the neighbour face: the texels along a shared
    // edge pair one to one, so the map is linear in the index along the edge (checked at its
    // middle against wrapTexel, the one definition).
    for (int f = 0; f < 6; ++f) {
        for (int e = 0; e < 4; ++e) {
            auto beyond = [&](int i) {
                const int x = e == 0 ? -1 : e == 1 ? mRes : i;
                const int y = e == 2 ? -1 : e == 3 ? mRes : i;
                return wrapTexel(static_cast<CubeFace>(f), x, y, mRes);
            };
            const CubeTexel a = beyond(0), b = beyond(mRes - 1);
            EdgeWrap& w = mEdgeWrap[static_cast<std::size_t>(f)][static_cast<std::size_t>(e)];
            const int n = std::max(1, mRes - 1);
            w = {static_cast<int>(a.face), a.x, a.y, (b.x - a.x) / n, (b.y - a.y) / n};
            const int mid = mRes / 2;
            const CubeTexel m = beyond(mid);
            SPECULUM_CHECK(b.face == a.face && m.face == a.face && m.x == w.x0 + w.dx * mid &&
                           m.y == w.y0 + w.dy * mid)
                << "EnvProbe: edge " << e << " of face " << f << " does not wrap linearly";
        }
    }
    const std::size_t words = static_cast<std::size_t>(6) * mRes * mWords;
    mValid.assign(words, 0);
    mMarks.assign(words, 0);
    mMarkRect.fill(kEmptyRect);
    if (mSettings.region == RegionMode::Full) {
        // Strategy 3: the region is the whole map, always.
        mNeeded.assign(words, 0);
        for (int f = 0; f < 6; ++f) {
            for (int y = 0; y < mRes; ++y) {
                for (int x = 0; x < mRes; ++x) {
                    setBit(row(mNeeded, f, y), x);
                }
            }
        }
        mNeedRect.fill(glm::ivec4(0, 0, mRes - 1, mRes - 1));
        mNeedCount.fill(static_cast<std::uint64_t>(mRes) * mRes);
        mHaveRegion = true;
    } else {
        mNeeded.assign(words, 0);
        mNeedRect.fill(kEmptyRect);
        mNeedCount.fill(0);
    }
    computePending();
}

bool EnvProbe::regionWanted(std::uint64_t regionKey, bool force) const {
    if (mSettings.region == RegionMode::Full) {
        return false; // the whole map: no region to identify
    }
    return force || !mHaveRegion || regionKey != mRegionKey;
}

void EnvProbe::clearRect(std::vector<std::uint64_t>& bits, int face, const glm::ivec4& rect) {
    if (empty(rect)) {
        return;
    }
    const int k0 = rect.x >> 6, k1 = rect.z >> 6;
    for (int y = rect.y; y <= rect.w; ++y) {
        std::uint64_t* r = row(bits, face, y);
        for (int k = k0; k <= k1; ++k) {
            // Bits of word k inside [rect.x, rect.z].
            const int lo = std::max(rect.x - 64 * k, 0), hi = std::min(rect.z - 64 * k, 63);
            const std::uint64_t mask =
                (hi == 63 ? ~std::uint64_t{0} : ((std::uint64_t{1} << (hi + 1)) - 1)) &
                ~((std::uint64_t{1} << lo) - 1);
            r[k] &= ~mask;
        }
    }
}

void EnvProbe::clearRegion() {
    mGuessing = false;
    for (int f = 0; f < 6; ++f) {
        clearRect(mMarks, f, mMarkRect[static_cast<std::size_t>(f)]);
        clearRect(mNeeded, f, mNeedRect[static_cast<std::size_t>(f)]);
        mMarkRect[static_cast<std::size_t>(f)] = kEmptyRect;
        mNeedRect[static_cast<std::size_t>(f)] = kEmptyRect;
        mNeedCount[static_cast<std::size_t>(f)] = 0;
    }
    mBorderMarks.clear();
}

void EnvProbe::finishRegion() {
    dilateMarks();
    coarsen();
    countRegion();
    mHaveRegion = true;
    computePending();
}

void EnvProbe::setBits(std::uint64_t* r, int x0, int x1) {
    for (int k = x0 >> 6; k <= (x1 >> 6); ++k) {
        const int lo = std::max(x0 - 64 * k, 0), hi = std::min(x1 - 64 * k, 63);
        r[k] |= (hi == 63 ? ~std::uint64_t{0} : ((std::uint64_t{1} << (hi + 1)) - 1)) &
                ~((std::uint64_t{1} << lo) - 1);
    }
}

void EnvProbe::beginSamples() {
    clearRegion();
}

void EnvProbe::finishSamples() {
    // addSamples marked the widened boxes into mNeeded itself: no marks to widen.
    coarsen();
    countRegion();
    mHaveRegion = true;
    mRegionGuessed = true;
    computePending();
}

namespace {
// The same view's corner rays land on its own frustum's edges up to rounding of the clip
// transform (~1e-15 relative in double): this slack keeps an unturned view inside.
constexpr double kSameViewSlack = 1e-9;

bool cornersInside(const std::array<glm::dvec3, 4>& corners, const glm::dmat4& viewProjRot,
                   double slack) {
    for (const glm::dvec3& ray : corners) {
        const glm::dvec4 p = viewProjRot * glm::dvec4(ray, 1.0);
        const double w = p.w * (1.0 + slack);
        if (!(p.w > 0.0) || std::abs(p.x) > w || std::abs(p.y) > w) {
            return false;
        }
    }
    return true;
}
} // namespace

GuessDue EnvProbe::guessDue(const GuessView& now, double maxDrift) const {
    if (!mHaveRegion) {
        return GuessDue::Draw;
    }
    if (now.key == mRegionViewKey) {
        return GuessDue::Keep;
    }
    // The eye's move seen from the mirror: a point of it at least d from both eyes changes its
    // view (and so its reflected) direction by at most |move| / d.
    const double moved = glm::length(now.eye - mGuessView.eye);
    const double d = std::min(now.distance, mGuessView.distance);
    if (!mRegionGuessed || now.base != mGuessView.base || !(d > 0.0) || moved > maxDrift * d) {
        return GuessDue::Draw;
    }
    if (now.mirrorInside && mGuessView.mirrorInside) {
        return GuessDue::Check;
    }
    if (!turnedBeyondGuess(now)) {
        return GuessDue::Check;
    }
    if (!mTurnAllowed || !mGuessView.centreInside) {
        return GuessDue::Draw;
    }
    return cornersInside(now.corners, mGuessView.wideViewProjRot, 0.0) ? GuessDue::Check
                                                                       : GuessDue::Draw;
}

bool EnvProbe::turnedBeyondGuess(const GuessView& now) const {
    return !(now.mirrorInside && mGuessView.mirrorInside) &&
           !cornersInside(now.corners, mGuessView.viewProjRot, kSameViewSlack);
}

void EnvProbe::addSamples(const DirectionView& samples) {
    std::uint32_t lastTexel = ~0u, lastRadius = ~0u;
    for (int py = 0; py < samples.height; ++py) {
        const std::uint32_t* p = samples.pixels + 2 * static_cast<std::size_t>(py) * samples.stride;
        for (int px = 0; px < samples.width; ++px, p += 2) {
            if ((p[1] & 0xFFu) != samples.slot) {
                continue;
            }
            const std::uint32_t t = p[0], radius = p[1] >> 8; // s | t << 8
            if (t == lastTexel && radius == lastRadius) {
                continue; // neighbouring samples mostly repeat
            }
            lastTexel = t;
            lastRadius = radius;
            const int x = static_cast<int>(t & 0x1FFFu);
            const int y = static_cast<int>((t >> 13) & 0x1FFFu);
            const int f = static_cast<int>(t >> 26);
            if (x >= mRes || y >= mRes || f >= 6) {
                continue;
            }
            // The box stops at the face's edge: the widening adds a texel across it, and a
            // lookup that reads further beyond is a miss the verification repairs. (Caps on the
            // other faces cost more trigonometry per sample than the repairs they saved.)
            const int rx = static_cast<int>(radius & 0xFFu), ry = static_cast<int>(radius >> 8);
            markWidened(f, glm::ivec4(std::max(0, x - rx), std::max(0, y - ry),
                                      std::min(mRes - 1, x + rx), std::min(mRes - 1, y + ry)));
        }
    }
}

// The box's texels widened as dilateMarks widens marks, straight into the region: a box grown by
// one texel inside its face, and where it touches the face's edge the row or column beyond it,
// one texel longer at each end, on the neighbour face (a cube corner's missing diagonal is
// left out, as there).
void EnvProbe::markWidened(int f, const glm::ivec4& box) {
    const glm::ivec4 out(std::max(0, box.x - 1), std::max(0, box.y - 1),
                         std::min(mRes - 1, box.z + 1), std::min(mRes - 1, box.w + 1));
    for (int y = out.y; y <= out.w; ++y) {
        setBits(row(mNeeded, f, y), out.x, out.z);
    }
    glm::ivec4& need = mNeedRect[static_cast<std::size_t>(f)];
    grow(need, out.x, out.y);
    grow(need, out.z, out.w);
    // Beyond edge e, texels lo..hi along it: a run on the neighbour face's edge (edgeWrap).
    auto across = [&](int e, int lo, int hi) {
        const EdgeWrap& w = mEdgeWrap[static_cast<std::size_t>(f)][static_cast<std::size_t>(e)];
        std::uint64_t* bits = nullptr;
        for (int i = lo; i <= hi; ++i) {
            const int x = w.x0 + w.dx * i, y = w.y0 + w.dy * i;
            if (w.dy == 0 && bits == nullptr) {
                bits = row(mNeeded, w.face, y); // along the neighbour's row: one row
            }
            setBit(w.dy == 0 ? bits : row(mNeeded, w.face, y), x);
        }
        glm::ivec4& r = mNeedRect[static_cast<std::size_t>(w.face)];
        grow(r, w.x0 + w.dx * lo, w.y0 + w.dy * lo);
        grow(r, w.x0 + w.dx * hi, w.y0 + w.dy * hi);
    };
    if (box.x == 0) {
        across(0, out.y, out.w);
    }
    if (box.z == mRes - 1) {
        across(1, out.y, out.w);
    }
    if (box.y == 0) {
        across(2, out.x, out.z);
    }
    if (box.w == mRes - 1) {
        across(3, out.x, out.z);
    }
}

// mMarkRect and mBorderMarks from mMarks.
void EnvProbe::boundMarks() {
    for (int f = 0; f < 6; ++f) {
        glm::ivec4& rect = mMarkRect[static_cast<std::size_t>(f)];
        rect = kEmptyRect;
        for (int y = 0; y < mRes; ++y) {
            const std::uint64_t* r = row(mMarks, f, y);
            for (int k = 0; k < mWords; ++k) {
                if (r[k] != 0) {
                    grow(rect, 64 * k + std::countr_zero(r[k]), y);
                    grow(rect, 64 * k + 63 - std::countl_zero(r[k]), y);
                }
            }
        }
        if (empty(rect)) {
            continue;
        }
        for (int y = rect.y; y <= rect.w; ++y) {
            const std::uint64_t* r = row(mMarks, f, y);
            if (y == 0 || y == mRes - 1) {
                for (int x = rect.x; x <= rect.z; ++x) {
                    if (bit(r, x)) {
                        mBorderMarks.emplace_back(x, y, f);
                    }
                }
                continue;
            }
            if (rect.x == 0 && bit(r, 0)) {
                mBorderMarks.emplace_back(0, y, f);
            }
            if (rect.z == mRes - 1 && bit(r, mRes - 1)) {
                mBorderMarks.emplace_back(mRes - 1, y, f);
            }
        }
    }
}

void EnvProbe::markRegion(const DirectionView& view, std::uint64_t regionKey, EnvStats& stats) {
    clearRegion();
    if (mLevels > 1) {
        markMipRegion(view, stats);
        mRegionKey = regionKey;
        stats.regionUpdated = true;
        return;
    }
    // One bit per lookup: its nearest texel. Without branches (a pixel of another mirror or of
    // the background ORs a zero bit into word 0): at the silhouettes and wherever neighbouring
    // lookups change texel, branches mispredict; the bounds and edge texels are found after.
    std::uint64_t mirrorPixels = 0;
    const auto res = static_cast<std::uint32_t>(mRes);
    const auto words = static_cast<std::uint32_t>(mWords);
    const auto b = static_cast<std::uint32_t>(texelBits());
    const std::uint32_t coord = (1u << b) - 1u;
    std::uint64_t* bits = mMarks.data();
    for (int py = 0; py < view.height; ++py) {
        const std::uint32_t* p = view.pixels + static_cast<std::size_t>(py) * view.stride;
        for (int px = 0; px < view.width; ++px, ++p) {
            const std::uint32_t t = p[0];
            const std::uint32_t x = t & coord, y = (t >> b) & coord, f = (t >> (2 * b)) & 7u;
            // x, y, f out of range cannot come from region.glsl's clamp; never trusted.
            const bool on = ((t >> (2 * b + 3)) == view.slot) & (x < res) & (y < res) & (f < 6u);
            const std::size_t word =
                on ? (static_cast<std::size_t>(f) * res + y) * words + (x >> 6) : 0;
            bits[word] |= static_cast<std::uint64_t>(on) << (x & 63u);
            mirrorPixels += on;
        }
    }
    boundMarks();
    stats.mirrorPixels = mirrorPixels;
    finishRegion();
    mRegionGuessed = false;
    mRegionKey = regionKey;
    stats.regionUpdated = true;
}

// A GL_LINEAR seamless lookup reads within one texel of the nearest one, and across an edge the
// neighbour face: the region is the marks grown by one texel in all 8 directions. Inside a face
// that is three shifted ORs per row and three rows per output row; the few marks on a face's
// edge add their neighbours beyond it by direction (wrapTexel). At a cube corner the diagonal
// neighbour does not exist; its two edge neighbours stand for it.
void EnvProbe::dilateMarks() {
    const std::uint64_t lastMask =
        (mRes & 63) == 0 ? ~std::uint64_t{0} : (std::uint64_t{1} << (mRes & 63)) - 1;
    std::vector<std::uint64_t> grown(static_cast<std::size_t>(mWords));
    for (int f = 0; f < 6; ++f) {
        const glm::ivec4 m = mMarkRect[static_cast<std::size_t>(f)];
        if (empty(m)) {
            continue;
        }
        const glm::ivec4 out(std::max(0, m.x - 1), std::max(0, m.y - 1),
                             std::min(mRes - 1, m.z + 1), std::min(mRes - 1, m.w + 1));
        const int k0 = out.x >> 6, k1 = out.z >> 6;
        for (int y = out.y; y <= out.w; ++y) {
            std::fill(grown.begin(), grown.end(), std::uint64_t{0});
            for (int sy = std::max(m.y, y - 1); sy <= std::min(m.w, y + 1); ++sy) {
                const std::uint64_t* src = row(mMarks, f, sy);
                for (int k = k0; k <= k1; ++k) {
                    const std::uint64_t w = src[k];
                    const std::uint64_t below = k > 0 ? src[k - 1] >> 63 : 0;
                    const std::uint64_t above = k + 1 < mWords ? src[k + 1] << 63 : 0;
                    grown[static_cast<std::size_t>(k)] |= w | (w << 1) | below | (w >> 1) | above;
                }
            }
            std::uint64_t* dst = row(mNeeded, f, y);
            for (int k = k0; k <= k1; ++k) {
                dst[k] |= grown[static_cast<std::size_t>(k)] & (k == mWords - 1 ? lastMask : ~0ull);
            }
        }
        glm::ivec4& need = mNeedRect[static_cast<std::size_t>(f)];
        grow(need, out.x, out.y);
        grow(need, out.z, out.w);
    }
    for (const glm::ivec3& b : mBorderMarks) {
        for (int dy = -1; dy <= 1; ++dy) {
            for (int dx = -1; dx <= 1; ++dx) {
                const int nx = b.x + dx, ny = b.y + dy;
                const bool outX = nx < 0 || nx >= mRes, outY = ny < 0 || ny >= mRes;
                if (outX == outY) {
                    continue; // inside the face (done above), or a corner's missing diagonal
                }
                const CubeTexel t = wrapTexel(static_cast<CubeFace>(b.z), nx, ny, mRes);
                const int tf = static_cast<int>(t.face);
                setBit(row(mNeeded, tf, t.y), t.x);
                grow(mNeedRect[static_cast<std::size_t>(tf)], t.x, t.y);
            }
        }
    }
}

// Under mipmap (region_texel.frag, ENV_MIPMAP) a lookup reads levels floor(lod) and +1, each
// its 2x2 bilinear footprint, and across face edges (seamless) the neighbour face's texels of
// that level. The 3x3 texels of the coarser level L around the lookup's nearest hold both
// footprints (level L-1's reaches at most 2^L level-0 texels from the lookup, level L's 3x3 at
// least that far), and across an edge one texel of level L holds level L-1's half of one. A
// level-L texel averages its 2^L x 2^L level-0 block (box filter, power-of-two faces: the
// Renderer falls back to the full map otherwise): the region is every such block, so every
// coarse texel a lookup reads is made from texels that are rendered and valid.
void EnvProbe::markMipRegion(const DirectionView& view, EnvStats& stats) {
    std::uint64_t mirrorPixels = 0;
    // Per level, one byte per texel: the nearest texels of the lookups whose coarser level it
    // is. Kept between calls (fresh pages cost more than the marking) and left zero below.
    std::vector<std::vector<std::uint8_t>>& hit = mLevelHits;
    if (hit.size() != static_cast<std::size_t>(mLevels)) {
        hit.resize(static_cast<std::size_t>(mLevels));
        for (int l = 0; l < mLevels; ++l) {
            const std::size_t n = static_cast<std::size_t>(mRes >> l);
            hit[static_cast<std::size_t>(l)].assign(6 * n * n, 0);
        }
    }
    const auto res = static_cast<std::uint32_t>(mRes);
    for (int py = 0; py < view.height; ++py) {
        const std::uint32_t* p = view.pixels + 2 * static_cast<std::size_t>(py) * view.stride;
        for (int px = 0; px < view.width; ++px, p += 2) {
            const std::uint32_t t = p[0];
            const std::uint32_t x = t & 0x1FFFu, y = (t >> 13) & 0x1FFFu, f = t >> 26;
            if ((p[1] & 0x07FFFFFFu) != view.slot || x >= res || y >= res || f >= 6u) {
                continue;
            }
            const int l = std::min(static_cast<int>(p[1] >> 27), mLevels - 1);
            const std::size_t n = static_cast<std::size_t>(mRes >> l);
            hit[static_cast<std::size_t>(l)][(f * n + (y >> l)) * n + (x >> l)] = 1;
            ++mirrorPixels;
        }
    }
    auto markBlock = [&](int face, int l, int lx, int ly) {
        const int x0 = lx << l, y0 = ly << l, x1 = x0 + (1 << l) - 1, y1 = y0 + (1 << l) - 1;
        for (int y = y0; y <= y1; ++y) {
            setBits(row(mNeeded, face, y), x0, x1);
        }
        glm::ivec4& need = mNeedRect[static_cast<std::size_t>(face)];
        grow(need, x0, y0);
        grow(need, x1, y1);
    };
    for (int l = 0; l < mLevels; ++l) {
        const int n = mRes >> l;
        std::vector<std::uint8_t>& h = hit[static_cast<std::size_t>(l)];
        for (int f = 0; f < 6; ++f) {
            for (int ly = 0; ly < n; ++ly) {
                for (int lx = 0; lx < n; ++lx) {
                    std::uint8_t& at = h[(static_cast<std::size_t>(f) * n + ly) * n + lx];
                    if (!at) {
                        continue;
                    }
                    at = 0;
                    for (int dy = -1; dy <= 1; ++dy) {
                        for (int dx = -1; dx <= 1; ++dx) {
                            const int nx = lx + dx, ny = ly + dy;
                            const bool outX = nx < 0 || nx >= n, outY = ny < 0 || ny >= n;
                            if (!outX && !outY) {
                                markBlock(f, l, nx, ny);
                            } else if (outX != outY) {
                                // Across an edge: the neighbour face's texel of this level. (A
                                // corner's missing diagonal: its two edge neighbours stand in.)
                                const CubeTexel c = wrapTexel(static_cast<CubeFace>(f), nx, ny, n);
                                markBlock(static_cast<int>(c.face), l, c.x, c.y);
                            }
                        }
                    }
                }
            }
        }
    }
    stats.mirrorPixels = mirrorPixels;
    coarsen();
    countRegion();
    mHaveRegion = true;
    computePending();
}

void EnvProbe::countRegion() {
    for (int f = 0; f < 6; ++f) {
        const glm::ivec4 r = mNeedRect[static_cast<std::size_t>(f)];
        std::uint64_t count = 0;
        for (int y = r.y; !empty(r) && y <= r.w; ++y) {
            const std::uint64_t* src = row(mNeeded, f, y);
            for (int k = r.x >> 6; k <= (r.z >> 6); ++k) {
                count += static_cast<std::uint64_t>(std::popcount(src[k]));
            }
        }
        mNeedCount[static_cast<std::size_t>(f)] = count;
    }
}

void EnvProbe::coarsen() {
    if (mSettings.region == RegionMode::Texel) {
        return;
    }
    for (int f = 0; f < 6; ++f) {
        glm::ivec4& r = mNeedRect[static_cast<std::size_t>(f)];
        if (empty(r)) {
            continue;
        }
        glm::ivec4 fill = r;
        if (mSettings.region == RegionMode::WholeFace) {
            fill = glm::ivec4(0, 0, mRes - 1, mRes - 1);
        } else if (mBlock > 0) {
            // Every block holding a region texel becomes whole: find them first, then fill.
            const int bx0 = r.x / mBlock, by0 = r.y / mBlock, bx1 = r.z / mBlock,
                      by1 = r.w / mBlock;
            const int bw = bx1 - bx0 + 1;
            std::vector<std::uint8_t> touched(static_cast<std::size_t>(bw) * (by1 - by0 + 1), 0);
            for (int y = r.y; y <= r.w; ++y) {
                const std::uint64_t* src = row(mNeeded, f, y);
                for (int x = r.x; x <= r.z; ++x) {
                    if (bit(src, x)) {
                        touched[static_cast<std::size_t>((y / mBlock - by0) * bw +
                                                         (x / mBlock - bx0))] = 1;
                    }
                }
            }
            glm::ivec4 out = kEmptyRect;
            for (int by = by0; by <= by1; ++by) {
                for (int bx = bx0; bx <= bx1; ++bx) {
                    if (!touched[static_cast<std::size_t>((by - by0) * bw + bx - bx0)]) {
                        continue;
                    }
                    const int x1 = std::min(mRes - 1, bx * mBlock + mBlock - 1);
                    const int y1 = std::min(mRes - 1, by * mBlock + mBlock - 1);
                    for (int y = by * mBlock; y <= y1; ++y) {
                        for (int x = bx * mBlock; x <= x1; ++x) {
                            setBit(row(mNeeded, f, y), x);
                        }
                    }
                    grow(out, bx * mBlock, by * mBlock);
                    grow(out, x1, y1);
                }
            }
            r = out;
            continue;
        }
        // Face box / whole face: the rectangle, filled.
        for (int y = fill.y; y <= fill.w; ++y) {
            for (int x = fill.x; x <= fill.z; ++x) {
                setBit(row(mNeeded, f, y), x);
            }
        }
        r = fill;
    }
}

void EnvProbe::invalidateCap(const glm::dvec3& center, const glm::dvec3& sphereCenter,
                             double radius) {
    const glm::dvec3 rel = sphereCenter - center;
    const double dist = glm::length(rel);
    if (!(dist > radius) || !std::isfinite(dist)) {
        dropValid(-1, kEmptyRect); // around the mirror's centre
        return;
    }
    const double alpha = std::asin(std::min(1.0, radius / dist));
    const glm::dvec3 dir = rel / dist;
    for (int f = 0; f < 6; ++f) {
        dropValid(f, capFaceRect(f, dir, alpha, mRes));
    }
}

void EnvProbe::dropValid(int face, const glm::ivec4& rect) {
    const float zero[4] = {0, 0, 0, 0};
    if (face < 0) {
        std::fill(mValid.begin(), mValid.end(), std::uint64_t{0});
        if (mZeroInvalid && mHaveMap) {
            glClearTexImage(mCube.get(), 0, GL_RGBA, GL_FLOAT, zero);
        }
        return;
    }
    clearRect(mValid, face, rect);
    if (mZeroInvalid && mHaveMap && !empty(rect)) {
        glClearTexSubImage(mCube.get(), 0, rect.x, rect.y, face, rect.z - rect.x + 1,
                           rect.w - rect.y + 1, 1, GL_RGBA, GL_FLOAT, zero);
    }
}

void EnvProbe::acceptGuess(std::uint64_t regionKey, std::uint64_t mirrorPixels, EnvStats& stats) {
    mGuessing = false;
    mRegionKey = regionKey;
    stats.mirrorPixels = mirrorPixels;
    stats.regionUpdated = true;
}

void EnvProbe::invalidate(const glm::dvec3& center, const std::vector<EnvOccupant>& occupants,
                          bool force) {
    mShadedTexels = 0;
    mRenderedTexels = 0;
    mFacesRendered = 0;
    const bool full = mSettings.region == RegionMode::Full;
    bool all =
        force || !mHaveValid || center != mValidCenter || occupants.size() != mValidFor.size();
    for (std::size_t i = 0; !all && i < occupants.size(); ++i) {
        if (i == mObject) {
            continue;
        }
        const EnvOccupant& now = occupants[i];
        const EnvOccupant& was = mValidFor[i];
        if (now.model == was.model && now.meshVersion == was.meshVersion &&
            now.drawn == was.drawn) {
            continue;
        }
        if (full) {
            all = true; // strategy 3 as the paper counts it: any change, the whole map
            break;
        }
        if (was.drawn) {
            invalidateCap(center, was.center, was.radius);
        }
        if (now.drawn) {
            invalidateCap(center, now.center, now.radius);
        }
    }
    if (all) {
        dropValid(-1, kEmptyRect);
    }
    mHaveValid = true;
    mValidCenter = center;
    mValidFor = occupants;
    computePending();
}

void EnvProbe::computePending() {
    for (int f = 0; f < 6; ++f) {
        const glm::ivec4 r = mNeedRect[static_cast<std::size_t>(f)];
        glm::ivec4 out = kEmptyRect;
        std::uint64_t count = 0;
        for (int y = r.y; !empty(r) && y <= r.w; ++y) {
            const std::uint64_t* need = row(mNeeded, f, y);
            const std::uint64_t* valid = row(mValid, f, y);
            for (int k = r.x >> 6; k <= (r.z >> 6); ++k) {
                const std::uint64_t todo = need[k] & ~valid[k];
                if (todo == 0) {
                    continue;
                }
                count += static_cast<std::uint64_t>(std::popcount(todo));
                grow(out, 64 * k + std::countr_zero(todo), y);
                grow(out, 64 * k + 63 - std::countl_zero(todo), y);
            }
        }
        mPendingRect[static_cast<std::size_t>(f)] = out;
        mPendingCount[static_cast<std::size_t>(f)] = count;
    }
}

// The next view's region is guessed as this one's grown by a cell all round: the cells of that
// margin that are not wholly valid are rendered now, so a region edge that moves a few texels
// by the next frame finds its texels valid instead of costing a repair.
void EnvProbe::guessAhead() {
    const int c = mCell;
    const int n = (mRes + c - 1) / c; // cells per face side
    auto at = [n](int f, int cx, int cy) {
        return (static_cast<std::size_t>(f) * n + cy) * n + cx;
    };
    std::vector<std::uint8_t> need(static_cast<std::size_t>(6) * n * n, 0);
    std::vector<std::uint8_t> want(need.size(), 0);
    for (int f = 0; f < 6; ++f) {
        const glm::ivec4 r = mNeedRect[static_cast<std::size_t>(f)];
        for (int y = r.y; !empty(r) && y <= r.w; ++y) {
            const std::uint64_t* bits = row(mNeeded, f, y);
            for (int x = r.x; x <= r.z; ++x) {
                if (bit(bits, x)) {
                    need[at(f, x / c, y / c)] = 1;
                    x = std::min(r.z, (x / c + 1) * c - 1); // the rest of this cell is decided
                }
            }
        }
    }
    // The margin: a cell's 8 neighbours in its face, and across an edge the neighbour face's
    // cells along that edge (found by stepping the edge's middle texel across it).
    for (int f = 0; f < 6; ++f) {
        for (int cy = 0; cy < n; ++cy) {
            for (int cx = 0; cx < n; ++cx) {
                if (!need[at(f, cx, cy)]) {
                    continue;
                }
                for (int dy = -1; dy <= 1; ++dy) {
                    for (int dx = -1; dx <= 1; ++dx) {
                        const int nx = cx + dx, ny = cy + dy;
                        if (nx >= 0 && ny >= 0 && nx < n && ny < n) {
                            want[at(f, nx, ny)] = 1;
                        }
                    }
                }
                const int midX = std::min(mRes - 1, cx * c + c / 2);
                const int midY = std::min(mRes - 1, cy * c + c / 2);
                const glm::ivec2 beyond[4] = {{-1, midY}, {mRes, midY}, {midX, -1}, {midX, mRes}};
                const bool atEdge[4] = {cx == 0, cx == n - 1, cy == 0, cy == n - 1};
                for (int e = 0; e < 4; ++e) {
                    if (!atEdge[e]) {
                        continue;
                    }
                    const CubeTexel t =
                        wrapTexel(static_cast<CubeFace>(f), beyond[e].x, beyond[e].y, mRes);
                    const int tf = static_cast<int>(t.face);
                    for (int d = -1; d <= 1; ++d) {
                        // Along the neighbour's edge: whichever of x, y is not at its border.
                        const bool alongX = t.y == 0 || t.y == mRes - 1;
                        const int ax = t.x / c + (alongX ? d : 0);
                        const int ay = t.y / c + (alongX ? 0 : d);
                        if (ax >= 0 && ay >= 0 && ax < n && ay < n) {
                            want[at(tf, ax, ay)] = 1;
                        }
                    }
                }
            }
        }
    }
    for (int f = 0; f < 6; ++f) {
        std::vector<glm::ivec4>& out = mGuessRects[static_cast<std::size_t>(f)];
        out.clear();
        for (int cy = 0; cy < n; ++cy) {
            int run = -1;
            for (int cx = 0; cx <= n; ++cx) {
                bool stale = false;
                if (cx < n && want[at(f, cx, cy)]) {
                    // Wanted and not wholly valid.
                    const int x1 = std::min(mRes - 1, cx * c + c - 1);
                    for (int y = cy * c; y <= std::min(mRes - 1, cy * c + c - 1) && !stale; ++y) {
                        const std::uint64_t* v = row(mValid, f, y);
                        for (int x = cx * c; x <= x1 && !stale; ++x) {
                            stale = !bit(v, x);
                        }
                    }
                }
                if (stale && run < 0) {
                    run = cx;
                } else if (!stale && run >= 0) {
                    out.emplace_back(run * c, cy * c, std::min(mRes - 1, cx * c - 1),
                                     std::min(mRes - 1, cy * c + c - 1));
                    run = -1;
                }
            }
        }
        limitRects(out, mRes);
    }
    mGuessing = true;
}

glm::ivec4 EnvProbe::pixelsReadingPending(const DirectionView& view) const {
    // Cells holding a pending texel, grown by a cell: a lookup's footprint reaches one texel past
    // its nearest, so into the next cell at most. A lookup on a face's edge can read the
    // neighbour face: it counts if any other face has pending texels.
    const int c = mCell;
    const int n = (mRes + c - 1) / c;
    std::vector<std::uint8_t> hot(static_cast<std::size_t>(6) * n * n, 0);
    std::array<bool, 6> facePending{};
    for (int f = 0; f < 6; ++f) {
        const glm::ivec4 r = mPendingRect[static_cast<std::size_t>(f)];
        facePending[static_cast<std::size_t>(f)] = mPendingCount[static_cast<std::size_t>(f)] > 0;
        for (int y = r.y; !empty(r) && y <= r.w; ++y) {
            const std::uint64_t* need = row(mNeeded, f, y);
            const std::uint64_t* valid = row(mValid, f, y);
            for (int x = r.x; x <= r.z; ++x) {
                if (bit(need, x) && !bit(valid, x)) {
                    for (int dy = -1; dy <= 1; ++dy) {
                        for (int dx = -1; dx <= 1; ++dx) {
                            const int cx = x / c + dx, cy = y / c + dy;
                            if (cx >= 0 && cy >= 0 && cx < n && cy < n) {
                                hot[(static_cast<std::size_t>(f) * n + cy) * n + cx] = 1;
                            }
                        }
                    }
                }
            }
        }
    }
    glm::ivec4 out = kEmptyRect;
    const auto b = static_cast<std::uint32_t>(texelBits());
    const std::uint32_t coord = (1u << b) - 1u;
    for (int py = 0; py < view.height; ++py) {
        const std::uint32_t* p = view.pixels + static_cast<std::size_t>(py) * view.stride;
        for (int px = 0; px < view.width; ++px, ++p) {
            if ((p[0] >> (2 * b + 3)) != view.slot) {
                continue;
            }
            const int x = static_cast<int>(p[0] & coord);
            const int y = static_cast<int>((p[0] >> b) & coord);
            const int f = static_cast<int>((p[0] >> (2 * b)) & 7u);
            if (x >= mRes || y >= mRes || f >= 6) {
                continue;
            }
            bool reads = hot[(static_cast<std::size_t>(f) * n + y / c) * n + x / c] != 0;
            if (!reads && (x == 0 || y == 0 || x == mRes - 1 || y == mRes - 1)) {
                for (int g = 0; g < 6 && !reads; ++g) {
                    reads = g != f && facePending[static_cast<std::size_t>(g)];
                }
            }
            if (reads) {
                grow(out, px, py);
            }
        }
    }
    return out;
}

bool EnvProbe::mapWanted() const {
    if (!mHaveMap) {
        return true;
    }
    if (mGuessing) {
        return std::any_of(mGuessRects.begin(), mGuessRects.end(),
                           [](const std::vector<glm::ivec4>& r) { return !r.empty(); });
    }
    return std::any_of(mPendingCount.begin(), mPendingCount.end(),
                       [](std::uint64_t n) { return n > 0; });
}

// The cells (mCell x mCell texels) holding a region texel that is not valid, merged into
// rectangles: runs of cells along a cell row, stacked while the run below is the same.
void EnvProbe::pendingRects(int face, std::vector<glm::ivec4>& rects) const {
    rects.clear();
    const glm::ivec4 r = mPendingRect[static_cast<std::size_t>(face)];
    if (empty(r)) {
        return;
    }
    const int c = mCell;
    const int cx0 = r.x / c, cx1 = r.z / c, cy0 = r.y / c, cy1 = r.w / c;
    const int cw = cx1 - cx0 + 1;
    std::vector<std::uint8_t> cells(static_cast<std::size_t>(cw) * (cy1 - cy0 + 1), 0);
    for (int y = r.y; y <= r.w; ++y) {
        const std::uint64_t* need = row(mNeeded, face, y);
        const std::uint64_t* valid = row(mValid, face, y);
        for (int k = r.x >> 6; k <= (r.z >> 6); ++k) {
            std::uint64_t todo = need[k] & ~valid[k];
            while (todo) {
                const int x = 64 * k + std::countr_zero(todo);
                cells[static_cast<std::size_t>((y / c - cy0) * cw + (x / c - cx0))] = 1;
                // The rest of this cell's bits in the word are decided: skip them.
                const int cellEnd = std::min(64 * k + 63, (x / c + 1) * c - 1) - 64 * k;
                todo &= cellEnd == 63 ? 0 : ~((std::uint64_t{2} << cellEnd) - 1);
            }
        }
    }
    std::vector<std::size_t> open; // rects ending on the previous cell row
    for (int cy = cy0; cy <= cy1; ++cy) {
        std::vector<std::size_t> next;
        for (int cx = cx0; cx <= cx1; ++cx) {
            if (!cells[static_cast<std::size_t>((cy - cy0) * cw + cx - cx0)]) {
                continue;
            }
            int end = cx;
            while (end + 1 <= cx1 &&
                   cells[static_cast<std::size_t>((cy - cy0) * cw + end + 1 - cx0)]) {
                ++end;
            }
            const glm::ivec4 run(cx * c, cy * c, std::min(mRes - 1, end * c + c - 1),
                                 std::min(mRes - 1, cy * c + c - 1));
            auto same = std::find_if(open.begin(), open.end(), [&](std::size_t k) {
                return rects[k].x == run.x && rects[k].z == run.z;
            });
            if (same != open.end()) {
                rects[*same].w = run.w;
                next.push_back(*same);
            } else {
                rects.push_back(run);
                next.push_back(rects.size() - 1);
            }
            cx = end;
        }
        open = std::move(next);
    }
    limitRects(rects, mRes);
}

void EnvProbe::generate(const glm::dvec3& center, double nearPlane, double farPlane,
                        const std::function<void(const Frustum&, const Frustum&)>& draw,
                        EnvStats& stats) {
    glBindFramebuffer(GL_FRAMEBUFFER, mFbo.get());
    glViewport(0, 0, mRes, mRes);
    const GLenum drawBuffers[1] = {GL_COLOR_ATTACHMENT0};
    glNamedFramebufferDrawBuffers(mFbo.get(), 1, drawBuffers);
    glDisable(GL_STENCIL_TEST);
    glEnable(GL_SCISSOR_TEST);
    setSrgbWrite(srgbTarget());
    std::vector<glm::ivec4> rects;
    int facesDrawn = 0;
    // One query over the whole generation: waiting for a result per rectangle ends llvmpipe's
    // scene there, and the draws after it start a new one (the thin disk's tile 1: 1.41 ms of
    // generation with a query per rectangle, 0.76 ms with one).
    glBeginQuery(GL_SAMPLES_PASSED, mSamplesQuery.get());
    for (int f = 0; f < 6; ++f) {
        const auto fi = static_cast<std::size_t>(f);
        if (mGuessing) {
            rects = mGuessRects[fi];
        } else if (mPendingCount[fi] > 0) {
            pendingRects(f, rects);
        } else {
            rects.clear();
        }
        if (rects.empty()) {
            continue; // step 3: nothing to render here (culled, or still valid)
        }
        glNamedFramebufferTextureLayer(mFbo.get(), GL_COLOR_ATTACHMENT0, mCube.get(), 0, f);
        const Frustum face = cubeFaceFrustum(f, center, nearPlane, farPlane);
        glDepthMask(GL_TRUE);
        glClearDepth(1.0);
        const bool wholeClear = wholeFaceClear(rects, mRes);
        if (wholeClear) {
            glDisable(GL_SCISSOR_TEST);
            glClear(GL_DEPTH_BUFFER_BIT);
            glEnable(GL_SCISSOR_TEST);
        }
        for (const glm::ivec4& r : rects) {
            const int w = r.z - r.x + 1, h = r.w - r.y + 1;
            glScissor(r.x, r.y, w, h);
            if (!wholeClear) {
                glClear(GL_DEPTH_BUFFER_BIT);
            }
            draw(face, cubeFaceSubFrustum(f, center, nearPlane, farPlane, mRes, r));
            mRenderedTexels += static_cast<std::uint64_t>(w) * h;
            glBindFramebuffer(GL_FRAMEBUFFER, mFbo.get());
            glViewport(0, 0, mRes, mRes);
            // Every texel of the rectangle now holds the current environment.
            for (int y = r.y; y <= r.w; ++y) {
                setBits(row(mValid, f, y), r.x, r.z);
            }
        }
        ++mFacesRendered;
        ++facesDrawn;
        mPendingCount[fi] = 0;
        mPendingRect[fi] = kEmptyRect;
    }
    glEndQuery(GL_SAMPLES_PASSED);
    GLuint64 samples = 0;
    glGetQueryObjectui64v(mSamplesQuery.get(), GL_QUERY_RESULT, &samples);
    mShadedTexels += samples;
    glDisable(GL_SCISSOR_TEST);
    setSrgbWrite(false);
    glMemoryBarrier(GL_TEXTURE_FETCH_BARRIER_BIT | GL_FRAMEBUFFER_BARRIER_BIT);
    if (facesDrawn > 0) {
        makeMips();
    }
    if (mGuessing) {
        mGuessing = false;
        computePending();
    }
    mHaveMap = true;
    stats.mapUpdated = true;
}

void EnvProbe::setSrgbWrite(bool on) {
    if (on) {
        glEnable(GL_FRAMEBUFFER_SRGB);
    } else {
        glDisable(GL_FRAMEBUFFER_SRGB);
    }
}

void EnvProbe::makeMips() {
    if (mLevels > 1) {
        // Every level from level 0 as it now is; seamless filtering (on for every pass that
        // samples the map) blends across face edges at each level.
        glGenerateTextureMipmap(mCube.get());
        glMemoryBarrier(GL_TEXTURE_FETCH_BARRIER_BIT);
    }
}

void EnvProbe::fillStats(EnvStats& stats) const {
    stats.object = mName;
    stats.resolution = mRes;
    std::uint64_t marked = 0;
    int on = 0;
    for (std::size_t f = 0; f < 6; ++f) {
        marked += mNeedCount[f];
        on += mNeedCount[f] > 0;
    }
    stats.e = static_cast<double>(marked) / (6.0 * mRes * mRes);
    stats.facesSkipped = 6 - on;
    stats.markedTexels = marked;
    stats.shadedTexels = mShadedTexels;
    stats.renderedTexels = mRenderedTexels;
    stats.facesRendered = mFacesRendered;
}

} // namespace speculum::node

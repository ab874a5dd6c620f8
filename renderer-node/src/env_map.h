#pragma once
// One mirror's dynamic cube environment map and the paper's region identification for it
// (Koike, "Environment Mapping with Priorly Identifying Region", steps 1-6). Private to the
// renderer; every call needs the node's GL context current on the calling thread.
//
// Per frame, for a mirror visible in the tile:
//   region pass  the renderer draws the mirrors' depth after the opaque objects, writing also
//                each fragment's nearest cube texel and mirror slot (region_texel.frag) into an
//                integer attachment, reads the mirrors' screen rectangles back and hands them to
//                markRegion(): the CPU sets a bit per texel, widens the marks to the 3x3
//                neighbourhood, wrapped across face edges (what a GL_LINEAR seamless lookup can
//                read), and keeps per-face bounds; faces with no mark are culled (steps 1-3).
//                On a CPU rasteriser this costs a cheap colour pass plus a few ns per mirror
//                pixel, where marking with image stores cost more than a small map.
//   guess        with a region sample step s > 1 (RenderSettings::regionSampleStep) the region
//                is guessed instead, every time it is due: the mirrors drawn into a frame 1/s of
//                the tile each way, each sample with its texel and how far (texels along s
//                and t) its block's lookups may reach, plus the meshes' hard edges as lines
//                (a band thinner than a block, a disk's rim, would fall between samples);
//                addSamples() marks a box of that reach per sample. The map is made for the guess,
//                and the mirrors' shading writes its lookups' texels: markRegion() on them is the
//                exact region, and a lookup that reaches a texel the map does not hold renders it
//                and shades the mirror's pixels that read it again. Exact whatever the guess
//                missed.
//   validity     a texel stays valid from frame to frame until something that can change it
//                moves: invalidate() compares every environment object's transform with the
//                one the texels were rendered with and drops only the texels its old and new
//                bounding spheres project onto (a conservative cap per face), or everything
//                when the mirror itself moves. Shading is local (no shadows, one bounce), so
//                a texel depends on nothing else.
//   generation   generate() renders, per face, the cells (16 x 16 texels, or the block size)
//                that hold a region texel which is not valid, merged into rectangles and drawn
//                whole: scissor, objects outside the rectangle's sub-frustum culled, the depth
//                cleared once for the face where its rectangles are large (a scissored clear is
//                a quad on llvmpipe, as dear per texel as the sky), else per rectangle.
//                Whole cells cost about what a stencil would on llvmpipe, which rejects a
//                stencil-failed pixel at about half the cost of shading it, and they leave a
//                margin a moving region edge does not leave at once (step 4). Rectangles are
//                merged further where a draw's fixed cost exceeds the texels merging adds.
//                The verification's read-back packs texel and slot in one integer per pixel
//                (DirectionView).
//   shading      the renderer samples the map as usual (step 5).
// Update policy (step 6): the region is re-identified when its key (view, every object's
// transform, settings) changes; a camera move therefore renders only the newly needed texels,
// an animated object only the texels it covers, a static scene nothing after its first frame.
// RegionMode::Full is the paper's strategy 3: the whole map, all of it re-rendered whenever
// anything in the environment changed.

#include <epoxy/gl.h>

#include "gl_handle.h"

#include "speculum/common/frustum.h"
#include "speculum/node/renderer.h"

#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

namespace speculum::node {

// What a texel of an environment map can depend on: one object of the environment, by its
// bounding sphere (world space) and its current state.
struct EnvOccupant {
    glm::dmat4 model{1.0};
    glm::dvec3 center{0.0};
    double radius = 0.0;
    std::uint64_t meshVersion = 0;
    bool drawn = true; // an empty mesh draws nothing
};

// The region pass's read-back (region.glsl), rows `stride` pixels apart. For markRegion() and
// pixelsReadingPending() one integer per pixel: the nearest cube texel of the pixel's lookup and
// the slot of the mirror the pixel shows (0: none), x | y << b | face << 2b | slot << 2b + 3
// with b = EnvProbe::texelBits(). For addSamples() (the guess) two: x | y << 13 | face << 26,
// and slot | reach << 8.
struct DirectionView {
    const std::uint32_t* pixels = nullptr;
    int width = 0;
    int height = 0;
    int stride = 0;
    std::uint32_t slot = 0;
};

// What a reduced-rate guess (RenderSettings::regionSampleStep > 1) depends on: the mirrors
// alone (occluders are left out of it) seen from the view. `base` hashes the mirrors' transforms
// and meshes, `key` adds the projection and view; `eye` is the view's position,
// `distance` the eye's to this mirror's bounding sphere (<= 0: inside it), `mirrorInside`
// whether that sphere lies wholly inside the view's frustum and `centreInside` whether its
// centre does.
struct GuessView {
    std::uint64_t base = 0;
    std::uint64_t key = 0;
    glm::dvec3 eye{0.0};
    double distance = 0.0;
    bool mirrorInside = false;
    bool centreInside = false;
    // The view's four corner rays (camera-relative), and the clip transform (camera-relative,
    // rotation only) of its frustum grown by the turn a guess for it allows.
    std::array<glm::dvec3, 4> corners{};
    glm::dmat4 viewProjRot{1.0};
    glm::dmat4 wideViewProjRot{1.0};
};

// What a frame must do about a mirror's guessed region (EnvProbe::guessDue).
enum class GuessDue {
    Keep,  // the guess was made (and checked) for this very view: it stands, unchecked
    Check, // the last guess still fits this view: the shading checks it (no new guess)
    Draw,  // a new guess
};

class EnvProbe {
public:
    EnvProbe(std::size_t object, int slot, std::string name, const RenderSettings& settings);
    EnvProbe(const EnvProbe&) = delete;
    EnvProbe& operator=(const EnvProbe&) = delete;

    std::size_t object() const { return mObject; }
    int slot() const { return mSlot; }
    int resolution() const { return mRes; }
    // Bits of one texel coordinate in the packed read-back (DirectionView): 2b + 3 bits name
    // a texel, the 32 - 2b - 3 above them the mirror's slot.
    int texelBits() const { return std::bit_width(static_cast<unsigned>(mRes - 1)); }
    GLuint cubeTexture() const { return mCube.get(); }
    // The cube is GL_SRGB8_ALPHA8 (RenderSettings::envFormat rgba8): passes that render into it
    // enable GL_FRAMEBUFFER_SRGB so linear radiance is encoded on write.
    bool srgbTarget() const { return mSettings.envFormat == EnvFormat::Rgba8; }
    static void setSrgbWrite(bool on);
    int levels() const { return mLevels; }
    // Bytes of one texel as readFace() returns it (envTexelBytes of the format).
    std::size_t texelBytes() const {
        return static_cast<std::size_t>(display::envTexelBytes(mSettings.envFormat));
    }
    GLenum texelType() const { return srgbTarget() ? GL_UNSIGNED_BYTE : GL_HALF_FLOAT; }
    bool hasMap() const { return mHaveMap; }
    bool hasRegion() const { return mHaveRegion; }

    bool regionWanted(std::uint64_t regionKey, bool force) const;
    // Region pass, CPU half (steps 2-3): marks what this mirror's pixels in `view` look up.
    // Replaces the region.
    void markRegion(const DirectionView& view, std::uint64_t regionKey, EnvStats& stats);
    // The reduced-rate guess (region_texel.frag, SAMPLE_RADIUS): each sample's nearest texel
    // grown by the reach it carries above the slot's 8 bits, then widened like markRegion().
    // Replaces the region until the mirror's shading verifies it (markRegion on its lookups).
    void beginSamples();
    void addSamples(const DirectionView& samples); // any number of frames of samples
    void finishSamples();
    // Texels that are not valid are kept at zero in the cube (alpha 0, rendered texels alpha
    // 1), so the mirrors' shading can check its own lookups (mesh.frag, REGION_CHECK).
    void setZeroInvalidTexels(bool on) { mZeroInvalid = on; }
    // The shading checked every lookup of this view against the valid texels and none missed:
    // the guess stands as the region of `regionKey`. `mirrorPixels`: the fragments it shaded.
    void acceptGuess(std::uint64_t regionKey, std::uint64_t mirrorPixels, EnvStats& stats);
    // Whether the region must be guessed again for `now` (see GuessDue). A guess drawn from an
    // eye is kept, checked by the shading, while the mirrors are unchanged, the
    // eye has moved less than `maxDrift` radians as seen from the mirror's points, and either
    // the mirror lies wholly inside both views' frusta (a turn of the camera then changes which
    // pixels show it, not which of its points are seen, so not the directions they reflect) or
    // the view has turned less than the guess allows: its corner rays lie inside the guess's
    // frustum grown by that turn (GuessView::wideViewProjRot). The turn is allowed only to a
    // guess drawn with the mirror's centre in view: with most of the mirror outside (one
    // entering a tile at its edge) the points a turn brings in reflect directions nothing
    // sampled. A mirror whose check missed after such a turn (noteMiss) is not allowed the
    // turn again: its guess is drawn anew for every view that has turned beyond the guess's own.
    GuessDue guessDue(const GuessView& now, double maxDrift) const;
    // This frame's region is for `view`: a guess about to be drawn for it (beginSamples ..
    // finishSamples; `drawn`), or the last guess, checked by its shading (GuessDue::Check).
    // Either way, checked or repaired, the region then holds every lookup of that view.
    void setGuessView(const GuessView& view, bool drawn) {
        mTurnUsed = !drawn && turnedBeyondGuess(view);
        if (drawn) {
            mGuessView = view;
        }
        mRegionViewKey = view.key;
    }
    // The shading's check found lookups outside the region this frame.
    void noteMiss() {
        if (mTurnUsed) {
            mTurnAllowed = false;
        }
    }
    bool turnAllowed() const { return mTurnAllowed; }
    // The region stands for `regionKey` (GuessDue::Keep).
    void keepRegion(std::uint64_t regionKey) { mRegionKey = regionKey; }
    // Drops the texels that may have changed since they were rendered: see the header comment.
    // `occupants` lists every object in scene order (this mirror's own entry is ignored).
    void invalidate(const glm::dvec3& center, const std::vector<EnvOccupant>& occupants,
                    bool force);
    // After markRegion(view) found texels missing: the rectangle (x0, y0, x1, y1 in the view's
    // pixels) of the pixels whose lookups may read one of them, which must be shaded again.
    glm::ivec4 pixelsReadingPending(const DirectionView& view) const;
    // Before a frame whose region is verified after shading: make the map ready for this region
    // grown by one cell (see env_map.cpp); generate() then renders those cells.
    void guessAhead();
    // Some texel of the region (or of the guess) is not valid.
    bool mapWanted() const;
    // Renders the environment into the region's invalid texels (step 4). `drawEnvironment`
    // draws everything but this mirror, plus the sky, in linear radiance, for the given face
    // frustum; the second frustum is narrower (the face's scissor) and only for culling.
    void generate(const glm::dvec3& center, double nearPlane, double farPlane,
                  const std::function<void(const Frustum& face, const Frustum& cull)>& draw,
                  EnvStats& stats);
    void fillStats(EnvStats& stats) const;

    // ---- Whole faces made outside the region method (env_exchange.cpp).
    // Renders face `face` in full (no region, no stencil), as generate() does in region mode
    // full, and leaves the framebuffer bound.
    void renderFullFace(int face, const glm::dvec3& center, double nearPlane, double farPlane,
                        const std::function<void(const Frustum&)>& drawEnvironment);
    // Level-0 texels of one face in the cube's format, res^2 * texelBytes() bytes (RGBA16F as
    // half floats, RGBA8 as its sRGB-encoded bytes), rows bottom to top; lossless both ways.
    std::vector<std::uint8_t> readFace(int face) const;
    void uploadFace(int face, std::span<const std::uint8_t> texels);
    // The map is complete for `envKey` (every face made by the two above): it is sampled, and
    // the region method's update keys know it, so a later region frame redoes what changed.
    // `occupants` and `center` as invalidate() takes them, for the state the faces show.
    void markComplete(const glm::dvec3& center, const std::vector<EnvOccupant>& occupants);

private:
    // Bit masks over the map, one row of mWords 64-bit words per texel row, faces in GL order.
    std::uint64_t* row(std::vector<std::uint64_t>& bits, int face, int y) {
        return bits.data() + (static_cast<std::size_t>(face) * mRes + y) * mWords;
    }
    const std::uint64_t* row(const std::vector<std::uint64_t>& bits, int face, int y) const {
        return bits.data() + (static_cast<std::size_t>(face) * mRes + y) * mWords;
    }
    static bool bit(const std::uint64_t* r, int x) { return (r[x >> 6] >> (x & 63)) & 1u; }
    static void setBit(std::uint64_t* r, int x) { r[x >> 6] |= std::uint64_t{1} << (x & 63); }
    static void setBits(std::uint64_t* r, int x0, int x1); // x0..x1 inclusive
    void makeMips(); // the mip chain from level 0 (RenderSettings::envFilter mipmap)
    void clearRegion();
    void finishRegion(); // marks -> widened region, counts, pending
    void boundMarks();   // mMarkRect, mBorderMarks from mMarks
    void clearRect(std::vector<std::uint64_t>& bits, int face, const glm::ivec4& rect);
    void dilateMarks(); // marks -> region: 3x3, wrapped across face edges
    // markRegion() under mipmap: each lookup's LOD footprint (see env_map.cpp).
    void markMipRegion(const DirectionView& view, EnvStats& stats);
    void coarsen(); // block / face-box / whole-face granularities from the texel marks
    void countRegion();
    void invalidateCap(const glm::dvec3& center, const glm::dvec3& sphereCenter, double radius);
    void computePending();
    void pendingRects(int face, std::vector<glm::ivec4>& rects) const;

    std::size_t mObject;
    int mSlot;
    std::string mName;
    RenderSettings mSettings;
    int mRes;
    int mBlock; // 0: texel granularity
    int mCell;  // generation renders whole cells of mCell x mCell texels
    int mLevels = 1;

    gl::Texture mCube;
    gl::Renderbuffer mDepth;
    gl::Framebuffer mFbo;
    gl::Query mSamplesQuery;

    int mWords; // 64-bit words per texel row
    // Nearest texels of the mirror's lookups, the region (marks widened to the bilinear
    // footprint) and the validity, one bit per texel.
    std::vector<std::uint64_t> mMarks;
    std::vector<std::uint64_t> mNeeded;
    std::vector<std::uint64_t> mValid;
    std::vector<glm::ivec3> mBorderMarks; // marks on a face's edge: their footprint crosses it
    std::array<glm::ivec4, 6> mMarkRect{};
    std::array<glm::ivec4, 6> mNeedRect{};     // bounds of the region per face (x0 y0 x1 y1)
    std::array<std::uint64_t, 6> mNeedCount{}; // region texels per face
    std::array<glm::ivec4, 6> mPendingRect{};  // bounds of region texels not valid
    std::array<std::uint64_t, 6> mPendingCount{};
    std::array<std::vector<glm::ivec4>, 6> mGuessRects; // guessAhead()'s cells, merged per row
    std::vector<std::vector<std::uint8_t>> mLevelHits;  // markMipRegion()'s, per level
    bool mGuessing = false;
    // The region is a guess's boxes (finishSamples), not the exact lookups of one view
    // (markRegion): only a guess covers the gaps between lookups that a moved view fills.
    bool mRegionGuessed = false;
    GuessView mGuessView; // what the current region was guessed for
    // Whether this frame's region is the last guess checked for a view turned beyond it, and
    // whether such a turn is still allowed (not once it has missed).
    bool mTurnUsed = false;
    bool mTurnAllowed = true;
    bool turnedBeyondGuess(const GuessView& now) const;
    std::uint64_t mRegionViewKey = 0; // the last view the region was checked for

    bool mHaveRegion = false;
    bool mHaveMap = false;
    bool mHaveValid = false;
    std::uint64_t mRegionKey = 0;
    glm::dvec3 mValidCenter{0.0};
    std::vector<EnvOccupant> mValidFor; // the objects as the valid texels saw them

    // Last generation.
    std::uint64_t mShadedTexels = 0;
    std::uint64_t mRenderedTexels = 0;
    int mFacesRendered = 0;
    bool mZeroInvalid = false;
    // mValid loses `rect` of `face` (all faces where face < 0); with mZeroInvalid, so do the
    // cube's texels.
    void dropValid(int face, const glm::ivec4& rect);
    void markWidened(int face, const glm::ivec4& box);
    // Where the texels beyond edge e (x = -1, x = res, y = -1, y = res) of a face lie: texel i
    // along it is (x0 + dx i, y0 + dy i) of `face`.
    struct EdgeWrap {
        int face, x0, y0, dx, dy;
    };
    std::array<std::array<EdgeWrap, 4>, 6> mEdgeWrap{};
};

struct Renderer::EnvBridge {
    std::vector<EnvProbe*> probes; // in scene order: the cluster's mirror index
    std::uint64_t envKey = 0;
    std::function<std::vector<EnvOccupant>()> occupants;
    std::function<glm::dvec3(const EnvProbe&)> center;
    std::function<bool(const EnvProbe&, const Frustum&)> inView;
    // Everything but the probe's mirror, plus the sky, in linear radiance, for a face frustum;
    // sets the GL state it needs.
    std::function<void(const EnvProbe&, const Frustum&)> drawEnvironment;
    std::string* supplied = nullptr; // Impl::envSupplied
};

// Frustum of cube face `face` (GL order +X -X +Y -Y +Z -Z) seen from `center`: 90 degrees,
// oriented by cubeFaceBasis (common/cube_map.h) so that rendering into that face's layer
// matches GL's (s, t) convention.
Frustum cubeFaceFrustum(int face, const glm::dvec3& center, double nearPlane, double farPlane);
// The part of that frustum that covers texels x0..x1, y0..y1 (inclusive) of a res x res face:
// for culling only (rendering with it would move the texel centres).
Frustum cubeFaceSubFrustum(int face, const glm::dvec3& center, double nearPlane, double farPlane,
                           int res, const glm::ivec4& rect);
// Conservative texel rectangle of face `face` onto which a sphere of angular radius `alpha`
// around unit direction `dir` projects (empty: x1 < x0).
glm::ivec4 capFaceRect(int face, const glm::dvec3& dir, double alpha, int res);

} // namespace speculum::node

#include <epoxy/gl.h>

#include "env_map.h"

#include "speculum/common/check.h"
#include "speculum/common/cube_map.h"

#include <glm/gtc/matrix_transform.hpp>

#include <algorithm>

namespace speculum::node {

namespace {
constexpr GLuint kMarksUnit = 1;
constexpr GLuint kCoarseUnit = 2;
constexpr GLuint kBlocksUnit = 3;
// Bounds cells of region_mark.frag: coarse enough that reading them back is ~100 bytes, fine
// enough that the scissor hugs the region.
constexpr int kCoarseCell = 16;
constexpr GLint kMarkUniformSize = 20;
constexpr GLint kMarkUniformBlock = 21;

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

gl::Texture makeMaskArray(int width, int height, GLenum format) {
    gl::Texture tex = gl::createTexture(GL_TEXTURE_2D_ARRAY);
    glTextureStorage3D(tex.get(), 1, format, width, height, 6);
    return tex;
}

void clearMask(const gl::Texture& tex) {
    const std::uint8_t zero = 0;
    glClearTexImage(tex.get(), 0, GL_RED_INTEGER, GL_UNSIGNED_BYTE, &zero);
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

EnvProbe::EnvProbe(std::size_t object, int slot, std::string name, const RenderSettings& settings)
    : mObject(object), mSlot(slot), mName(std::move(name)), mSettings(settings),
      mRes(settings.envResolution), mBlock(blockSizeOf(settings.region)) {
    SPECULUM_CHECK(mRes >= 1 && mRes <= 8192) << "EnvProbe: resolution " << mRes;
    mCube = gl::createTexture(GL_TEXTURE_CUBE_MAP);
    const GLuint cube = mCube.get();
    // Half float: radiance above 1 (the sun) survives to the mirror's tone mapping.
    glTextureStorage2D(cube, 1, GL_RGBA16F, mRes, mRes);
    glTextureParameteri(cube, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTextureParameteri(cube, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTextureParameteri(cube, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTextureParameteri(cube, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    // Texels outside the region are never read with a non-zero weight; zero (not garbage, which
    // could be NaN and poison a 0-weight tap) keeps that harmless.
    const float zero[4] = {0, 0, 0, 0};
    glClearTexImage(cube, 0, GL_RGBA, GL_FLOAT, zero);
    mDepthStencil = gl::createRenderbuffer();
    glNamedRenderbufferStorage(mDepthStencil.get(), GL_DEPTH24_STENCIL8, mRes, mRes);
    mFbo = gl::createFramebuffer();
    glNamedFramebufferRenderbuffer(mFbo.get(), GL_DEPTH_STENCIL_ATTACHMENT, GL_RENDERBUFFER,
                                   mDepthStencil.get());
    mMarks = makeMaskArray(mRes, mRes, GL_R8UI);
    mCoarseSize = (mRes + kCoarseCell - 1) / kCoarseCell;
    mCoarse = makeMaskArray(mCoarseSize, mCoarseSize, GL_R8UI);
    int blocks = mBlock > 0 ? (mRes + mBlock - 1) / mBlock : 1;
    mBlocks = makeMaskArray(blocks, blocks, GL_R8UI);
    mSamplesQuery = gl::createQuery(GL_SAMPLES_PASSED);
}

bool EnvProbe::regionWanted(std::uint64_t regionKey, bool force) const {
    if (mSettings.region == RegionMode::Full) {
        return false; // the whole map: no region to identify
    }
    return force || !mHaveRegion || regionKey != mRegionKey;
}

void EnvProbe::beginMarking(const EnvPrograms& programs) {
    clearMask(mMarks);
    clearMask(mCoarse);
    clearMask(mBlocks);
    glUseProgram(programs.mark);
    glBindImageTexture(kMarksUnit, mMarks.get(), 0, GL_TRUE, 0, GL_READ_WRITE, GL_R8UI);
    glBindImageTexture(kCoarseUnit, mCoarse.get(), 0, GL_TRUE, 0, GL_READ_WRITE, GL_R8UI);
    glBindImageTexture(kBlocksUnit, mBlocks.get(), 0, GL_TRUE, 0, GL_READ_WRITE, GL_R8UI);
    glUniform1i(kMarkUniformSize, mRes);
    glUniform1i(kMarkUniformBlock, mBlock);
}

void EnvProbe::endMarking(std::uint64_t regionKey, EnvStats& stats) {
    glMemoryBarrier(GL_SHADER_IMAGE_ACCESS_BARRIER_BIT | GL_TEXTURE_UPDATE_BARRIER_BIT);
    std::vector<std::uint8_t> cells(static_cast<size_t>(mCoarseSize) * mCoarseSize * 6);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glGetTextureImage(mCoarse.get(), 0, GL_RED_INTEGER, GL_UNSIGNED_BYTE,
                      static_cast<GLsizei>(cells.size()), cells.data());
    for (size_t f = 0; f < 6; ++f) {
        glm::ivec4 r(mCoarseSize, mCoarseSize, -1, -1);
        for (int y = 0; y < mCoarseSize; ++y) {
            for (int x = 0; x < mCoarseSize; ++x) {
                if (cells[(f * mCoarseSize + y) * mCoarseSize + x]) {
                    r = glm::ivec4(std::min(r.x, x), std::min(r.y, y), std::max(r.z, x),
                                   std::max(r.w, y));
                }
            }
        }
        mFaceOn[f] = r.z >= 0;
        // Cells to texels; the cells already include the one-texel widening.
        mRect[f] = mFaceOn[f] ? glm::ivec4(r.x * kCoarseCell, r.y * kCoarseCell,
                                           std::min(mRes - 1, (r.z + 1) * kCoarseCell - 1),
                                           std::min(mRes - 1, (r.w + 1) * kCoarseCell - 1))
                              : glm::ivec4(0);
        if (mFaceOn[f] && mSettings.region == RegionMode::WholeFace) {
            mRect[f] = glm::ivec4(0, 0, mRes - 1, mRes - 1);
        }
        mRegionTexels[f] = 0;
    }
    mHaveRegion = true;
    mRegionKey = regionKey;
    ++mRegionVersion;
    stats.regionUpdated = true;
}

void EnvProbe::computeCoverage() {
    const double total = 6.0 * mRes * mRes;
    double covered = 0.0;
    for (size_t f = 0; f < 6; ++f) {
        if (!mFaceOn[f]) {
            continue;
        }
        const glm::ivec4& r = mRect[f];
        switch (mSettings.region) {
        case RegionMode::Texel:
        case RegionMode::Block8:
        case RegionMode::Block16:
        case RegionMode::Block64:
            covered += static_cast<double>(mRegionTexels[f]); // stencil texels set
            break;
        default:
            covered += static_cast<double>(r.z - r.x + 1) * (r.w - r.y + 1);
        }
    }
    mE = std::min(1.0, covered / total);
}

bool EnvProbe::mapWanted(std::uint64_t envKey, bool force) const {
    return force || !mHaveMap || envKey != mEnvKey || mMapRegionVersion != mRegionVersion;
}

void EnvProbe::generate(const EnvPrograms& programs, const glm::dvec3& center, double nearPlane,
                        double farPlane, std::uint64_t envKey,
                        const std::function<void(const Frustum&)>& drawEnvironment,
                        EnvStats& stats) {
    const bool full = mSettings.region == RegionMode::Full;
    const bool stencil = !full && mSettings.region != RegionMode::FaceBox &&
                         mSettings.region != RegionMode::WholeFace;
    if (full) {
        mFaceOn.fill(true);
        mRect.fill(glm::ivec4(0, 0, mRes - 1, mRes - 1));
        mE = 1.0;
    }
    glBindFramebuffer(GL_FRAMEBUFFER, mFbo.get());
    glViewport(0, 0, mRes, mRes);
    const GLenum drawBuffers[2] = {GL_COLOR_ATTACHMENT0, GL_NONE};
    glNamedFramebufferDrawBuffers(mFbo.get(), 2, drawBuffers);
    mShadedTexels = 0;
    for (int f = 0; f < 6; ++f) {
        if (!mFaceOn[static_cast<size_t>(f)]) {
            continue; // step 3: a face nothing samples is not rendered at all
        }
        glNamedFramebufferTextureLayer(mFbo.get(), GL_COLOR_ATTACHMENT0, mCube.get(), 0, f);
        const glm::ivec4& r = mRect[static_cast<size_t>(f)];
        glEnable(GL_SCISSOR_TEST);
        glScissor(r.x, r.y, r.z - r.x + 1, r.w - r.y + 1);
        glDepthMask(GL_TRUE);
        glStencilMask(0xFF);
        glClearDepth(1.0);
        glClearStencil(0);
        glClear(GL_DEPTH_BUFFER_BIT | GL_STENCIL_BUFFER_BIT);
        if (stencil) {
            glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
            glDepthMask(GL_FALSE);
            glDisable(GL_DEPTH_TEST);
            glEnable(GL_STENCIL_TEST);
            glStencilFunc(GL_ALWAYS, 1, 0xFF);
            glStencilOp(GL_KEEP, GL_KEEP, GL_REPLACE);
            glUseProgram(programs.stencil);
            glBindImageTexture(kMarksUnit, mMarks.get(), 0, GL_TRUE, 0, GL_READ_ONLY, GL_R8UI);
            glBindImageTexture(kCoarseUnit, mCoarse.get(), 0, GL_TRUE, 0, GL_READ_ONLY, GL_R8UI);
            glBindImageTexture(kBlocksUnit, mBlocks.get(), 0, GL_TRUE, 0, GL_READ_ONLY, GL_R8UI);
            glUniform1i(0, f);
            glUniform1i(1, mBlock);
            glUniform1i(2, mRes);
            glBindVertexArray(programs.emptyVao);
            glBeginQuery(GL_SAMPLES_PASSED, mSamplesQuery.get());
            glDrawArrays(GL_TRIANGLES, 0, 3);
            glEndQuery(GL_SAMPLES_PASSED);
            glBindVertexArray(0);
            GLuint64 texels = 0;
            glGetQueryObjectui64v(mSamplesQuery.get(), GL_QUERY_RESULT, &texels);
            mRegionTexels[static_cast<size_t>(f)] = texels;
            glColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
            glDepthMask(GL_TRUE);
            glStencilFunc(GL_EQUAL, 1, 0xFF);
            glStencilOp(GL_KEEP, GL_KEEP, GL_KEEP);
        } else {
            glDisable(GL_STENCIL_TEST);
        }
        glBeginQuery(GL_SAMPLES_PASSED, mSamplesQuery.get());
        drawEnvironment(cubeFaceFrustum(f, center, nearPlane, farPlane));
        glEndQuery(GL_SAMPLES_PASSED);
        GLuint64 samples = 0;
        glGetQueryObjectui64v(mSamplesQuery.get(), GL_QUERY_RESULT, &samples);
        mShadedTexels += samples;
        glBindFramebuffer(GL_FRAMEBUFFER, mFbo.get());
        glViewport(0, 0, mRes, mRes);
    }
    glDisable(GL_STENCIL_TEST);
    glDisable(GL_SCISSOR_TEST);
    glStencilFunc(GL_ALWAYS, 0, 0xFF);
    glMemoryBarrier(GL_TEXTURE_FETCH_BARRIER_BIT | GL_FRAMEBUFFER_BARRIER_BIT);
    computeCoverage();
    mHaveMap = true;
    mEnvKey = envKey;
    mMapRegionVersion = mRegionVersion;
    stats.mapUpdated = true;
}

void EnvProbe::fillStats(EnvStats& stats) const {
    stats.object = mName;
    stats.resolution = mRes;
    stats.e = mE;
    int on = 0;
    std::uint64_t marked = 0;
    for (size_t f = 0; f < 6; ++f) {
        on += mFaceOn[f];
        marked += mFaceOn[f] ? mRegionTexels[f] : 0;
    }
    stats.facesSkipped = 6 - on;
    stats.markedTexels =
        mSettings.region == RegionMode::Full ? static_cast<std::uint64_t>(6) * mRes * mRes : marked;
    stats.shadedTexels = mShadedTexels;
}

} // namespace speculum::node

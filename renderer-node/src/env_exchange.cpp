// Whole environment maps made outside Renderer::render(): the faces a node renders for the
// face exchange (strategies broadcast and split) and for strategy 3 (local, local_mirror_tiles),
// their readback and the upload of faces other nodes rendered (Koike §5.2). The region method
// itself stays in env_map.cpp and renderer.cpp; this file only adds to them.
#include <epoxy/gl.h>

#include "cpu_clock.h"
#include "env_map.h"

#include "speculum/common/check.h"

#include <ctime>

namespace speculum::node {

// ---- EnvProbe ----

void EnvProbe::renderFullFace(int face, const glm::dvec3& center, double nearPlane, double farPlane,
                              const std::function<void(const Frustum&)>& drawEnvironment) {
    SPECULUM_CHECK(face >= 0 && face < 6) << "EnvProbe::renderFullFace: face " << face;
    // The same steps as generate() for a whole face, so the texels are the same bits.
    glBindFramebuffer(GL_FRAMEBUFFER, mFbo.get());
    glViewport(0, 0, mRes, mRes);
    const GLenum drawBuffers[1] = {GL_COLOR_ATTACHMENT0};
    glNamedFramebufferDrawBuffers(mFbo.get(), 1, drawBuffers);
    glNamedFramebufferTextureLayer(mFbo.get(), GL_COLOR_ATTACHMENT0, mCube.get(), 0, face);
    glEnable(GL_SCISSOR_TEST);
    glScissor(0, 0, mRes, mRes);
    glDepthMask(GL_TRUE);
    glClearDepth(1.0);
    glClear(GL_DEPTH_BUFFER_BIT);
    glDisable(GL_STENCIL_TEST);
    // drawEnvironment sets the sRGB write state this probe's format wants.
    drawEnvironment(cubeFaceFrustum(face, center, nearPlane, farPlane));
    glBindFramebuffer(GL_FRAMEBUFFER, mFbo.get());
    glDisable(GL_SCISSOR_TEST);
    setSrgbWrite(false);
    glMemoryBarrier(GL_TEXTURE_FETCH_BARRIER_BIT | GL_FRAMEBUFFER_BARRIER_BIT |
                    GL_TEXTURE_UPDATE_BARRIER_BIT);
}

std::vector<std::uint8_t> EnvProbe::readFace(int face) const {
    SPECULUM_CHECK(face >= 0 && face < 6) << "EnvProbe::readFace: face " << face;
    std::vector<std::uint8_t> texels(static_cast<std::size_t>(mRes) * mRes * texelBytes());
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    // An sRGB texture's bytes come back as stored (no decode on a texture read-back), so the
    // receiver's upload reproduces them bit for bit.
    glGetTextureSubImage(mCube.get(), 0, 0, 0, face, mRes, mRes, 1, GL_RGBA, texelType(),
                         static_cast<GLsizei>(texels.size()), texels.data());
    return texels;
}

void EnvProbe::uploadFace(int face, std::span<const std::uint8_t> texels) {
    SPECULUM_CHECK(face >= 0 && face < 6) << "EnvProbe::uploadFace: face " << face;
    SPECULUM_CHECK(texels.size() == static_cast<std::size_t>(mRes) * mRes * texelBytes())
        << "EnvProbe::uploadFace: " << texels.size() << " bytes for a " << mRes << "^2 face of "
        << display::envFormatName(mSettings.envFormat);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTextureSubImage3D(mCube.get(), 0, 0, 0, face, mRes, mRes, 1, GL_RGBA, texelType(),
                        texels.data());
}

void EnvProbe::markComplete(const glm::dvec3& center, const std::vector<EnvOccupant>& occupants) {
    // Every texel is current for this state: a later region frame renders only what changes.
    std::fill(mValid.begin(), mValid.end(), ~std::uint64_t{0});
    mHaveValid = true;
    mValidCenter = center;
    mValidFor = occupants;
    mHaveMap = true;
    makeMips();
    computePending();
}

// ---- Renderer ----

std::size_t Renderer::mirrorCount() const {
    return const_cast<Renderer*>(this)->envBridge().probes.size();
}

int Renderer::envResolution() const {
    return settings().envResolution;
}

int Renderer::envTexelBytes() const {
    return display::envTexelBytes(settings().envFormat);
}

std::uint64_t Renderer::envKey() {
    return envBridge().envKey;
}

std::vector<std::size_t> Renderer::mirrorsInView(const Frustum& view) {
    const EnvBridge b = envBridge();
    std::vector<std::size_t> in;
    for (std::size_t i = 0; i < b.probes.size(); ++i) {
        if (b.inView(*b.probes[i], view)) {
            in.push_back(i);
        }
    }
    return in;
}

EnvFaceRenderStats Renderer::renderEnvFaces(std::uint32_t faceMask, double nearPlane,
                                            double farPlane,
                                            const std::vector<std::size_t>& mirrors) {
    SPECULUM_CHECK(faceMask < 64u) << "Renderer::renderEnvFaces: face mask " << faceMask;
    const EnvBridge b = envBridge();
    std::vector<std::size_t> which = mirrors;
    if (which.empty()) {
        for (std::size_t i = 0; i < b.probes.size(); ++i) {
            which.push_back(i);
        }
    }
    EnvFaceRenderStats stats;
    if (faceMask == 0 || b.probes.empty()) {
        return stats;
    }
    const std::uint64_t t0 = processCpuMicros();
    for (std::size_t m : which) {
        SPECULUM_CHECK(m < b.probes.size())
            << "Renderer::renderEnvFaces: mirror " << m << " of " << b.probes.size();
        EnvProbe& p = *b.probes[m];
        const glm::dvec3 center = b.center(p);
        for (int f = 0; f < 6; ++f) {
            if ((faceMask >> f) & 1u) {
                p.renderFullFace(f, center, nearPlane, farPlane,
                                 [&](const Frustum& face) { b.drawEnvironment(p, face); });
                ++stats.facesRendered;
            }
        }
    }
    glFinish();
    stats.cpuMicros = processCpuMicros() - t0;
    return stats;
}

std::vector<std::uint8_t> Renderer::readEnvFace(std::size_t mirror, int face) {
    const EnvBridge b = envBridge();
    SPECULUM_CHECK(mirror < b.probes.size())
        << "Renderer::readEnvFace: mirror " << mirror << " of " << b.probes.size();
    return b.probes[mirror]->readFace(face);
}

void Renderer::uploadEnvFace(std::size_t mirror, int face, std::span<const std::uint8_t> texels) {
    const EnvBridge b = envBridge();
    SPECULUM_CHECK(mirror < b.probes.size())
        << "Renderer::uploadEnvFace: mirror " << mirror << " of " << b.probes.size();
    b.probes[mirror]->uploadFace(face, texels);
}

void Renderer::markEnvMapComplete(std::size_t mirror) {
    const EnvBridge b = envBridge();
    SPECULUM_CHECK(mirror < b.probes.size())
        << "Renderer::markEnvMapComplete: mirror " << mirror << " of " << b.probes.size();
    b.probes[mirror]->markComplete(b.center(*b.probes[mirror]), b.occupants());
}

void Renderer::setEnvMapsSupplied(const std::string& why) {
    *envBridge().supplied = why;
}

} // namespace speculum::node

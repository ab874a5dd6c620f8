#include <epoxy/gl.h>

#include "speculum/node/node.h"

#include "speculum/common/frustum.h"
#include "speculum/common/scene.h"
#include "speculum/common/wall.h"
#include "speculum/display/pattern.h"
#include "speculum/display/tile_projection.h"
#include "speculum/node/renderer.h"
#include "speculum/protocol/auth.h"
#include "speculum/protocol/channel.h"
#include "speculum/protocol/scene_bundle.h"

#include <spdlog/spdlog.h>

#include <fstream>

namespace speculum::node {

namespace {

using namespace speculum::protocol;
using Clock = std::chrono::steady_clock;

std::uint64_t microsSince(Clock::time_point t0) {
    return static_cast<std::uint64_t>(
        std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0).count());
}

// A calibration pattern as the projector shows it: raw projector pixels in an RGBA8 texture
// behind its own framebuffer, apart from the renderer's (whose warp it never goes through).
// Uploads and readbacks of RGBA8 are exact, so what the master gets back is what is shown.
class PatternScreen {
public:
    PatternScreen() = default;
    PatternScreen(const PatternScreen&) = delete;
    PatternScreen& operator=(const PatternScreen&) = delete;
    ~PatternScreen() { release(); }

    // `grey`: width*height values, top row first.
    void show(const std::vector<std::uint8_t>& grey, int width, int height) {
        if (width != mWidth || height != mHeight) {
            release();
            glCreateTextures(GL_TEXTURE_2D, 1, &mTexture);
            glTextureStorage2D(mTexture, 1, GL_RGBA8, width, height);
            glCreateFramebuffers(1, &mFbo);
            glNamedFramebufferTexture(mFbo, GL_COLOR_ATTACHMENT0, mTexture, 0);
            mWidth = width;
            mHeight = height;
        }
        mRgba.resize(grey.size() * 4);
        for (size_t i = 0; i < grey.size(); ++i) {
            mRgba[4 * i] = mRgba[4 * i + 1] = mRgba[4 * i + 2] = grey[i];
            mRgba[4 * i + 3] = 255;
        }
        // Texture row 0 holds the top row; present() flips, readback() does not.
        glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
        glTextureSubImage2D(mTexture, 0, 0, 0, width, height, GL_RGBA, GL_UNSIGNED_BYTE,
                            mRgba.data());
        glFinish();
    }

    // What the framebuffer holds, rows top to bottom.
    std::vector<std::uint8_t> readback() const {
        std::vector<std::uint8_t> out(static_cast<size_t>(mWidth) * mHeight * 4);
        glBindFramebuffer(GL_READ_FRAMEBUFFER, mFbo);
        glPixelStorei(GL_PACK_ALIGNMENT, 1);
        glReadPixels(0, 0, mWidth, mHeight, GL_RGBA, GL_UNSIGNED_BYTE, out.data());
        glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
        return out;
    }

    // Full-screen on the projector, 1:1 from the top-left like Renderer::present.
    void present(int windowWidth, int windowHeight) const {
        glBindFramebuffer(GL_READ_FRAMEBUFFER, mFbo);
        glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
        glDisable(GL_SCISSOR_TEST);
        glClearColor(0.0f, 0.0f, 0.0f, 1.0f);
        glClear(GL_COLOR_BUFFER_BIT);
        const int w = std::min(windowWidth, mWidth);
        const int h = std::min(windowHeight, mHeight);
        // Source row 0 is the image's top: flip it onto the window's top rows.
        glBlitFramebuffer(0, 0, w, h, 0, windowHeight, w, windowHeight - h, GL_COLOR_BUFFER_BIT,
                          GL_NEAREST);
        glBindFramebuffer(GL_FRAMEBUFFER, 0);
    }

private:
    void release() {
        if (mFbo) {
            glDeleteFramebuffers(1, &mFbo);
            glDeleteTextures(1, &mTexture);
            mFbo = mTexture = 0;
        }
    }

    GLuint mTexture = 0;
    GLuint mFbo = 0;
    int mWidth = 0;
    int mHeight = 0;
    std::vector<std::uint8_t> mRgba;
};

// Everything one session holds; lives on the node's main thread.
class NodeSession {
public:
    NodeSession(const NodeOptions& options, GlContext& gl, Channel& channel, std::string secret)
        : mOptions(options), mGl(gl), mChannel(channel), mSecret(std::move(secret)) {}

    int run() {
        if (auto s = handshake(); !s) {
            return fail(s.error().message, ErrorCode::AuthFailed, 2);
        }
        if (auto s = receiveScene(); !s) {
            return fail(s.error().message, ErrorCode::SceneInvalid, 3);
        }
        return frameLoop();
    }

private:
    int fail(const std::string& why, ErrorCode code, int exitCode) {
        spdlog::error("node {}: {}", mOptions.nodeId, why);
        (void)mChannel.send(ErrorMsg{code, why});
        mChannel.close();
        return exitCode;
    }

    template <typename T> Expected<T> expect(const char* what) {
        auto msg = mChannel.receive();
        if (!msg) {
            return makeError(std::string("NodeSession::") + what + ": " + msg.error().message);
        }
        if (auto* err = std::get_if<ErrorMsg>(&msg.value())) {
            return makeError(std::string("NodeSession::") + what +
                             ": the master refused: " + err->message);
        }
        if (auto* t = std::get_if<T>(&msg.value())) {
            return std::move(*t);
        }
        return makeError(std::string("NodeSession::") + what + ": unexpected " +
                         messageTypeName(typeOf(msg.value())) + " message");
    }

    Status handshake() {
        auto challenge = expect<ChallengeMsg>("handshake");
        if (!challenge) {
            return challenge.error();
        }
        HelloMsg hello;
        hello.nodeId = mOptions.nodeId;
        hello.caps = mGl.caps();
        hello.clientNonce = randomNonce();
        hello.mac = helloMac(mSecret, challenge->serverNonce, mOptions.nodeId);
        if (auto s = mChannel.send(hello); !s) {
            return s;
        }
        auto config = expect<ConfigMsg>("handshake");
        if (!config) {
            return config.error();
        }
        // The master proves it holds the secret too, so a node never renders for an impostor.
        if (!digestEqual(config->mac, configMac(mSecret, hello.clientNonce, config.value()))) {
            return makeError("NodeSession::handshake: the master at " + mChannel.peer() +
                             " failed to prove the cluster secret (or its CONFIG was altered)");
        }
        if (config->nodeId != mOptions.nodeId) {
            return makeError("NodeSession::handshake: master assigned node id " +
                             std::to_string(config->nodeId));
        }
        auto wall = parseWallConfig(config->wallToml, "wall config from master");
        if (!wall) {
            return wall.error();
        }
        mWall = std::move(wall.value());
        if (mOptions.nodeId >= mWall.nodeCount()) {
            return makeError("NodeSession::handshake: node id " + std::to_string(mOptions.nodeId) +
                             " outside the wall's " + std::to_string(mWall.nodeCount()) + " tiles");
        }
        auto settings = display::parseRenderSettings(config->renderToml);
        if (!settings) {
            return settings.error();
        }
        mSettings = settings.value();
        mSceneHash = config->sceneHash;
        mSceneSize = config->sceneSize;
        spdlog::info("node {}: joined cluster '{}' at {} ({}x{} tile)", mOptions.nodeId,
                     challenge->clusterName, mChannel.peer(), mWall.tileWidth, mWall.tileHeight);
        return {};
    }

    Status receiveScene() {
        auto t0 = Clock::now();
        std::vector<std::uint8_t> bytes;
        std::filesystem::path cached;
        if (!mOptions.cacheDir.empty()) {
            cached = mOptions.cacheDir / (digestHex(mSceneHash) + ".bundle");
            std::ifstream in(cached, std::ios::binary);
            if (in) {
                bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
                if (!digestEqual(sha256(bytes), mSceneHash)) {
                    spdlog::warn("node {}: cached bundle {} is corrupt, fetching again",
                                 mOptions.nodeId, cached.string());
                    bytes.clear();
                }
            }
        }
        bool need = bytes.empty();
        if (auto s = mChannel.send(SceneRequestMsg{need}); !s) {
            return s;
        }
        if (need) {
            bytes.reserve(static_cast<size_t>(std::min<std::uint64_t>(mSceneSize, 1ull << 30)));
            while (bytes.size() < mSceneSize) {
                auto chunk = expect<SceneChunkMsg>("receiveScene");
                if (!chunk) {
                    return chunk.error();
                }
                if (chunk->offset != bytes.size() || chunk->totalSize != mSceneSize ||
                    chunk->sceneHash != mSceneHash || chunk->data.empty()) {
                    return makeError("NodeSession::receiveScene: chunk at offset " +
                                     std::to_string(chunk->offset) + " does not continue the " +
                                     std::to_string(mSceneSize) + "-byte scene at " +
                                     std::to_string(bytes.size()));
                }
                bytes.insert(bytes.end(), chunk->data.begin(), chunk->data.end());
            }
            if (bytes.size() != mSceneSize || !digestEqual(sha256(bytes), mSceneHash)) {
                return makeError("NodeSession::receiveScene: scene bytes do not match the hash "
                                 "the master announced");
            }
            if (!cached.empty()) {
                std::filesystem::create_directories(mOptions.cacheDir);
                std::ofstream out(cached, std::ios::binary | std::ios::trunc);
                out.write(reinterpret_cast<const char*>(bytes.data()),
                          static_cast<std::streamsize>(bytes.size()));
            }
        }
        auto bundle = decodeSceneBundle(bytes);
        if (!bundle) {
            return bundle.error();
        }
        std::filesystem::path dir =
            (mOptions.cacheDir.empty() ? std::filesystem::temp_directory_path() /
                                             ("speculum-node-" + std::to_string(mOptions.nodeId))
                                       : mOptions.cacheDir) /
            digestHex(mSceneHash);
        auto scene = unpackSceneBundle(bundle.value(), dir);
        if (!scene) {
            return scene.error();
        }
        mScene = std::move(scene.value());
        auto renderer = Renderer::create(mScene, mSettings);
        if (!renderer) {
            return renderer.error();
        }
        mRenderer = std::move(renderer.value());
        if (auto s = loadWarp(); !s) {
            return s;
        }
        SceneReadyMsg ready;
        ready.sceneHash = mSceneHash;
        ready.objectCount = static_cast<std::uint32_t>(mScene.objects.size());
        ready.loadMicros = microsSince(t0);
        spdlog::info("node {}: scene '{}' ready ({} objects, {} from {}, {:.1f} ms)",
                     mOptions.nodeId, mScene.name, mScene.objects.size(),
                     need ? "uploaded" : "cached", need ? "master" : cached.string(),
                     static_cast<double>(ready.loadMicros) / 1000.0);
        return mChannel.send(ready);
    }

    // The tile's frustum and warp: nominal on a dome, or the measured table the wall config
    // names for this node.
    Status loadWarp() {
        auto projection =
            display::TileProjection::create(mWall, mOptions.nodeId, mOptions.calibrationDir);
        if (!projection) {
            return makeError("NodeSession::loadWarp: " + projection.error().message);
        }
        mProjection.emplace(std::move(projection.value()));
        if (mProjection->warp()) {
            mRenderer->setWarp(*mProjection->warp());
        }
        const char* applied = !mProjection->warp()       ? ""
                              : mRenderer->warpActive() ? ": applied"
                                                        : " is the identity: not applied";
        spdlog::info("node {}: {}{}", mOptions.nodeId, mProjection->description(), applied);
        return {};
    }

    int frameLoop() {
        for (;;) {
            auto msg = mChannel.receive();
            if (!msg) {
                spdlog::error("node {}: lost the master: {}", mOptions.nodeId, msg.error().message);
                return 4;
            }
            if (auto* frame = std::get_if<FrameMsg>(&msg.value())) {
                if (auto s = renderFrame(*frame); !s) {
                    return fail(s.error().message, ErrorCode::RenderFailed, 5);
                }
            } else if (auto* swap = std::get_if<SwapMsg>(&msg.value())) {
                if (swap->frameNumber != mLastRendered) {
                    return fail("SWAP for frame " + std::to_string(swap->frameNumber) +
                                    " but frame " + std::to_string(mLastRendered) + " was rendered",
                                ErrorCode::BadMessage, 6);
                }
                // The barrier released: every node finished this frame, so show it now.
                if (mGl.hasWindow()) {
                    mRenderer->present(mWall.tileWidth, mWall.tileHeight);
                    mGl.swapBuffers();
                    if (!mGl.windowOpen()) {
                        (void)mChannel.send(ByeMsg{"window closed by the user"});
                        return 0;
                    }
                }
            } else if (auto* pattern = std::get_if<PatternMsg>(&msg.value())) {
                auto done = showPattern(*pattern);
                if (!done) {
                    // A pattern this projector cannot show is the master's mistake, not a
                    // reason to leave: say why (naming the field) and wait for the next one.
                    spdlog::warn("node {}: {}", mOptions.nodeId, done.error().message);
                    if (auto s =
                            mChannel.send(ErrorMsg{ErrorCode::BadMessage, done.error().message});
                        !s) {
                        spdlog::error("node {}: lost the master: {}", mOptions.nodeId,
                                      s.error().message);
                        return 4;
                    }
                    continue;
                }
                if (auto s = mChannel.send(done.value()); !s) {
                    spdlog::error("node {}: lost the master: {}", mOptions.nodeId,
                                  s.error().message);
                    return 4;
                }
                if (mGl.hasWindow() && !mGl.windowOpen()) {
                    (void)mChannel.send(ByeMsg{"window closed by the user"});
                    return 0;
                }
            } else if (auto* bye = std::get_if<ByeMsg>(&msg.value())) {
                spdlog::info("node {}: master said bye: {}", mOptions.nodeId, bye->reason);
                mChannel.close();
                return 0;
            } else if (auto* err = std::get_if<ErrorMsg>(&msg.value())) {
                spdlog::error("node {}: master error: {}", mOptions.nodeId, err->message);
                mChannel.close();
                return 7;
            } else {
                return fail(std::string("unexpected ") + messageTypeName(typeOf(msg.value())) +
                                " message during frames",
                            ErrorCode::BadMessage, 6);
            }
        }
    }

    // Calibration: the pattern full-screen as raw projector pixels. Neither the scene nor the
    // warp runs (the calibration measures the projector itself, and the warp is what it
    // measures); the next FRAME renders and presents as usual again.
    Expected<PatternDoneMsg> showPattern(const PatternMsg& pattern) {
        auto t0 = Clock::now();
        const display::PatternConfig config{mWall.tileWidth, mWall.tileHeight,
                                                static_cast<int>(pattern.period),
                                                static_cast<int>(pattern.steps)};
        if (!mPatterns || mPatterns->config().phasePeriod != config.phasePeriod ||
            mPatterns->config().phaseSteps != config.phaseSteps) {
            auto set = display::PatternSet::create(config);
            if (!set) {
                return makeError("NodeSession::showPattern: PATTERN " +
                                 std::to_string(pattern.sequence) + " (period " +
                                 std::to_string(pattern.period) + ", steps " +
                                 std::to_string(pattern.steps) + "): " + set.error().message);
            }
            mPatterns.emplace(set.value());
        }
        auto image = mPatterns->image(pattern.spec, pattern.level);
        if (!image) {
            return makeError(
                "NodeSession::showPattern: PATTERN " + std::to_string(pattern.sequence) + " on a " +
                std::to_string(mWall.tileWidth) + "x" + std::to_string(mWall.tileHeight) +
                " projector: " + image.error().message);
        }
        mScreen.show(image.value(), mWall.tileWidth, mWall.tileHeight);
        if (mGl.hasWindow()) {
            mScreen.present(mWall.tileWidth, mWall.tileHeight);
            mGl.swapBuffers();
        }
        if (!mShownPattern) {
            spdlog::info("node {}: calibration patterns: raw projector pixels, warp bypassed",
                         mOptions.nodeId);
            mShownPattern = true;
        }
        PatternDoneMsg done;
        done.sequence = pattern.sequence;
        done.note = "raw projector pixels, warp bypassed";
        if (pattern.readback) {
            done.width = static_cast<std::uint32_t>(mWall.tileWidth);
            done.height = static_cast<std::uint32_t>(mWall.tileHeight);
            done.rgba = mScreen.readback();
        }
        done.showMicros = microsSince(t0);
        return done;
    }

    Status renderFrame(const FrameMsg& frame) {
        auto t0 = Clock::now();
        for (const ObjectTransformMsg& t : frame.transforms) {
            if (t.objectIndex >= mScene.objects.size()) {
                return makeError("NodeSession::renderFrame: transform for object " +
                                 std::to_string(t.objectIndex) + " of " +
                                 std::to_string(mScene.objects.size()));
            }
            glm::dmat4 m;
            for (int c = 0; c < 4; ++c) {
                for (int r = 0; r < 4; ++r) {
                    m[c][r] = t.matrix[static_cast<size_t>(c) * 4 + static_cast<size_t>(r)];
                }
            }
            mRenderer->setModelMatrix(t.objectIndex, m);
        }
        CameraPose pose;
        pose.position = {frame.camera.position[0], frame.camera.position[1],
                         frame.camera.position[2]};
        pose.yawDeg = frame.camera.yawDeg;
        pose.pitchDeg = frame.camera.pitchDeg;
        pose.rollDeg = frame.camera.rollDeg;
        const Frustum frustum = mProjection->frustum(pose);
        RenderStats stats = mRenderer->render(frustum, mWall.tileWidth, mWall.tileHeight);

        FrameDoneMsg done;
        done.frameNumber = frame.frameNumber;
        for (const PassTiming& p : stats.passes) {
            done.passes.push_back({p.name, p.ran ? p.cpuMicros : 0, p.note});
        }
        // Environment-map figures, summed over the mirrors this tile shows.
        double e = 0.0;
        double skipped = 0.0, marked = 0.0, shaded = 0.0;
        for (const EnvStats& env : stats.env) {
            e += env.e;
            skipped += env.facesSkipped;
            marked += static_cast<double>(env.markedTexels);
            shaded += static_cast<double>(env.shadedTexels);
        }
        done.metrics.push_back({"env.mirrors", static_cast<double>(stats.env.size())});
        done.metrics.push_back({"env.e", e});
        done.metrics.push_back({"env.faces_skipped", skipped});
        done.metrics.push_back({"env.marked_texels", marked});
        done.metrics.push_back({"env.shaded_texels", shaded});
        std::optional<TileMsg> tile;
        if (frame.captureTile) {
            auto r0 = Clock::now();
            // The master stitches the nominal tiles; what the projector shows (warped) is local.
            ImageRGBA8 image = mRenderer->readbackTile();
            done.passes.push_back({"readback", microsSince(r0), ""});
            if (!mOptions.writeTilesDir.empty()) {
                auto file =
                    mOptions.writeTilesDir / ("node" + std::to_string(mOptions.nodeId) + ".png");
                if (auto s = writeImage(image, file); !s) {
                    spdlog::warn("node {}: {}", mOptions.nodeId, s.error().message);
                }
            }
            tile = TileMsg{frame.frameNumber, static_cast<std::uint32_t>(image.width),
                           static_cast<std::uint32_t>(image.height), std::move(image.pixels)};
        }
        done.renderMicros = microsSince(t0);
        mLastRendered = frame.frameNumber;
        if (auto s = mChannel.send(done); !s) {
            return s;
        }
        if (tile) {
            return mChannel.send(*tile);
        }
        return {};
    }

    const NodeOptions& mOptions;
    GlContext& mGl;
    Channel& mChannel;
    std::string mSecret;
    WallConfig mWall;
    RenderSettings mSettings;
    Scene mScene;
    Digest mSceneHash{};
    std::uint64_t mSceneSize = 0;
    std::unique_ptr<Renderer> mRenderer;
    std::optional<display::TileProjection> mProjection; // frustum and warp of this node's tile
    std::uint64_t mLastRendered = ~0ull;
    std::optional<display::PatternSet> mPatterns; // the set PATTERN last asked for
    PatternScreen mScreen;
    bool mShownPattern = false;
};

} // namespace

int runNode(const NodeOptions& options) {
    auto secret = readSecretFile(options.secretFile);
    if (!secret) {
        spdlog::error("node {}: {}", options.nodeId, secret.error().message);
        return 2;
    }
    auto gl = options.window ? GlContext::createWindow(options.windowOptions)
                             : GlContext::createHeadless();
    if (!gl) {
        spdlog::error("node {}: {}", options.nodeId, gl.error().message);
        return 8;
    }
    auto caps = gl.value()->caps();
    spdlog::info("node {}: GL {} on {}", options.nodeId, caps.version, caps.renderer);
    auto channel = connectTcp(options.masterHost, options.masterPort, options.connectTimeout);
    if (!channel) {
        spdlog::error("node {}: {}", options.nodeId, channel.error().message);
        return 9;
    }
    NodeSession session(options, *gl.value(), *channel.value(), std::move(secret.value()));
    return session.run();
}

Status renderOffline(const OfflineRender& request) {
    auto wall = request.wallFile.empty() ? Expected<WallConfig>(defaultWall())
                                         : loadWallConfig(request.wallFile);
    if (!wall) {
        return wall.error();
    }
    WallConfig w = request.scaleDivisor > 1 ? wall->scaledDown(request.scaleDivisor) : *wall;
    auto scene =
        request.sceneFile.empty() ? Expected<Scene>(defaultScene()) : loadScene(request.sceneFile);
    if (!scene) {
        return scene.error();
    }
    if (request.tileId >= w.nodeCount()) {
        return makeError("renderOffline: tile " + std::to_string(request.tileId) +
                         " outside the wall's " + std::to_string(w.nodeCount()) + " tiles");
    }
    auto gl = GlContext::createHeadless();
    if (!gl) {
        return gl.error();
    }
    auto renderer = Renderer::create(*scene, request.settings);
    if (!renderer) {
        return renderer.error();
    }
    double t = request.frame / scene->fps;
    for (size_t i = 0; i < scene->objects.size(); ++i) {
        renderer.value()->setModelMatrix(i, scene->objects[i].modelAt(t));
    }
    CameraPose pose = scene->cameraAt(t);
    bool whole = request.tileId < 0;
    if (w.screenType == ScreenType::Dome) {
        if (whole) {
            return makeError("renderOffline: a dome wall has no single-frustum reference; "
                             "render a tile with --tile");
        }
        auto projection = display::TileProjection::create(w, request.tileId);
        if (!projection) {
            return projection.error();
        }
        renderer.value()->setWarp(*projection->warp());
        (void)renderer.value()->render(projection->frustum(pose), w.tileWidth, w.tileHeight);
        return writeImage(renderer.value()->readback(), request.output);
    }
    Frustum f = whole ? wallFrustum(w, pose) : tileFrustum(w, request.tileId, pose);
    int width = whole ? w.totalWidth() : w.tileWidth;
    int height = whole ? w.totalHeight() : w.tileHeight;
    (void)renderer.value()->render(f, width, height);
    return writeImage(renderer.value()->readback(), request.output);
}

} // namespace speculum::node

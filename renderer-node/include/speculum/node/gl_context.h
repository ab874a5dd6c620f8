#pragma once
// The node's GL context: EGL surfaceless (headless, default; llvmpipe in CI) or a GLFW window
// for a real projector. Owned by the node's main thread; every GL call happens there.

#include "speculum/common/expected.h"
#include "speculum/protocol/messages.h"

#include <memory>

namespace speculum::node {

struct WindowOptions {
    int monitor = 0;
    bool fullscreen = false;
    int width = 1024;
    int height = 768;
};

class GlContext {
public:
    virtual ~GlContext() = default;
    // GL 4.5 core through EGL_PLATFORM_SURFACELESS_MESA; renders into FBOs only.
    static Expected<std::unique_ptr<GlContext>> createHeadless();
    static Expected<std::unique_ptr<GlContext>> createWindow(const WindowOptions& options);

    virtual protocol::GlCaps caps() const = 0;
    virtual bool hasWindow() const = 0;
    // Presents the default framebuffer (window) — a no-op headless.
    virtual void swapBuffers() = 0;
    // False once the user closed the window.
    virtual bool windowOpen() const = 0;
};

} // namespace speculum::node

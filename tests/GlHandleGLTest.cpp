// The renderer's RAII GL handles (renderer-node/src/gl_handle.h): ownership moves, the
// moved-from handle is empty, every object is deleted exactly once, on destruction or when
// assigned over, and no GL error comes of it.
#include <epoxy/gl.h>

#include "gl_handle.h"

#include "speculum/node/gl_context.h"

#include <gtest/gtest.h>

#include <map>
#include <utility>

using namespace speculum;
namespace gl = speculum::node::gl;

namespace {

// Counts deletions per name and forwards them to GL, so "exactly once" is observed directly
// rather than inferred from glIsTexture (which cannot tell one delete from two: the second
// delete of a dead name is silently ignored, or hits a new object that reused the name).
std::map<GLuint, int>& deletions() {
    static std::map<GLuint, int> counts;
    return counts;
}
struct CountingTextureDeleter {
    static void destroy(GLuint n) {
        ++deletions()[n];
        glDeleteTextures(1, &n);
    }
};
using CountedTexture = gl::Handle<CountingTextureDeleter>;

CountedTexture makeCounted() {
    GLuint n = 0;
    glCreateTextures(GL_TEXTURE_2D, 1, &n);
    return CountedTexture(n);
}

class GlHandleGLTest : public ::testing::Test {
protected:
    void SetUp() override {
        auto ctx = node::GlContext::createHeadless();
        ASSERT_TRUE(ctx.ok()) << ctx.error().message;
        mContext = std::move(ctx.value());
        deletions().clear();
        while (glGetError() != GL_NO_ERROR) {
        }
    }
    void TearDown() override { EXPECT_EQ(glGetError(), static_cast<GLenum>(GL_NO_ERROR)); }
    std::unique_ptr<node::GlContext> mContext;
};

} // namespace

TEST_F(GlHandleGLTest, MoveTransfersOwnershipAndEmptiesTheSource) {
    gl::Texture a = gl::createTexture(GL_TEXTURE_2D);
    const GLuint name = a.get();
    ASSERT_NE(name, 0u);
    ASSERT_TRUE(glIsTexture(name));
    gl::Texture b(std::move(a));
    EXPECT_EQ(b.get(), name);
    EXPECT_EQ(a.get(), 0u); // NOLINT(bugprone-use-after-move): the moved-from state is the test
    EXPECT_FALSE(a);        // NOLINT(bugprone-use-after-move)
    EXPECT_TRUE(glIsTexture(name)) << "a move must not delete";
    gl::Texture c;
    c = std::move(b);
    EXPECT_EQ(c.get(), name);
    EXPECT_EQ(b.get(), 0u); // NOLINT(bugprone-use-after-move)
    EXPECT_TRUE(glIsTexture(name));
}

TEST_F(GlHandleGLTest, DestructionDeletesExactlyOnce) {
    GLuint name = 0;
    {
        CountedTexture a = makeCounted();
        name = a.get();
        CountedTexture b(std::move(a));
        CountedTexture c;
        c = std::move(b);
        EXPECT_TRUE(deletions().empty()) << "moves delete nothing";
        // The moved-from a and b are destroyed here too: they must not delete anything.
    }
    EXPECT_EQ(deletions().size(), 1u);
    EXPECT_EQ(deletions()[name], 1);
    EXPECT_FALSE(glIsTexture(name));
}

TEST_F(GlHandleGLTest, MoveAssignmentDeletesTheOldObject) {
    CountedTexture a = makeCounted();
    CountedTexture b = makeCounted();
    const GLuint oldName = a.get();
    const GLuint newName = b.get();
    ASSERT_NE(oldName, newName);
    a = std::move(b);
    EXPECT_EQ(a.get(), newName);
    EXPECT_EQ(deletions()[oldName], 1);
    EXPECT_EQ(deletions().count(newName), 0u);
    EXPECT_FALSE(glIsTexture(oldName));
    EXPECT_TRUE(glIsTexture(newName));
    // Self-move keeps the object.
    CountedTexture& alias = a;
    a = std::move(alias);
    EXPECT_EQ(a.get(), newName);
    EXPECT_TRUE(glIsTexture(newName));
    a.reset();
    EXPECT_EQ(deletions()[newName], 1);
    EXPECT_FALSE(glIsTexture(newName));
    a.reset(); // empty: nothing more to delete
    EXPECT_EQ(deletions().size(), 2u);
}

TEST_F(GlHandleGLTest, EveryKindIsDeletedWithItsOwnCall) {
    // Each kind made and dropped; its glIs* answers true while owned and false after.
    {
        gl::Texture t = gl::createTexture(GL_TEXTURE_2D);
        const GLuint n = t.get();
        EXPECT_TRUE(glIsTexture(n));
        t = gl::Texture();
        EXPECT_FALSE(glIsTexture(n));
    }
    {
        gl::Buffer b = gl::createBuffer();
        const GLuint n = b.get();
        EXPECT_TRUE(glIsBuffer(n));
        b.reset();
        EXPECT_FALSE(glIsBuffer(n));
    }
    {
        gl::VertexArray v = gl::createVertexArray();
        const GLuint n = v.get();
        EXPECT_TRUE(glIsVertexArray(n));
        v.reset();
        EXPECT_FALSE(glIsVertexArray(n));
    }
    {
        gl::Framebuffer f = gl::createFramebuffer();
        const GLuint n = f.get();
        EXPECT_TRUE(glIsFramebuffer(n));
        f.reset();
        EXPECT_FALSE(glIsFramebuffer(n));
    }
    {
        gl::Renderbuffer r = gl::createRenderbuffer();
        const GLuint n = r.get();
        EXPECT_TRUE(glIsRenderbuffer(n));
        r.reset();
        EXPECT_FALSE(glIsRenderbuffer(n));
    }
    {
        gl::Sampler s = gl::createSampler();
        const GLuint n = s.get();
        EXPECT_TRUE(glIsSampler(n));
        s.reset();
        EXPECT_FALSE(glIsSampler(n));
    }
    {
        gl::Query q = gl::createQuery(GL_SAMPLES_PASSED);
        const GLuint n = q.get();
        EXPECT_TRUE(glIsQuery(n));
        q.reset();
        EXPECT_FALSE(glIsQuery(n));
    }
    {
        gl::Shader s = gl::createShader(GL_FRAGMENT_SHADER);
        const GLuint n = s.get();
        EXPECT_TRUE(glIsShader(n));
        s.reset();
        EXPECT_FALSE(glIsShader(n));
    }
    {
        gl::Program p = gl::createProgram();
        const GLuint n = p.get();
        EXPECT_TRUE(glIsProgram(n));
        p.reset();
        EXPECT_FALSE(glIsProgram(n));
    }
    {
        gl::Texture t = gl::genTexture();
        const GLuint n = t.get();
        EXPECT_NE(n, 0u);
        t.reset();
        EXPECT_FALSE(glIsTexture(n));
    }
}

TEST_F(GlHandleGLTest, ReleaseHandsTheNameOver) {
    CountedTexture a = makeCounted();
    const GLuint n = a.release();
    EXPECT_FALSE(a);
    EXPECT_TRUE(glIsTexture(n));
    EXPECT_TRUE(deletions().empty());
    CountedTexture again(n);
    again.reset();
    EXPECT_EQ(deletions()[n], 1);
}

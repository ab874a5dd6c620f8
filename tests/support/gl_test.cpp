#include "gl_test.h"

namespace speculum::test {

void GlTest::SetUp() {
    auto context = node::GlContext::createHeadless();
    ASSERT_TRUE(context.ok()) << "no headless GL context: " << context.error().message;
    mContext = std::move(context.value());
}

} // namespace speculum::test

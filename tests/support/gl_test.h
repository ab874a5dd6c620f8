#pragma once
// The fixture of every test that draws with GL: a headless GL 4.5 core context (EGL
// surfaceless, llvmpipe in CI), made the way a node makes it (node::GlContext), current on the
// test's thread from SetUp until the fixture is destroyed: after a derived fixture's members, so
// renderers a fixture holds still have their context when they release their GL objects.
//
// Without a context the test fails in SetUp with EGL's reason: the GL tests carry the CTest
// label "gl" and run where GL is promised (deploy/test.sh installs Mesa), so a missing context is
// a broken machine to be reported, not a test to skip quietly. A fixture that adds its own
// SetUp calls GlTest::SetUp() first and returns when HasFatalFailure().

#include "speculum/node/gl_context.h"

#include <gtest/gtest.h>

#include <memory>

namespace speculum::test {

class GlTest : public ::testing::Test {
protected:
    void SetUp() override;

    std::unique_ptr<node::GlContext> mContext;
};

} // namespace speculum::test

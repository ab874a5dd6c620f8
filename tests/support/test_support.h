#pragma once
// Shared helpers for tests: where the repo and shared assets are, and golden-image checks that
// write actual/expected/diff images on failure.

#include "speculum/common/image.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

namespace speculum::test {

std::filesystem::path sourceDir();
// ../shared/assets beside the repo, or $SPECULUM_ASSETS; empty when absent (tests then skip).
std::filesystem::path sharedAssets();
// Per-test output folder under the build tree (created).
std::filesystem::path outputDir(const std::string& testName);

// Compares and, if `ok` is false for the given limits, writes <name>-actual.png,
// <name>-expected.png and <name>-diff.png into outputDir and returns a description.
struct GoldenLimits {
    int pixelThreshold = 0;      // channel difference that counts a pixel as different
    long maxDifferentPixels = 0; // how many such pixels are tolerated
    double maxMeanAbsDiff = 0.0; // mean channel difference tolerated
};
::testing::AssertionResult imagesMatch(const ImageRGBA8& actual, const ImageRGBA8& expected,
                                       const GoldenLimits& limits, const std::string& name);

} // namespace speculum::test

#include "test_support.h"

#include <cstdlib>
#include <sstream>

namespace speculum::test {

std::filesystem::path sourceDir() {
    return SPECULUM_SOURCE_DIR;
}

std::filesystem::path sharedAssets() {
    if (const char* env = std::getenv("SPECULUM_ASSETS"); env && *env) {
        return std::filesystem::exists(env) ? std::filesystem::path(env) : std::filesystem::path();
    }
    auto p = sourceDir().parent_path() / "shared" / "assets";
    return std::filesystem::exists(p) ? p : std::filesystem::path();
}

std::filesystem::path outputDir(const std::string& testName) {
    auto p = std::filesystem::path(SPECULUM_BINARY_DIR) / "test-output" / testName;
    std::filesystem::create_directories(p);
    return p;
}

::testing::AssertionResult imagesMatch(const ImageRGBA8& actual, const ImageRGBA8& expected,
                                       const GoldenLimits& limits, const std::string& name) {
    if (actual.width != expected.width || actual.height != expected.height) {
        return ::testing::AssertionFailure()
               << name << ": size " << actual.width << "x" << actual.height << " vs expected "
               << expected.width << "x" << expected.height;
    }
    ImageDiff d = compareImages(actual, expected, limits.pixelThreshold);
    std::ostringstream msg;
    msg << name << ": " << d.pixelsOverThreshold << " pixels differ by more than "
        << limits.pixelThreshold << " (allowed " << limits.maxDifferentPixels << "), mean abs diff "
        << d.meanAbsDiff << " (allowed " << limits.maxMeanAbsDiff << "), max channel diff "
        << d.maxChannelDiff;
    bool ok = d.pixelsOverThreshold <= limits.maxDifferentPixels &&
              d.meanAbsDiff <= limits.maxMeanAbsDiff;
    if (ok) {
        return ::testing::AssertionSuccess() << msg.str();
    }
    auto dir = outputDir("golden");
    (void)writeImage(actual, dir / (name + "-actual.png"));
    (void)writeImage(expected, dir / (name + "-expected.png"));
    (void)writeImage(d.diffImage, dir / (name + "-diff.png"));
    msg << "; images written to " << dir.string();
    return ::testing::AssertionFailure() << msg.str();
}

} // namespace speculum::test

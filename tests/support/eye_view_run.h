#pragma once
// The eye-view tests' shared steps: one renderEyeView run (its report printed, a failure a
// contract violation) and, on a failed image check, the view, its reference and their diff.
#include "speculum/common/check.h"
#include "speculum/common/image.h"
#include "speculum/eval/eye_view.h"

#include <filesystem>
#include <iostream>
#include <string>

namespace speculum::test {

inline eval::EyeViewResult runEyeView(const eval::EyeViewOptions& opt) {
    auto result = eval::renderEyeView(opt);
    SPECULUM_CHECK(result.ok()) << result.error().message;
    std::cout << result->report();
    return std::move(result.value());
}

// <name>-actual.png, -reference.png, -diff.png in the test's working directory.
inline void writeEyeViewFailureImages(const std::string& name, const ImageRGBA8& actual,
                                      const eval::EyeViewResult& r) {
    (void)writeImage(actual, name + "-actual.png");
    (void)writeImage(r.reference, name + "-reference.png");
    (void)writeImage(compareImages(actual, r.reference, 0).diffImage, name + "-diff.png");
    std::cout << name << ": images written to " << std::filesystem::current_path().string() << "\n";
}

} // namespace speculum::test

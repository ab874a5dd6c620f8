// MPCDI: the zip, its XML and the PFM and PNG entries, for any bytes; and Bourke warp meshes.

#include "fuzz_support.h"
#include "speculum/display/bourke.h"
#include "speculum/display/mpcdi.h"

using namespace speculum;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const auto file = fuzz::writeInput(data, size, ".mpcdi");
    (void)display::readMpcdi(file);
    (void)display::readMpcdi(file, {.onlyRegion = "projector-0", .warpTopDown = true});
    if (auto mesh = display::readBourkeMesh(file)) {
        (void)display::tableFromBourke(*mesh, 16, 12);
    }
    return 0;
}

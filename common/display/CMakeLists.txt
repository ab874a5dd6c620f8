# What master, node and calibration share about how a tile reaches the screen: warp tables and
# their files, dome projection and tile frusta, render settings, pattern descriptions, the CPU
# preview (stitch, eye view). Depends on common only, so the runtime node can link it without
# the calibration tool's libraries (OpenCV). libzip and pugixml read and write MPCDI files
# (mpcdi.h), which a node may be given instead of Speculum's own tables.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
find_package(pugixml REQUIRED)

file(GLOB SPECULUM_DISPLAY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
speculum_module(display
    SOURCES ${SPECULUM_DISPLAY_SOURCES}
    PUBLIC_DEPS speculum::common
    PRIVATE_DEPS PkgConfig::LIBZIP pugixml::pugixml)

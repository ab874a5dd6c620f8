cmake_minimum_required(VERSION 3.25)
project(Speculum VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
    set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(SPECULUM_WITH_TESTS "Build the test suite" ON)
option(SPECULUM_WITH_BENCHMARKS "Build the benchmark targets" ON)
option(SPECULUM_WITH_SANITIZERS "Build with ASan and UBSan" OFF)
# libFuzzer targets under tests/fuzz (clang only); deploy/fuzz.sh configures a build-fuzz/ tree
# with this and the sanitizers, and builds only what the fuzzers need.
option(SPECULUM_FUZZ "Build the libFuzzer targets (clang)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(SpeculumTarget)

find_package(PkgConfig REQUIRED)
find_package(glm REQUIRED)
find_package(OpenGL REQUIRED COMPONENTS EGL OpenGL)
find_package(glfw3 REQUIRED)
pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
find_package(FlatBuffers REQUIRED)
find_program(FLATC flatc REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(tinyobjloader REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(Threads REQUIRED)

if(SPECULUM_WITH_SANITIZERS)
    # Any UB report fails the run (a test or a fuzz target), instead of a line in a log.
    add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined
                        -fno-omit-frame-pointer)
    add_link_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined)
endif()
if(SPECULUM_FUZZ)
    if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
        message(FATAL_ERROR "SPECULUM_FUZZ needs clang (CXX=clang++): libFuzzer is clang's")
    endif()
    # Coverage instrumentation for every library; the fuzz executables add libFuzzer's main.
    add_compile_options(-fsanitize=fuzzer-no-link)
endif()

add_subdirectory(shaders)
add_subdirectory(common)
add_subdirectory(protocol)
add_subdirectory(common/cli)
add_subdirectory(calibration)
add_subdirectory(renderer-node)
add_subdirectory(master)
add_subdirectory(calibration/app)
add_subdirectory(calibration/eval)
add_subdirectory(calibration/bench)
add_subdirectory(deploy)

if(SPECULUM_WITH_TESTS)
    enable_testing()
    add_subdirectory(tests)
endif()
if(SPECULUM_FUZZ)
    add_subdirectory(tests/fuzz)
endif()

# `cpack -G DEB` in the build folder: one package with the programs, the launcher, configs, scenes
# and unit templates (what `cmake --install` installs). Library dependencies come from the
# binaries (dpkg-shlibdeps, Debian 12's names); the rest is named here: Mesa's EGL/GL drivers
# (loaded at run time, not linked), python3 for speculum-wall, ssh and iproute2 for its hosts.
set(CPACK_PACKAGE_NAME speculum)
set(CPACK_PACKAGE_VENDOR "Speculum")
set(CPACK_PACKAGE_CONTACT "Speculum maintainers <speculum@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "Distributed render cluster for multi-projector walls and domes")
set(CPACK_PACKAGE_DESCRIPTION
    "A master and one renderer node per projector render a scene with region-restricted cube \
environment maps behind a swap barrier; includes the calibration tool and the wall launcher.")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION graphics)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "libegl-mesa0, libgl1-mesa-dri, python3 (>= 3.11)")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "openssh-client, openssl")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "iproute2, xvfb")
include(CPack)

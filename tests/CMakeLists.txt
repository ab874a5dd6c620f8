# Every tests/*Test.cpp is one GoogleTest executable. Names ending in GLTest need a GL context
# (EGL surfaceless on llvmpipe) and carry the CTest label "gl"; the rest run anywhere.
find_package(GTest REQUIRED)
include(GoogleTest)

file(GLOB SPECULUM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*Test.cpp)
# OpenCV's structured_light module is the tests' reference for the pattern sequence and the
# Gray-code decode; core for the homography DLT's SVD. Private: no test sees OpenCV types.
find_package(OpenCV REQUIRED COMPONENTS core structured_light)

file(GLOB SPECULUM_TEST_SUPPORT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/support/*.cpp)
add_library(speculum_testsupport STATIC ${SPECULUM_TEST_SUPPORT_SOURCES})
target_include_directories(speculum_testsupport PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_include_directories(speculum_testsupport SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(speculum_testsupport PUBLIC speculum::common speculum::calibration
    speculum::node speculum::warpboard speculum::raytrace GTest::gtest PRIVATE ${OpenCV_LIBS})
speculum_warnings(speculum_testsupport)
target_compile_definitions(speculum_testsupport PUBLIC
    SPECULUM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SPECULUM_BINARY_DIR="${PROJECT_BINARY_DIR}"
    SPECULUM_NODE_EXE="$<TARGET_FILE:speculum-node>"
    SPECULUM_MASTER_EXE="$<TARGET_FILE:speculum-master>"
    SPECULUM_CALIBRATE_EXE="$<TARGET_FILE:speculum-calibrate>")

# The USB warp board's libusb tests emulate the board in umockdev's testbed, which needs its
# preload library in the test process (umockdev-wrapper). Without umockdev they are not built;
# under the sanitizers (whose runtime must be the first library loaded) they run unwrapped and
# skip, saying why.
pkg_check_modules(UMOCKDEV QUIET IMPORTED_TARGET umockdev-1.0)
find_program(UMOCKDEV_WRAPPER umockdev-wrapper)
if(NOT UMOCKDEV_FOUND OR NOT UMOCKDEV_WRAPPER)
    message(WARNING "umockdev not found (deploy/install-deps.sh installs it): the USB warp "
                    "board's libusb tests (WarpBoardUsbTest, WarpBoardNodeGLTest) are not built")
    list(FILTER SPECULUM_TEST_SOURCES EXCLUDE REGEX "/WarpBoard(Usb|Node)[A-Za-z]*Test\\.cpp$")
endif()
pkg_check_modules(LIBUSB_TEST REQUIRED IMPORTED_TARGET libusb-1.0)

foreach(src ${SPECULUM_TEST_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE speculum_testsupport speculum::common speculum::protocol
        speculum::display speculum::calibration speculum::calibrate speculum::eval speculum::node speculum::master
        speculum::warpboard speculum::raytrace GTest::gtest_main Threads::Threads)
    speculum_warnings(${name})
    if(name MATCHES "Cluster|Window|Launcher|Install|Rejoin|Restart|ExitCode|MasterTest|ScaleTest")
        # Spawns the real executables.
        add_dependencies(${name} speculum-node speculum-master speculum-calibrate)
    endif()
    if(name MATCHES "GLTest$")
        set(labels gl)
    else()
        set(labels cpu)
    endif()
    if(name MATCHES "^WarpBoard(Usb|Node)")
        # Run (and listed) through umockdev-wrapper: see above.
        target_link_libraries(${name} PRIVATE PkgConfig::UMOCKDEV PkgConfig::LIBUSB_TEST)
        if(NOT SPECULUM_WITH_SANITIZERS)
            set_target_properties(${name} PROPERTIES CROSSCOMPILING_EMULATOR ${UMOCKDEV_WRAPPER})
        endif()
    endif()
    gtest_discover_tests(${name}
        WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
        PROPERTIES LABELS "${labels}" ENVIRONMENT "LP_NUM_THREADS=2"
        DISCOVERY_TIMEOUT 60)
endforeach()

# The renderer's private RAII GL handles are header-only; their test reaches into the module.
target_include_directories(GlHandleGLTest PRIVATE ${PROJECT_SOURCE_DIR}/renderer-node/src)
target_link_libraries(GlHandleGLTest PRIVATE PkgConfig::EPOXY)

# ImageIoTest writes its fixtures with libpng and libjpeg directly: grey, palette and 16-bit
# PNGs and JPEGs, which writeImage never produces but textures and probes arrive as.
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)
target_link_libraries(ImageIoTest PRIVATE PNG::PNG JPEG::JPEG)

# WarpBoardNodeGLTest makes the node's private TileFrames with a (emulated) USB warp board.
if(TARGET WarpBoardNodeGLTest)
    target_include_directories(WarpBoardNodeGLTest PRIVATE ${PROJECT_SOURCE_DIR}/renderer-node/src)
endif()

# EnvSupplyTest checks the face assignment of the node's private env_supply.h.
target_include_directories(EnvSupplyTest PRIVATE ${PROJECT_SOURCE_DIR}/renderer-node/src)

# InstallGLTest installs this build tree into a temporary prefix: every installed program must be
# built first.
target_compile_definitions(InstallGLTest PRIVATE SPECULUM_CMAKE_COMMAND="${CMAKE_COMMAND}")
add_dependencies(InstallGLTest speculum-node speculum-master speculum-calibrate speculum-eye-view)

# TraceWriterTest places node events through the master's private trace_writer.h.
target_include_directories(TraceWriterTest PRIVATE ${PROJECT_SOURCE_DIR}/master/src)

# MpcdiTest writes zips by hand (any size a hostile file could claim) with zlib's deflate.
find_package(ZLIB REQUIRED)
target_link_libraries(MpcdiTest PRIVATE ZLIB::ZLIB)

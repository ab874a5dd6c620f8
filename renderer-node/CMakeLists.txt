file(GLOB SPECULUM_NODE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
speculum_module(node
    SOURCES ${SPECULUM_NODE_SOURCES}
    PUBLIC_DEPS speculum::common speculum::protocol speculum::display
    PRIVATE_DEPS speculum::shaders speculum::warpboard PkgConfig::EPOXY OpenGL::EGL glfw spdlog::spdlog)

add_executable(speculum-node main.cpp)
target_link_libraries(speculum-node PRIVATE speculum::node speculum::warpboard speculum::cli CLI11::CLI11 spdlog::spdlog)
speculum_warnings(speculum-node)
install(TARGETS speculum-node RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})


if(SPECULUM_WITH_BENCHMARKS)
    add_executable(speculum-bench-region bench/region_bench.cpp)
    target_link_libraries(speculum-bench-region PRIVATE speculum::node speculum::cli CLI11::CLI11 spdlog::spdlog
                                                        PkgConfig::EPOXY)
    speculum_warnings(speculum-bench-region)
    add_executable(speculum-bench-frame bench/frame_bench.cpp)
    target_link_libraries(speculum-bench-frame PRIVATE speculum::node speculum::cli CLI11::CLI11)
    speculum_warnings(speculum-bench-frame)
    # Time versus error against the ray-traced reference; OpenCV's quality module for SSIM.
    find_package(OpenCV REQUIRED COMPONENTS core imgproc quality)
    add_executable(speculum-bench-accuracy bench/accuracy_bench.cpp)
    target_link_libraries(speculum-bench-accuracy PRIVATE speculum::node speculum::raytrace
                                                          speculum::cli CLI11::CLI11 spdlog::spdlog
                                                          ${OpenCV_LIBS})
    target_include_directories(speculum-bench-accuracy SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
    speculum_warnings(speculum-bench-accuracy)
endif()

file(GLOB SPECULUM_COMMON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
speculum_module(common
    SOURCES ${SPECULUM_COMMON_SOURCES}
    PUBLIC_DEPS glm::glm
    PRIVATE_DEPS tomlplusplus::tomlplusplus tinyobjloader::tinyobjloader OpenImageIO::OpenImageIO
                 spdlog::spdlog)
add_subdirectory(display)

# Image files: libpng, libjpeg-turbo and OpenEXR straight from Debian (Radiance HDR and PFM are
# read by hand). Not OpenImageIO: Debian builds it against OpenCV, which would put OpenCV into
# every process that reads a texture, the runtime node included.
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)
find_package(OpenEXR CONFIG REQUIRED)

file(GLOB SPECULUM_COMMON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
speculum_module(common
    SOURCES ${SPECULUM_COMMON_SOURCES}
    PUBLIC_DEPS glm::glm
    PRIVATE_DEPS tomlplusplus::tomlplusplus tinyobjloader::tinyobjloader PNG::PNG JPEG::JPEG
                 OpenEXR::OpenEXR spdlog::spdlog)
add_subdirectory(display)
add_subdirectory(warpboard)
add_subdirectory(raytrace)

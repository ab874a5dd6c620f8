# GLSL sources live here as plain files and are embedded into the library at build time, so the
# node never looks for shader files at run time. `#include "x.glsl"` lines are expanded while
# embedding (GLSL has no include); every .glsl/.vert/.frag edit re-runs the embed step.
file(GLOB SPECULUM_SHADER_FILES CONFIGURE_DEPENDS
    ${CMAKE_CURRENT_SOURCE_DIR}/glsl/*.glsl
    ${CMAKE_CURRENT_SOURCE_DIR}/glsl/*.vert
    ${CMAKE_CURRENT_SOURCE_DIR}/glsl/*.frag
    ${CMAKE_CURRENT_SOURCE_DIR}/glsl/*.geom
    ${CMAKE_CURRENT_SOURCE_DIR}/glsl/*.comp)
set(SPECULUM_SHADERS_GENERATED ${CMAKE_CURRENT_BINARY_DIR}/generated/embedded_shaders.cpp)
add_custom_command(
    OUTPUT ${SPECULUM_SHADERS_GENERATED}
    COMMAND ${CMAKE_COMMAND} -DSHADER_DIR=${CMAKE_CURRENT_SOURCE_DIR}/glsl
            -DOUTPUT=${SPECULUM_SHADERS_GENERATED}
            -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/EmbedShaders.cmake
    DEPENDS ${SPECULUM_SHADER_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/EmbedShaders.cmake
    COMMENT "Embedding GLSL shaders"
    VERBATIM)

add_library(speculum_shaders STATIC ${CMAKE_CURRENT_SOURCE_DIR}/src/shaders.cpp
                                    ${SPECULUM_SHADERS_GENERATED})
add_library(speculum::shaders ALIAS speculum_shaders)
target_include_directories(speculum_shaders PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                            PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(speculum_shaders PUBLIC speculum::common)
speculum_warnings(speculum_shaders)

add_library(speculum_shaders STATIC ${CMAKE_CURRENT_SOURCE_DIR}/placeholder.cpp)
add_library(speculum::shaders ALIAS speculum_shaders)

# CPU ray-traced ground truth for the renderer's images (Embree 3): the same pixels the GL
# renderer draws before the warp, but mirrors show true one-bounce reflections traced from the
# hit point, with the parallax a cube map rendered from the mirror's centre cannot have. Also
# the one CPU port of the shaders' sky and display transform. Benchmarks and tests only: the
# node does not link it.
find_package(embree 3 REQUIRED)
find_package(Threads REQUIRED)
file(GLOB SPECULUM_RAYTRACE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
speculum_module(raytrace
    SOURCES ${SPECULUM_RAYTRACE_SOURCES}
    PUBLIC_DEPS speculum::common
    PRIVATE_DEPS embree Threads::Threads)

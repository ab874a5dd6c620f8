file(GLOB SPECULUM_PROTOCOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
speculum_module(protocol
    SOURCES ${SPECULUM_PROTOCOL_SOURCES}
    PUBLIC_DEPS speculum::common
    PRIVATE_DEPS flatbuffers::flatbuffers OpenSSL::Crypto Threads::Threads spdlog::spdlog)

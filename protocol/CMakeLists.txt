# zlib: the frame header's CRC-32 (private: no consumer sees zlib).
find_package(ZLIB REQUIRED)

file(GLOB SPECULUM_PROTOCOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)

# The FlatBuffers code is generated into the build tree and stays private to the library: no
# consumer sees flatbuffers types, so the schema can change without touching anyone else.
set(SPECULUM_PROTOCOL_SCHEMA ${CMAKE_CURRENT_SOURCE_DIR}/schema/speculum.fbs)
set(SPECULUM_PROTOCOL_GENERATED_DIR ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(SPECULUM_PROTOCOL_GENERATED_HEADER ${SPECULUM_PROTOCOL_GENERATED_DIR}/speculum_generated.h)
add_custom_command(
    OUTPUT ${SPECULUM_PROTOCOL_GENERATED_HEADER}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${SPECULUM_PROTOCOL_GENERATED_DIR}
    COMMAND ${FLATC} --cpp -o ${SPECULUM_PROTOCOL_GENERATED_DIR} ${SPECULUM_PROTOCOL_SCHEMA}
    DEPENDS ${SPECULUM_PROTOCOL_SCHEMA}
    COMMENT "flatc: generating speculum_generated.h"
    VERBATIM)

speculum_module(protocol
    SOURCES ${SPECULUM_PROTOCOL_SOURCES} ${SPECULUM_PROTOCOL_GENERATED_HEADER}
    PUBLIC_DEPS speculum::common speculum::display
    PRIVATE_DEPS flatbuffers::flatbuffers OpenSSL::Crypto ZLIB::ZLIB Threads::Threads spdlog::spdlog)
# SYSTEM: generated code is not held to our warning flags.
target_include_directories(speculum_protocol SYSTEM PRIVATE ${SPECULUM_PROTOCOL_GENERATED_DIR})

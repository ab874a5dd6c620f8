# The USB warp/colour board (docs/usb-warp-board.md): its wire format, the protocol client that
# uploads a projector's warp and colour tables, and the libusb transport. A module of its own so
# that the node, its command line and the tests share it, and nothing else links libusb.
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)
file(GLOB SPECULUM_WARPBOARD_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
speculum_module(warpboard
    SOURCES ${SPECULUM_WARPBOARD_SOURCES}
    PUBLIC_DEPS speculum::common speculum::display
    PRIVATE_DEPS PkgConfig::LIBUSB OpenSSL::Crypto spdlog::spdlog)

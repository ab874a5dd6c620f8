# videoio + imgcodecs: VideoCaptureSource (cameras, streams, image sequences); Debian's
# libopencv-dev brings both (libopencv-videoio-dev, libopencv-imgcodecs-dev). imgproc: the
# simulator's defocus and the decoder's window filters. The library builds its patterns without
# OpenCV's structured_light; the tests use that module as their reference.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
# The camera-pose bundle adjustment (camera_pose.h) and the planar homography refinement
# (planar_fit.h): Debian's libceres-dev; Eigen (libeigen3-dev) for the DLT's eigen-solve.
find_package(Ceres REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)

file(GLOB SPECULUM_CALIBRATION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
speculum_module(calibration
    SOURCES ${SPECULUM_CALIBRATION_SOURCES}
    PUBLIC_DEPS speculum::common speculum::display
    PRIVATE_DEPS ${OpenCV_LIBS} Ceres::ceres Eigen3::Eigen)
# OpenCV stays out of the public headers; its include path is needed by the sources only.
target_include_directories(speculum_calibration SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})

# speculum-calibrate (needs the master's session as well) is built from app/, after the master.

# speculum-bench-calibration: what calibration accuracy costs in time, on the simulated rig
# (README "Calibration accuracy versus time"). Joins the calibration to the node's renderer for
# the warp pass's time, so it lives beside the evaluation tools, not in either library.
add_executable(speculum-bench-calibration calibration_bench.cpp)
target_link_libraries(speculum-bench-calibration PRIVATE speculum::calibration speculum::node
    speculum::cli CLI11::CLI11)
speculum_warnings(speculum-bench-calibration)

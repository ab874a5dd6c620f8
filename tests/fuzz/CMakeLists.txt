# libFuzzer targets, one per decoder (SPECULUM_FUZZ=ON with clang; deploy/fuzz.sh builds and
# runs them). The libraries are instrumented for coverage by the top-level options; only these
# executables link libFuzzer's main.
set(SPECULUM_FUZZ_TARGETS fuzz_wire fuzz_toml fuzz_pfm fuzz_obj fuzz_hdr fuzz_bundle fuzz_mpcdi)
foreach(target ${SPECULUM_FUZZ_TARGETS})
    add_executable(${target} ${target}.cpp)
    target_link_libraries(${target} PRIVATE speculum::common speculum::display
                                            speculum::protocol)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    speculum_warnings(${target})
endforeach()
add_custom_target(speculum-fuzz-targets DEPENDS ${SPECULUM_FUZZ_TARGETS})

# Writes the binary seeds of the corpus; a plain program (no libFuzzer main).
add_executable(speculum-fuzz-make-seeds make_seeds.cpp)
target_link_libraries(speculum-fuzz-make-seeds PRIVATE speculum::common speculum::display
                                                       speculum::protocol)
speculum_warnings(speculum-fuzz-make-seeds)

# Warnings are errors per target, PRIVATE, so consumers of our headers are not forced into them.
function(speculum_warnings target)
    target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow
                                             -Wnon-virtual-dtor -Wno-missing-field-initializers)
    # The GCC build holds the warnings; a clang fuzz build is for crashes, and clang warns about
    # other things than GCC does.
    if(NOT SPECULUM_FUZZ)
        target_compile_options(${target} PRIVATE -Werror)
    endif()
    if(SPECULUM_WITH_SANITIZERS AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
        # GCC 12's flow analysis under ASan reports std::regex and std::function internals as
        # maybe-uninitialized: false positives the normal build does not see.
        target_compile_options(${target} PRIVATE -Wno-maybe-uninitialized)
    endif()
endfunction()

# One library per module folder: public headers under <module>/include/speculum/<module>/,
# sources in <module>/src/, target speculum_<name> aliased speculum::<name>.
function(speculum_module name)
    cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
    add_library(speculum_${name} STATIC ${ARG_SOURCES})
    add_library(speculum::${name} ALIAS speculum_${name})
    target_include_directories(speculum_${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
    target_link_libraries(speculum_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
    speculum_warnings(speculum_${name})
endfunction()

cmake_minimum_required(VERSION 3.16)

# The version lives in include/sparsepose/version.hpp; CMake reads it from there (one source of truth).
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/include/sparsepose/version.hpp" _sp_version_lines
     REGEX "#define SPARSEPOSE_VERSION_(MAJOR|MINOR|PATCH) ")
foreach(_line ${_sp_version_lines})
  if(_line MATCHES "#define SPARSEPOSE_VERSION_(MAJOR|MINOR|PATCH) ([0-9]+)")
    set(_sp_${CMAKE_MATCH_1} ${CMAKE_MATCH_2})
  endif()
endforeach()

project(sparsepose VERSION ${_sp_MAJOR}.${_sp_MINOR}.${_sp_PATCH} LANGUAGES CXX)

if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(SPARSEPOSE_MAIN_PROJECT ON)
else()
  set(SPARSEPOSE_MAIN_PROJECT OFF)
endif()

option(SPARSEPOSE_BUILD_TESTS "Build the doctest suites" ${SPARSEPOSE_MAIN_PROJECT})
option(SPARSEPOSE_BUILD_TOOLS "Build the sparsepose command-line tool" ${SPARSEPOSE_MAIN_PROJECT})
option(SPARSEPOSE_BUILD_EXAMPLES "Build the examples" ${SPARSEPOSE_MAIN_PROJECT})
option(SPARSEPOSE_BUILD_BENCHMARKS "Build the benchmarks in bench/" ${SPARSEPOSE_MAIN_PROJECT})
option(SPARSEPOSE_USE_OPENMP "Use OpenMP threads (OFF: single-threaded, same results)" ON)
# Data-parallel training on MPI (docs/distributed.md). OFF: the library target stays MPI-free; the tool
# still uses MPI when CMake finds it (SPARSEPOSE_TOOL_MPI, tools/CMakeLists.txt).
option(SPARSEPOSE_USE_MPI "Link MPI into the library target (defines SPARSEPOSE_USE_MPI for its users)" OFF)
option(SPARSEPOSE_TOOL_MPI "Build the sparsepose tool with MPI when CMake finds it" ON)
option(SPARSEPOSE_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
# UBSan checks to leave out of a sanitizer build, e.g. "null,alignment" (scripts/test.sh's sanitizer leg:
# those two instrument every access through a pointer, a third of that leg's compile time; ASan still
# reports a null dereference as a SEGV with its stack, and x86 loads do not fault on misalignment).
set(SPARSEPOSE_SANITIZE_SKIP "" CACHE STRING "UBSan checks left out of SPARSEPOSE_SANITIZE builds (-fno-sanitize=LIST)")
set(_sp_sanitize_flags -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
if(SPARSEPOSE_SANITIZE_SKIP)
  list(APPEND _sp_sanitize_flags -fno-sanitize=${SPARSEPOSE_SANITIZE_SKIP})
endif()
# Compile the test suites and the tool as a few large translation units (CMake unity builds): most of the
# build time is instantiating and compiling the same templates in every unit (docs/design.md, "Tests and CI").
option(SPARSEPOSE_UNITY_BUILD "Build the tests and the tool as a few large translation units" ON)
# libFuzzer targets fuzz_<reader> for every reader of outside data (tests/fuzz/README.md): clang++ only;
# each gets a ctest (label "fuzz") that replays its committed corpus.
option(SPARSEPOSE_BUILD_FUZZERS "Build the libFuzzer targets in tests/fuzz (needs clang++)" OFF)
# The same targets as one program that replays the corpora under ASan + UBSan (tests/fuzz/fuzz_replay.cpp):
# ON in sanitizer builds of the tests and in fuzzer builds.
if((SPARSEPOSE_SANITIZE AND SPARSEPOSE_BUILD_TESTS) OR SPARSEPOSE_BUILD_FUZZERS)
  set(_sp_replay_default ON)
else()
  set(_sp_replay_default OFF)
endif()
option(SPARSEPOSE_BUILD_FUZZ_REPLAY "Build tests/fuzz as one corpus-replay program with ctests" ${_sp_replay_default})
option(SPARSEPOSE_BROWSER_TESTS "Register the viewer test that runs headless chromium (tests/viewer_browser_test.sh)" ON)
# -march=native for our own tools/tests/benchmarks only: without it Eigen's GEMM uses SSE2 and runs at a
# fraction of the machine's peak. ON by default for the top-level project; never set on the INTERFACE target.
option(SPARSEPOSE_NATIVE "Compile tools/tests/benchmarks with -march=native (never set on the library target)"
       ${SPARSEPOSE_MAIN_PROJECT})

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)

add_library(sparsepose INTERFACE)
add_library(sparsepose::sparsepose ALIAS sparsepose)
target_compile_features(sparsepose INTERFACE cxx_std_17)
target_include_directories(sparsepose INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(sparsepose INTERFACE Eigen3::Eigen nlohmann_json::nlohmann_json)
if(SPARSEPOSE_USE_OPENMP)
  find_package(OpenMP REQUIRED)
  target_link_libraries(sparsepose INTERFACE OpenMP::OpenMP_CXX)
endif()
if(SPARSEPOSE_USE_MPI)
  find_package(MPI REQUIRED COMPONENTS CXX)
  target_link_libraries(sparsepose INTERFACE MPI::MPI_CXX)
  target_compile_definitions(sparsepose INTERFACE SPARSEPOSE_USE_MPI=1)
endif()

# Settings for the project's own targets only (never leaked to consumers of the INTERFACE target).
add_library(sparsepose_dev INTERFACE)
target_link_libraries(sparsepose_dev INTERFACE sparsepose)
target_compile_options(sparsepose_dev INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic>)
target_compile_definitions(sparsepose_dev INTERFACE
  SPARSEPOSE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
if(SPARSEPOSE_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native SPARSEPOSE_HAS_MARCH_NATIVE)
  if(SPARSEPOSE_HAS_MARCH_NATIVE)
    target_compile_options(sparsepose_dev INTERFACE -march=native)
    # GCC 12 reports a false (maybe-)uninitialized use inside its own AVX-512 intrinsics
    # (_mm512_undefined_ps, GCC bug 105593, fixed in GCC 13) wherever Eigen's AVX-512 packet code is
    # inlined, in system headers we cannot annotate; silence those two warnings for that compiler only
    # (clang builds keep checking uninitialized use).
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
      target_compile_options(sparsepose_dev INTERFACE -Wno-maybe-uninitialized -Wno-uninitialized)
    endif()
  else()
    message(STATUS "sparsepose: the compiler does not accept -march=native; building for its default ISA")
  endif()
endif()
if(SPARSEPOSE_SANITIZE)
  target_compile_options(sparsepose_dev INTERFACE ${_sp_sanitize_flags})
  target_link_options(sparsepose_dev INTERFACE -fsanitize=address,undefined)
endif()

# The C API (include/sparsepose/runtime/sparsepose_c.h): a shared library over the header-only tracker. Only the
# sp_* functions are exported (hidden visibility for everything else).
# Built WITHOUT -march=native (SPARSEPOSE_NATIVE does not apply here): the shared library must run on any
# x86-64 CPU. Its GEMM microkernels are compiled per function for AVX-512 and AVX2 (target attributes)
# and chosen at run time by cpuid (include/sparsepose/core/kernels/cpu.hpp), so it still uses them.
add_library(sparsepose_c SHARED src/sparsepose_c.cpp)
add_library(sparsepose::sparsepose_c ALIAS sparsepose_c)
target_link_libraries(sparsepose_c PRIVATE sparsepose)
target_compile_options(sparsepose_c PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic>)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  target_compile_options(sparsepose_c PRIVATE -Wno-maybe-uninitialized -Wno-uninitialized)  # GCC bug 105593, as above
endif()
if(SPARSEPOSE_SANITIZE)
  target_compile_options(sparsepose_c PRIVATE ${_sp_sanitize_flags})
  target_link_options(sparsepose_c PRIVATE -fsanitize=address,undefined)
endif()
target_include_directories(sparsepose_c PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_definitions(sparsepose_c PRIVATE SPARSEPOSE_C_BUILD)
set_target_properties(sparsepose_c PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
                      VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR} EXPORT_NAME sparsepose_c)
if(WIN32)
  # sparsepose_c.dll, the name the C# declarations of docs/c_api.md import (MinGW would add "lib").
  set_target_properties(sparsepose_c PROPERTIES PREFIX "")
  if(MINGW)
    # One DLL to drop into a Unity project: the C++ runtime, OpenMP and winpthreads linked in statically,
    # so it imports only KERNEL32.dll and msvcrt.dll (scripts/cross.sh checks this).
    target_link_options(sparsepose_c PRIVATE -static)
  endif()
endif()

if(SPARSEPOSE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SPARSEPOSE_BUILD_FUZZERS OR SPARSEPOSE_BUILD_FUZZ_REPLAY)
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()
if(SPARSEPOSE_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
if(SPARSEPOSE_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(SPARSEPOSE_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# ---- install + export + find_package(sparsepose) ----
install(TARGETS sparsepose sparsepose_c EXPORT sparseposeTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT sparseposeTargets NAMESPACE sparsepose::
        DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/sparsepose)
configure_package_config_file(cmake/sparseposeConfig.cmake.in
  ${PROJECT_BINARY_DIR}/sparseposeConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/sparsepose)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/sparseposeConfigVersion.cmake
  COMPATIBILITY SameMajorVersion ARCH_INDEPENDENT)
install(FILES ${PROJECT_BINARY_DIR}/sparseposeConfig.cmake ${PROJECT_BINARY_DIR}/sparseposeConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_DATADIR}/cmake/sparsepose)

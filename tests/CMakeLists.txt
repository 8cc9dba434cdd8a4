# doctest suites. The doctest main is compiled once into an object library; each suite links it.
find_package(doctest REQUIRED)
include(doctest)

add_library(sparsepose_test_main OBJECT test_main.cpp)
target_link_libraries(sparsepose_test_main PUBLIC sparsepose_dev doctest::doctest)

# `cmake --build B --target sparsepose_unit_tests` builds only the unit-test executables (the sanitizer
# build of scripts/test.sh uses it); `sparsepose_core_tests` the core suites that the clang++ and
# no-OpenMP builds run.
add_custom_target(sparsepose_unit_tests)
add_custom_target(sparsepose_core_tests)

# Build time is what CI pays for (scripts/test.sh builds the tests four ways on 2 cores): every
# translation unit re-parses Eigen, nlohmann-json and most of our headers, and instantiates their
# templates, about 30-50 CPU-seconds before a line of the test itself. So the tests are grouped into a
# few executables by area, each compiled as one translation unit (CMake's unity build); every test file
# keeps its helpers in a namespace named after the file (test_util.hpp holds the shared ones).
#
# sparsepose_add_test(NAME SOURCES... [LABELS label...] [CORE])
# Labels: "unit" (fast; the sanitizer build runs these), "long" (training runs; Release builds only).
# CORE: also built and run by the clang++ and no-OpenMP builds.
function(sparsepose_add_test name)
  cmake_parse_arguments(ARG "CORE" "" "SOURCES;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE sparsepose_test_main sparsepose_dev doctest::doctest)
  list(LENGTH ARG_SOURCES n_sources)
  if(n_sources GREATER 1 AND NOT name STREQUAL "test_two_tu")
    set_target_properties(${name} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
  endif()
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  if("unit" IN_LIST ARG_LABELS)
    add_dependencies(sparsepose_unit_tests ${name})
  endif()
  if(ARG_CORE)
    add_dependencies(sparsepose_core_tests ${name})
    list(APPEND ARG_LABELS core)
  endif()
  doctest_discover_tests(${name} PROPERTIES LABELS "${ARG_LABELS}"
    ENVIRONMENT "SPARSEPOSE_TEST_DATA=${CMAKE_CURRENT_SOURCE_DIR}/data")
endfunction()

# By area. A new test file joins the group of its area.
sparsepose_add_test(tests_core CORE SOURCES test_core.cpp test_gemm.cpp test_ops.cpp)
sparsepose_add_test(tests_nn CORE SOURCES test_nn.cpp test_optim.cpp)
sparsepose_add_test(test_gradcheck_table CORE SOURCES test_gradcheck_table.cpp)
sparsepose_add_test(tests_body SOURCES test_body_rotations.cpp test_body_forward_kinematics.cpp test_body_rot6d_fixtures.cpp)
sparsepose_add_test(tests_io SOURCES test_io_npy.cpp test_io_npz.cpp test_io_weights.cpp test_io_bvh.cpp)
sparsepose_add_test(tests_data SOURCES test_data_amass.cpp test_data_dataset.cpp test_data_prepare.cpp
                    test_data_sparse_signals.cpp)
sparsepose_add_test(tests_model SOURCES test_model.cpp test_eval.cpp test_eval_evaluate.cpp test_train.cpp)
sparsepose_add_test(tests_runtime SOURCES test_runtime_pipeline.cpp test_runtime_tracker.cpp test_runtime_c_api.cpp)
target_link_libraries(tests_runtime PRIVATE sparsepose_c)
sparsepose_add_test(tests_tools SOURCES test_cmd_fk.cpp test_cmd_track.cpp test_fixtures_tool.cpp test_repo_citations.cpp)
# Training runs and the full copies beside the repository: Release builds only.
sparsepose_add_test(tests_long SOURCES test_train_long.cpp test_model_paper.cpp test_data_amass_shared.cpp LABELS long)
if(SPARSEPOSE_BUILD_TOOLS)
  # The SIGKILL test runs the real tool.
  target_compile_definitions(tests_long PRIVATE SPARSEPOSE_TOOL_PATH="$<TARGET_FILE:sparsepose_tool>")
  add_dependencies(tests_long sparsepose_tool)
endif()
# Separate programs because they must be: the umbrella header in two translation units of one program
# (a missing `inline` is a link error), and the two allocation-counting programs (they replace the
# global operator new).
sparsepose_add_test(test_two_tu CORE SOURCES test_two_tu_a.cpp test_two_tu_b.cpp)
sparsepose_add_test(test_runtime_no_alloc SOURCES test_runtime_no_alloc.cpp)
sparsepose_add_test(test_runtime_tracker_no_alloc SOURCES test_runtime_tracker_no_alloc.cpp)

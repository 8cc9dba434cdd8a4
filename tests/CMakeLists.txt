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
# translation unit parses Eigen, nlohmann-json and our headers and instantiates the templates it uses, and
# a sanitizer build instruments all of that; the tests themselves are small. So the tests are grouped into a
# few executables by area, each compiled as one translation unit (CMake's unity build); every test file
# keeps its helpers in a namespace named after the file (test_util.hpp holds the shared ones).
#
# SPARSEPOSE_TEST_BATCHES=2 instead builds every area's tests into ONE executable, tests_unit, compiled
# as two translation units (halves a and b, one per core): the least compiling there is for a build that
# only runs the unit tests (the sanitizer build of scripts/test.sh).
set(SPARSEPOSE_TEST_BATCHES 0 CACHE STRING "0: one test executable per area; 2: all area suites in one executable of two units")
set_property(GLOBAL PROPERTY sparsepose_combined_sources "")
#
# sparsepose_add_test(NAME SOURCES... [LABELS label...] [CORE] [AREA] [HALF a|b])
# One label per test (doctest's discovery takes one): "unit" (fast; the sanitizer build runs these),
# "long" (training runs; Release builds only), "link" (the umbrella header compiles and links), "alloc"
# (the allocation-counting programs: Release builds; they replace operator new, which the sanitizers
# instrument themselves).
# CORE: also built and run by the clang++ and no-OpenMP builds. AREA: an area suite; it joins tests_unit
# when SPARSEPOSE_TEST_BATCHES > 0, in the translation unit HALF names (the halves are balanced by
# measured compile time). Sources may carry a UNITY_GROUP of their own (tests_core).
function(sparsepose_add_test name)
  cmake_parse_arguments(ARG "CORE;AREA" "HALF" "SOURCES;LABELS" ${ARGN})
  if(ARG_AREA AND SPARSEPOSE_TEST_BATCHES GREATER 0)
    foreach(src ${ARG_SOURCES})
      get_source_file_property(group ${src} UNITY_GROUP)
      if(NOT group)
        set_source_files_properties(${src} PROPERTIES UNITY_GROUP ${ARG_HALF})
      endif()
    endforeach()
    set_property(GLOBAL APPEND PROPERTY sparsepose_combined_sources ${ARG_SOURCES})
    return()
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE sparsepose_test_main sparsepose_dev doctest::doctest)
  list(LENGTH ARG_SOURCES n_sources)
  if(SPARSEPOSE_UNITY_BUILD AND n_sources GREATER 1 AND NOT name MATCHES "^test_(two_tu|umbrella)$")
    list(GET ARG_SOURCES 0 first_source)
    get_source_file_property(group ${first_source} UNITY_GROUP)
    if(group)
      set_target_properties(${name} PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
    else()
      set_target_properties(${name} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
    endif()
  endif()
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  if("unit" IN_LIST ARG_LABELS)
    add_dependencies(sparsepose_unit_tests ${name})
  endif()
  if(ARG_CORE)
    add_dependencies(sparsepose_core_tests ${name})
  endif()
  doctest_discover_tests(${name} PROPERTIES LABELS "${ARG_LABELS}"
    ENVIRONMENT "SPARSEPOSE_TEST_DATA=${CMAKE_CURRENT_SOURCE_DIR}/data")
endfunction()

# By area. A new test file joins the group of its area.
#
# tests_core: the engine (tensor, tape, gemm, ops, layers, optimizers, the gradient-check table) in two
# translation units, a and b, so that it builds on both cores.
# SPARSEPOSE_CORE_TESTS_ONE_UNIT: tests_core and the umbrella-header check (test_two_tu_a.cpp) as ONE unit,
# instead of tests_core's two and test_umbrella's one: for the clang++ and no-OpenMP legs of scripts/test.sh,
# which build nothing else that needs both cores, and where every unit pays the headers' cost again.
option(SPARSEPOSE_CORE_TESTS_ONE_UNIT "tests_core and the umbrella-header check in one translation unit" OFF)
if(SPARSEPOSE_CORE_TESTS_ONE_UNIT AND SPARSEPOSE_TEST_BATCHES GREATER 0)
  message(FATAL_ERROR "SPARSEPOSE_CORE_TESTS_ONE_UNIT needs SPARSEPOSE_TEST_BATCHES=0 (batches put tests_core into tests_unit)")
endif()
set(_sp_core_tests_a test_core.cpp test_gemm.cpp test_ops.cpp test_core_kernels.cpp test_thread_pool.cpp)
set(_sp_core_tests_b test_gradcheck_table.cpp test_nn.cpp test_optim.cpp)
if(SPARSEPOSE_CORE_TESTS_ONE_UNIT)
  set(_sp_core_tests ${_sp_core_tests_a} ${_sp_core_tests_b} test_two_tu_a.cpp test_umbrella_stub.cpp)
  set_source_files_properties(${_sp_core_tests} PROPERTIES UNITY_GROUP core)
else()
  set(_sp_core_tests ${_sp_core_tests_a} ${_sp_core_tests_b})
  set_source_files_properties(${_sp_core_tests_a} PROPERTIES UNITY_GROUP a)
  set_source_files_properties(${_sp_core_tests_b} PROPERTIES UNITY_GROUP b)
endif()
sparsepose_add_test(tests_core AREA CORE SOURCES ${_sp_core_tests})
sparsepose_add_test(tests_body AREA HALF a SOURCES test_body_rotations.cpp test_body_forward_kinematics.cpp
                    test_body_rot6d_fixtures.cpp)
sparsepose_add_test(tests_io AREA HALF a SOURCES test_io_npy.cpp test_io_npz.cpp test_io_weights.cpp test_io_bvh.cpp
                    test_io_bad_input.cpp)
sparsepose_add_test(tests_data AREA HALF a SOURCES test_data_amass.cpp test_data_dataset.cpp test_data_prepare.cpp
                    test_data_sparse_signals.cpp test_data_bad_input.cpp test_data_split_folders.cpp test_data_mmap.cpp)
sparsepose_add_test(tests_model AREA HALF b SOURCES test_model.cpp test_eval.cpp test_eval_evaluate.cpp test_train.cpp
                    test_train_run_safety.cpp test_model_ablations.cpp test_eval_kinetic.cpp
                    test_eval_geometric.cpp test_demo_tables.cpp test_model_avatarposer.cpp test_vaehmd.cpp
                    test_train_parallel.cpp)
sparsepose_add_test(tests_runtime AREA HALF a SOURCES test_runtime_pipeline.cpp test_runtime_tracker.cpp
                    test_runtime_c_api.cpp test_runtime_tracker_timing.cpp test_runtime_calibrate.cpp
                    test_runtime_viewer_inputs.cpp)
if(TARGET tests_runtime)
  target_link_libraries(tests_runtime PRIVATE sparsepose_c)  # the C API test
endif()
sparsepose_add_test(tests_tools AREA HALF b SOURCES test_cmd_fk.cpp test_cmd_track.cpp test_cmd_devices.cpp
                    test_fixtures_tool.cpp test_repo_citations.cpp test_repo_csharp.cpp test_cmd_avatarposer.cpp
                    test_cmd_train.cpp)
# Training runs and the full copies beside the repository: Release builds only.
sparsepose_add_test(tests_long SOURCES test_train_long.cpp test_model_paper.cpp test_data_amass_shared.cpp
                    test_cmd_track_eval.cpp LABELS long)
if(SPARSEPOSE_BUILD_TOOLS)
  # The SIGKILL test and track == eval run the real tool.
  target_compile_definitions(tests_long PRIVATE SPARSEPOSE_TOOL_PATH="$<TARGET_FILE:sparsepose_tool>")
  add_dependencies(tests_long sparsepose_tool)
endif()
# Separate programs because they must be: the umbrella header (every header) in two translation units of
# one program (a non-inline function in a header is a link error), the umbrella header in one unit (every
# header compiles; built only by the clang++ and no-OpenMP builds, through sparsepose_core_tests), and the
# allocation-counting program (it replaces the global operator new).
# With SPARSEPOSE_TEST_BATCHES the two halves of tests_unit are the two units: test_two_tu_a.cpp joins half
# a and test_two_tu_b.cpp half b, and no separate program is built.
if(SPARSEPOSE_TEST_BATCHES GREATER 0)
  set_source_files_properties(test_two_tu_a.cpp PROPERTIES UNITY_GROUP a)
  set_source_files_properties(test_two_tu_b.cpp PROPERTIES UNITY_GROUP b)
  set_property(GLOBAL APPEND PROPERTY sparsepose_combined_sources test_two_tu_a.cpp test_two_tu_b.cpp)
else()
  sparsepose_add_test(test_two_tu SOURCES test_two_tu_a.cpp test_two_tu_b.cpp LABELS link)
endif()
if(NOT SPARSEPOSE_CORE_TESTS_ONE_UNIT)  # else its two files are part of tests_core's unit
  sparsepose_add_test(test_umbrella CORE SOURCES test_two_tu_a.cpp test_umbrella_stub.cpp LABELS link)
  set_target_properties(test_umbrella PROPERTIES EXCLUDE_FROM_ALL ON)
endif()
# Both allocation-counting suites in one program of one unit (alloc_counter.hpp replaces operator new once).
sparsepose_add_test(test_runtime_no_alloc SOURCES test_runtime_no_alloc.cpp test_runtime_tracker_no_alloc.cpp LABELS alloc)
set_target_properties(test_runtime_no_alloc PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)  # even when unity is OFF

if(SPARSEPOSE_TEST_BATCHES GREATER 0)
  get_property(_sp_sources GLOBAL PROPERTY sparsepose_combined_sources)
  add_executable(tests_unit ${_sp_sources})
  target_link_libraries(tests_unit PRIVATE sparsepose_test_main sparsepose_dev doctest::doctest sparsepose_c)
  set_target_properties(tests_unit PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
  add_dependencies(sparsepose_unit_tests tests_unit)
  doctest_discover_tests(tests_unit PROPERTIES LABELS unit
    ENVIRONMENT "SPARSEPOSE_TEST_DATA=${CMAKE_CURRENT_SOURCE_DIR}/data")
endif()

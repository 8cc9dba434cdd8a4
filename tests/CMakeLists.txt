# doctest suites. The doctest main is compiled once into an object library; each suite links it.
find_package(doctest REQUIRED)
include(doctest)

add_library(sparsepose_test_main OBJECT test_main.cpp)
target_link_libraries(sparsepose_test_main PUBLIC sparsepose_dev doctest::doctest)

# sparsepose_add_test(NAME SOURCES... [LABELS label...])
# Labels: "unit" (fast; the sanitizer build runs these), "long" (training runs; Release builds only).
function(sparsepose_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE sparsepose_test_main sparsepose_dev doctest::doctest)
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  doctest_discover_tests(${name} PROPERTIES LABELS "${ARG_LABELS}"
    ENVIRONMENT "SPARSEPOSE_TEST_DATA=${CMAKE_CURRENT_SOURCE_DIR}/data")
endfunction()

sparsepose_add_test(test_core SOURCES test_core.cpp)
sparsepose_add_test(test_gradcheck_table SOURCES test_gradcheck_table.cpp)
sparsepose_add_test(test_two_tu SOURCES test_two_tu_a.cpp test_two_tu_b.cpp)
sparsepose_add_test(test_gemm SOURCES test_gemm.cpp)
sparsepose_add_test(test_io_npy SOURCES test_io_npy.cpp)
sparsepose_add_test(test_io_npz SOURCES test_io_npz.cpp)
sparsepose_add_test(test_data_amass SOURCES test_data_amass.cpp)
sparsepose_add_test(test_io_weights SOURCES test_io_weights.cpp)
sparsepose_add_test(test_body_rotations SOURCES test_body_rotations.cpp)
sparsepose_add_test(test_eval SOURCES test_eval.cpp)
sparsepose_add_test(test_nn SOURCES test_nn.cpp)
sparsepose_add_test(test_body_forward_kinematics SOURCES test_body_forward_kinematics.cpp)
sparsepose_add_test(test_ops SOURCES test_ops.cpp)
sparsepose_add_test(test_body_rot6d_fixtures SOURCES test_body_rot6d_fixtures.cpp)

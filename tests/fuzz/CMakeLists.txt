# libFuzzer targets (README.md here). Configure a separate clang build:
#   CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSPARSEPOSE_BUILD_FUZZERS=ON \
#       -DSPARSEPOSE_BUILD_TESTS=OFF -DSPARSEPOSE_BUILD_TOOLS=OFF -DSPARSEPOSE_BUILD_EXAMPLES=OFF \
#       -DSPARSEPOSE_BUILD_BENCHMARKS=OFF -DSPARSEPOSE_USE_OPENMP=OFF
#   cmake --build build-fuzz --target sparsepose_fuzzers && ctest --test-dir build-fuzz -L fuzz
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "SPARSEPOSE_BUILD_FUZZERS needs clang++ (libFuzzer); configure with CXX=clang++")
endif()

set(SPARSEPOSE_FUZZ_TARGETS
  safetensors npy npz amass bvh device_csv config split dataset tracker_model checkpoint log clip viewer_motion)
# -O1: the usual fuzzing level (fast to build, sanitizers precise enough); -g1: line tables are all a crash
# report needs, and full -g costs about 40 % more compile time.
set(_fuzz_flags -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g1 -O1)

add_custom_target(sparsepose_fuzzers)
foreach(t ${SPARSEPOSE_FUZZ_TARGETS})
  add_executable(fuzz_${t} fuzz_${t}.cpp)
  target_link_libraries(fuzz_${t} PRIVATE sparsepose)
  target_compile_options(fuzz_${t} PRIVATE ${_fuzz_flags})
  target_link_options(fuzz_${t} PRIVATE ${_fuzz_flags})
  add_dependencies(sparsepose_fuzzers fuzz_${t})
  set(_dict "")
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/dict/${t}.dict)
    set(_dict -dict=${CMAKE_CURRENT_SOURCE_DIR}/dict/${t}.dict)
  endif()
  # -runs=0: every corpus input once, deterministic. The allocation bound is part of the contract.
  add_test(NAME fuzz_${t}_corpus
           COMMAND fuzz_${t} -runs=0 -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=60 ${_dict}
                   ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t})
  set_tests_properties(fuzz_${t}_corpus PROPERTIES LABELS fuzz)
endforeach()

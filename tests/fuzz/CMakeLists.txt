# The fuzz targets (README.md here), built one of two ways:
#  - SPARSEPOSE_BUILD_FUZZERS: one libFuzzer program per target (clang++ only), for fuzzing; each gets a
#    ctest (label "fuzz") that replays its committed corpus with -runs=0. Configure a separate build:
#      CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSPARSEPOSE_BUILD_FUZZERS=ON \
#          -DSPARSEPOSE_BUILD_TESTS=OFF -DSPARSEPOSE_BUILD_TOOLS=OFF -DSPARSEPOSE_BUILD_EXAMPLES=OFF \
#          -DSPARSEPOSE_BUILD_BENCHMARKS=OFF -DSPARSEPOSE_USE_OPENMP=OFF
#      cmake --build build-fuzz --target sparsepose_fuzzers && ctest --test-dir build-fuzz -L fuzz
#  - SPARSEPOSE_BUILD_FUZZ_REPLAY (ON in sanitizer builds, and with SPARSEPOSE_BUILD_FUZZERS): every target
#    in one program, sparsepose_fuzz_replay, compiled as one unit with ASan + UBSan, with a ctest per corpus
#    (labels "unit" and "fuzz"). This is how CI replays the corpora, in its clang++ leg (scripts/test.sh),
#    which also builds one libFuzzer program (fuzz_npy) so that build keeps working.
set(SPARSEPOSE_FUZZ_TARGETS
  safetensors npy npz amass bvh device_csv config split dataset tracker_model checkpoint log clip viewer_motion
  pose_stream)

if(SPARSEPOSE_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SPARSEPOSE_BUILD_FUZZERS needs clang++ (libFuzzer); configure with CXX=clang++")
  endif()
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
endif()

if(SPARSEPOSE_BUILD_FUZZ_REPLAY)
  set(_replay_sources fuzz_replay.cpp)
  foreach(t ${SPARSEPOSE_FUZZ_TARGETS})
    list(APPEND _replay_sources fuzz_${t}.cpp)
  endforeach()
  add_executable(sparsepose_fuzz_replay ${_replay_sources})
  target_link_libraries(sparsepose_fuzz_replay PRIVATE sparsepose_dev)
  target_compile_definitions(sparsepose_fuzz_replay PRIVATE SPARSEPOSE_FUZZ_REPLAY)
  if(NOT SPARSEPOSE_SANITIZE)
    # The fuzzers' sanitizers without libFuzzer (a build that is not itself a sanitizer build).
    set(_replay_flags -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g1 -O1)
    target_compile_options(sparsepose_fuzz_replay PRIVATE ${_replay_flags})
    target_link_options(sparsepose_fuzz_replay PRIVATE ${_replay_flags})
  endif()
  # One unit whatever SPARSEPOSE_UNITY_BUILD says: fourteen small files over the same readers.
  set_target_properties(sparsepose_fuzz_replay PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
  if(TARGET sparsepose_unit_tests)
    add_dependencies(sparsepose_unit_tests sparsepose_fuzz_replay)
  endif()
  foreach(t ${SPARSEPOSE_FUZZ_TARGETS})
    add_test(NAME fuzz_${t}_replay
             COMMAND sparsepose_fuzz_replay ${t} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t})
    # The libFuzzer runs' allocation bound (-malloc_limit_mb=2048): a bigger request is a finding.
    set_tests_properties(fuzz_${t}_replay PROPERTIES LABELS "unit;fuzz" TIMEOUT 300
                         ENVIRONMENT "ASAN_OPTIONS=detect_leaks=1:max_allocation_size_mb=2048:allocator_may_return_null=0")
  endforeach()
endif()

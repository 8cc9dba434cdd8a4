# Benchmarks: programs that print tables, never tests (speed lives here). Built when
# SPARSEPOSE_BUILD_BENCHMARKS is ON (the default for the top-level project); run them by hand, e.g.
#   build/bench/bench_gemm
# With SPARSEPOSE_UNITY_BUILD (the default) the seven are one program compiled as one unit,
# sparsepose_bench, and build/bench/bench_NAME is a link to it (bench_registry.hpp); `--target bench_NAME`
# builds it. OFF: seven programs.
set(_sp_benches gemm nn fk optim pipeline train tracker)
if(SPARSEPOSE_UNITY_BUILD)
  set(_sp_bench_sources bench_all.cpp)
  foreach(b ${_sp_benches})
    list(APPEND _sp_bench_sources bench_${b}.cpp)
  endforeach()
  add_executable(sparsepose_bench ${_sp_bench_sources})
  target_link_libraries(sparsepose_bench PRIVATE sparsepose_dev)
  target_compile_definitions(sparsepose_bench PRIVATE SPARSEPOSE_BENCH_ONE_PROGRAM)
  set_target_properties(sparsepose_bench PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
  foreach(b ${_sp_benches})
    add_custom_command(TARGET sparsepose_bench POST_BUILD
                       COMMAND ${CMAKE_COMMAND} -E create_symlink sparsepose_bench bench_${b}
                       WORKING_DIRECTORY $<TARGET_FILE_DIR:sparsepose_bench>)
    add_custom_target(bench_${b})
    add_dependencies(bench_${b} sparsepose_bench)
  endforeach()
else()
  foreach(b ${_sp_benches})
    add_executable(bench_${b} bench_${b}.cpp)
    target_link_libraries(bench_${b} PRIVATE sparsepose_dev)
  endforeach()
endif()

# Not a benchmark: makes the large synthetic dataset of the memory measurements (docs/distributed.md,
# "Memory per rank"): build/bench/make_yaw_copies SRC OUT --frames 4000000
add_executable(make_yaw_copies make_yaw_copies.cpp)
target_link_libraries(make_yaw_copies PRIVATE sparsepose_dev)

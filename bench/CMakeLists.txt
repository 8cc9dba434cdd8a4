# Benchmarks: programs that print tables, never tests (speed lives here). Built when
# SPARSEPOSE_BUILD_BENCHMARKS is ON (the default for the top-level project); run them by hand, e.g.
#   build/bench/bench_gemm
add_executable(bench_gemm bench_gemm.cpp)
target_link_libraries(bench_gemm PRIVATE sparsepose_dev)
add_executable(bench_nn bench_nn.cpp)
target_link_libraries(bench_nn PRIVATE sparsepose_dev)
add_executable(bench_fk bench_fk.cpp)
target_link_libraries(bench_fk PRIVATE sparsepose_dev)
add_executable(bench_optim bench_optim.cpp)
target_link_libraries(bench_optim PRIVATE sparsepose_dev)
add_executable(bench_pipeline bench_pipeline.cpp)
target_link_libraries(bench_pipeline PRIVATE sparsepose_dev)

add_executable(bench_train bench_train.cpp)
target_link_libraries(bench_train PRIVATE sparsepose_dev)

add_executable(bench_tracker bench_tracker.cpp)
target_link_libraries(bench_tracker PRIVATE sparsepose_dev)

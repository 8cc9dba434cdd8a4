#!/usr/bin/env bash
# The test command of README.md (and of CI, through .ci/run). On a fresh Debian machine it installs what
# is missing, then builds and tests five ways:
#   1. g++ Release: every test (unit and long), the tool, the examples and the benchmarks;
#   2. the installed package: `cmake --install` to a staging prefix, then examples/consumer (C++) and
#      examples/c_tracker (plain C, the sparsepose_c shared library) build against find_package(sparsepose) and run;
#   3. clang++ Release: the umbrella header (every header, two translation units) and the core suites;
#   4. g++ with AddressSanitizer + UndefinedBehaviorSanitizer at -O1: every unit-test suite;
#   5. g++ without OpenMP (single-threaded): the same as clang++.
# Ends with one line "N passed, N failed" over all ctest runs. Exit status 0 only if everything passed.
# CI allows 90 minutes on 2 cores and we keep it under 25: compiling is the cost, so each leg builds only
# what it tests (docs/design.md, "Tests and CI"); the time of each leg is printed at its end.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh || exit 1
jobs=$(nproc 2>/dev/null || echo 2)
total_pass=0
total_fail=0
status=0

# leg_done NAME: prints the wall time since the previous leg ended (or the start).
leg_start=$SECONDS
leg_done() {
  echo "=== leg $1: $((SECONDS - leg_start)) s"
  leg_start=$SECONDS
}

# run_ctest DIR [ctest args...]: runs ctest and adds its counts to the totals.
run_ctest() {
  local dir=$1; shift
  local log; log=$(mktemp)
  (cd "$dir" && ctest --output-on-failure -j"$jobs" "$@") 2>&1 | tee "$log"
  local line; line=$(grep -E "tests passed, [0-9]+ tests? failed out of [0-9]+" "$log" | tail -1)
  if [ -z "$line" ]; then
    echo "ctest in $dir printed no summary"; status=1; total_fail=$((total_fail + 1))
  else
    local failed total
    failed=$(echo "$line" | sed -E 's/.* ([0-9]+) tests? failed out of ([0-9]+).*/\1/')
    total=$(echo "$line" | sed -E 's/.* ([0-9]+) tests? failed out of ([0-9]+).*/\2/')
    total_pass=$((total_pass + total - failed)); total_fail=$((total_fail + failed))
    [ "$failed" -eq 0 ] || status=1
  fi
  rm -f "$log"
}

# build NAME TARGETS CMAKE_ARGS...: configures and builds TARGETS ("all", or a space-separated list) in
# build-test/NAME; counts a build failure as a failure.
build() {
  local name=$1 targets=$2; shift 2
  echo "=== build $name ($targets)"
  local target_args=()
  [ "$targets" = all ] || for t in $targets; do target_args+=(--target "$t"); done
  if ! { cmake -S . -B "build-test/$name" -G Ninja "$@" >/dev/null &&
         cmake --build "build-test/$name" -j"$jobs" "${target_args[@]}"; }; then
    echo "build $name FAILED"; status=1; total_fail=$((total_fail + 1)); return 1
  fi
}

if build gcc all -DCMAKE_CXX_COMPILER=g++ -DCMAKE_BUILD_TYPE=Release; then
  echo "=== test gcc (all)"
  run_ctest build-test/gcc
  echo "=== installed package + consumer"
  rm -rf build-test/stage build-test/consumer
  if cmake --install build-test/gcc --prefix "$PWD/build-test/stage" >/dev/null &&
     cmake -S examples/consumer -B build-test/consumer -G Ninja -DCMAKE_PREFIX_PATH="$PWD/build-test/stage" >/dev/null &&
     cmake --build build-test/consumer -j"$jobs" && build-test/consumer/consumer; then
    echo "consumer: OK"; total_pass=$((total_pass + 1))
  else
    echo "consumer: FAILED"; status=1; total_fail=$((total_fail + 1))
  fi
  # The C API from plain C against the installed package (sparsepose::sparsepose_c), on the bundled tiny model.
  rm -rf build-test/c_tracker
  if cmake -S examples/c_tracker -B build-test/c_tracker -G Ninja -DCMAKE_PREFIX_PATH="$PWD/build-test/stage" >/dev/null &&
     cmake --build build-test/c_tracker -j"$jobs" &&
     build-test/c_tracker/c_tracker data/models/tiny_tracker.safetensors 2 | tail -1; then
    echo "c_tracker: OK"; total_pass=$((total_pass + 1))
  else
    echo "c_tracker: FAILED"; status=1; total_fail=$((total_fail + 1))
  fi
fi
leg_done gcc+package
# The other builds compile less, because CI's time is bounded: the sanitizer build every unit-test suite (not
# the tool, whose commands the gcc build tests end to end); the clang++ and no-OpenMP builds the umbrella
# header and the core suites (ctest label "core").
if build clang sparsepose_core_tests -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=Release \
     -DSPARSEPOSE_BUILD_TOOLS=OFF -DSPARSEPOSE_BUILD_BENCHMARKS=OFF -DSPARSEPOSE_BUILD_EXAMPLES=OFF; then
  echo "=== test clang (core)"
  run_ctest build-test/clang -L core
fi
leg_done clang
if build asan sparsepose_unit_tests -DCMAKE_CXX_COMPILER=g++ -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g" \
     -DSPARSEPOSE_SANITIZE=ON -DSPARSEPOSE_BUILD_TOOLS=OFF -DSPARSEPOSE_BUILD_BENCHMARKS=OFF -DSPARSEPOSE_BUILD_EXAMPLES=OFF; then
  echo "=== test asan+ubsan (unit)"
  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 run_ctest build-test/asan -L unit
fi
leg_done asan
if build noomp sparsepose_core_tests -DCMAKE_CXX_COMPILER=g++ -DCMAKE_BUILD_TYPE=Release -DSPARSEPOSE_USE_OPENMP=OFF \
     -DSPARSEPOSE_BUILD_TOOLS=OFF -DSPARSEPOSE_BUILD_BENCHMARKS=OFF -DSPARSEPOSE_BUILD_EXAMPLES=OFF; then
  echo "=== test without OpenMP (core)"
  run_ctest build-test/noomp -L core
fi
leg_done noomp
echo "=== total: ${SECONDS} s"
echo "${total_pass} passed, ${total_fail} failed"
exit $status

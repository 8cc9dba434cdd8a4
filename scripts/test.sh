#!/usr/bin/env bash
# The test command of README.md (and of CI, through .ci/run). On a fresh Debian machine it installs what
# is missing, then builds and tests five ways:
#   1. g++ Release: every test (unit, long, allocation counting), the tool, the examples and the benchmarks;
#   2. the installed package: `cmake --install` to a staging prefix, then examples/consumer (C++) and
#      examples/c_tracker (plain C, the sparsepose_c shared library) build against find_package(sparsepose) and run,
#      and the C# program of examples/csharp (Mono) is checked against the C program's output;
#   3. clang++ Release: the umbrella header (every header in one translation unit), the core suites, and
#      the fuzz targets: all of them in one program with ASan + UBSan that replays every committed corpus
#      once (tests/fuzz/fuzz_replay.cpp), and one as a libFuzzer program (fuzz_npy, its corpus replayed
#      with -runs=0), so the libFuzzer build keeps working;
#   4. g++ with AddressSanitizer + UndefinedBehaviorSanitizer at -O1: every unit test;
#   5. g++ without OpenMP (single-threaded): the umbrella header and the core suites; then the C library and
#      the C examples cross-compiled for Windows x86-64 (MinGW-w64) and ARM64 Linux, the ARM build run under
#      qemu-aarch64 (scripts/cross.sh).
# Ends with one line "N passed, N failed" over all ctest runs. Exit status 0 only if everything passed.
#
# CI allows 90 minutes on 2 cores and we keep it under 25. Compiling is nearly all of the cost, so each leg
# builds only what it tests, the tests are compiled as a few large translation units (docs/design.md,
# "Tests and CI"), and two legs run at a time, the longest first, the next starting when one ends, so
# that one leg's serial stretches (its last big unit, linking, running tests) overlap the other's
# compiling. Each leg's output is printed when it ends, with its wall time.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh || exit 1
jobs=$(nproc 2>/dev/null || echo 2)
out=build-test
mkdir -p "$out"

# Within a leg (a subshell writing $out/NAME.log): passed / failed counts go to $out/NAME.counts.
leg_pass=0
leg_fail=0

# run_ctest DIR [ctest args...]: runs ctest and adds its counts to the leg's.
run_ctest() {
  local dir=$1; shift
  local log; log=$(mktemp)
  (cd "$dir" && ctest --output-on-failure -j"$jobs" "$@") > "$log" 2>&1
  cat "$log"
  local line; line=$(grep -E "tests passed, [0-9]+ tests? failed out of [0-9]+" "$log" | tail -1)
  if [ -z "$line" ]; then
    echo "ctest in $dir printed no summary"; leg_fail=$((leg_fail + 1))
  else
    local failed total
    failed=$(echo "$line" | sed -E 's/.* ([0-9]+) tests? failed out of ([0-9]+).*/\1/')
    total=$(echo "$line" | sed -E 's/.* ([0-9]+) tests? failed out of ([0-9]+).*/\2/')
    leg_pass=$((leg_pass + total - failed)); leg_fail=$((leg_fail + failed))
  fi
  rm -f "$log"
}

# build NAME TARGETS CMAKE_ARGS...: configures and builds TARGETS ("all", or a space-separated list; -k 0: every
# unit that can be built is, so one run shows every compile error) in
# $out/NAME; a build failure counts as a failure.
build() {
  local name=$1 targets=$2; shift 2
  echo "=== build $name ($targets)"
  local target_args=()
  [ "$targets" = all ] || for t in $targets; do target_args+=(--target "$t"); done
  if ! { cmake -S . -B "$out/$name" -G Ninja "$@" >/dev/null &&
         cmake --build "$out/$name" -j"$jobs" "${target_args[@]}" -- -k 0; }; then
    echo "build $name FAILED"; leg_fail=$((leg_fail + 1)); return 1
  fi
}

# check NAME COMMAND...: one pass or fail.
check() {
  local name=$1; shift
  if "$@"; then echo "$name: OK"; leg_pass=$((leg_pass + 1)); else echo "$name: FAILED"; leg_fail=$((leg_fail + 1)); fi
}

consumer() {
  rm -rf "$out/consumer"
  cmake -S examples/consumer -B "$out/consumer" -G Ninja -DCMAKE_PREFIX_PATH="$PWD/$out/stage" >/dev/null &&
    cmake --build "$out/consumer" -j"$jobs" && "$out/consumer/consumer"
}

# The C API from plain C against the installed package (sparsepose::sparsepose_c), on the bundled tiny model.
c_tracker() {
  rm -rf "$out/c_tracker"
  cmake -S examples/c_tracker -B "$out/c_tracker" -G Ninja -DCMAKE_PREFIX_PATH="$PWD/$out/stage" >/dev/null &&
    cmake --build "$out/c_tracker" -j"$jobs" &&
    "$out/c_tracker/c_tracker" data/models/tiny_tracker.safetensors 2 | tail -1
}

# The C# program of examples/csharp (docs/c_api.md's P/Invoke declarations, under Mono) on two recordings,
# each checked number for number against the C program examples/c_tracker/track_csv.c (built by c_tracker
# above) with the same arguments: the bundled OpenXR CSV, and a Unity-frame stream with the VR offsets that
# `sparsepose devices` writes from an AMASS file. The shipped trained model, so the poses are real motion.
csharp() {
  local model=data/models/demo_tracker.safetensors unity="$out/cmu_01_01_unity_vr.csv"
  mcs -nologo -warnaserror -out:"$out/TrackCsv.exe" examples/csharp/SparsePose.cs examples/csharp/TrackCsv.cs &&
    "$out/gcc/tools/sparsepose" devices data/amass_smplh/skel__CMU_01_01.npz --frame unity --offsets vr \
      --out "$unity" --quiet || return 1
  local args
  for args in "tests/data/track/cmu_01_01_openxr.csv openxr none" "$unity unity vr"; do
    # shellcheck disable=SC2086  # args: three words
    "$out/c_tracker/c_track_csv" "$model" $args > "$out/c_track_csv.txt" &&
      LD_LIBRARY_PATH="$PWD/$out/stage/lib" mono "$out/TrackCsv.exe" "$model" $args --expect "$out/c_track_csv.txt" ||
      return 1
  done
}

# The unit suites as one executable of two units (SPARSEPOSE_TEST_BATCHES=2, as in the sanitizer leg): the
# least compiling for the same tests, and the two halves are also the two-unit check of the umbrella header.
# -O2 instead of CMake's -O3: the same tests, 8 % less compile time (measured on tests_io); nothing here
# is timed. The tool as one unit (SPARSEPOSE_TOOL_UNITS=1): the other targets keep both cores busy, and
# one unit fewer saves the library headers' per-unit cost.
leg_gcc() {
  if build gcc all -DCMAKE_CXX_COMPILER=g++ -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O2 -DNDEBUG" \
       -DSPARSEPOSE_TEST_BATCHES=2 -DSPARSEPOSE_TOOL_UNITS=1; then
    echo "=== test gcc (all)"
    # _NOT_BUILT: test_umbrella, not built here (the halves cover it; the clang++ and no-OpenMP builds compile
    # it inside tests_core's unit).
    # This is the one leg whose tool has MPI: its "mpi" tests (mpirun -np 2 and 3, tools/CMakeLists.txt) run here.
    run_ctest "$out/gcc" -E _NOT_BUILT
    echo "=== installed package + consumer"
    rm -rf "$out/stage"
    if cmake --install "$out/gcc" --prefix "$PWD/$out/stage" >/dev/null; then
      check consumer consumer
      check c_tracker c_tracker
      check csharp csharp
    else
      echo "install FAILED"; leg_fail=$((leg_fail + 1))
    fi
  fi
}

# The sanitizer build compiles every unit suite into one executable of two translation units
# (SPARSEPOSE_TEST_BATCHES=2) with line tables only (-g1: enough for the sanitizers' stack traces; full
# -g costs 40 % more compile time). The clang++ leg replays the fuzz corpora (SPARSEPOSE_BUILD_FUZZ_REPLAY=OFF here).
# Without ASan's use-after-scope check (a reference to a stack object whose block has ended, while the
# function still runs): its instrumentation of every scoped temporary is 26 % of this leg's compile time
# (measured on tests_io); heap use-after-free, buffer overflows, leaks and UBSan's checks all stay.
# Without UBSan's null and alignment checks (SPARSEPOSE_SANITIZE_SKIP): together they instrument every
# access through a pointer, 33 % of this leg's compile time (measured on test_model.cpp: 116 s, 78 s
# without them). A null dereference still stops the test with ASan's SEGV report and stack; x86 does not
# fault on a misaligned scalar load, and an aligned vector load at a misaligned address faults the same
# way. The clang++ leg's fuzz replay keeps both checks on every reader of outside data.
# The tool is not built: the g++ leg tests its commands end to end.
leg_asan() {
  if build asan sparsepose_unit_tests -DCMAKE_CXX_COMPILER=g++ -DCMAKE_BUILD_TYPE=Debug \
       -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1 -fno-sanitize-address-use-after-scope" \
       -DSPARSEPOSE_SANITIZE=ON -DSPARSEPOSE_SANITIZE_SKIP=null,alignment \
       -DSPARSEPOSE_TEST_BATCHES=2 -DSPARSEPOSE_BUILD_FUZZ_REPLAY=OFF \
       -DSPARSEPOSE_BUILD_TOOLS=OFF -DSPARSEPOSE_BUILD_BENCHMARKS=OFF \
       -DSPARSEPOSE_BUILD_EXAMPLES=OFF; then
    echo "=== test asan+ubsan (unit)"
    ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 run_ctest "$out/asan" -L unit
  fi
}

# The clang++ and no-OpenMP builds: the umbrella header and tests_core (the target sparsepose_core_tests;
# ctest runs what was built, _NOT_BUILT being the placeholders of the suites these builds leave out), as
# one unit (SPARSEPOSE_CORE_TESTS_ONE_UNIT: the other leg running beside keeps the second core busy, and
# one unit instead of three pays the headers' cost once).
# clang++ also builds the fuzz targets: the corpus-replay program of all of them (ASan + UBSan), and one
# libFuzzer program (the others differ only in the reader they call).
# -O2 and no OpenMP-specific LLVM passes (-openmp-opt-disable): the same code paths, 30 % less compile time
# (measured on tests_io); clang's OpenMP optimizer is its slowest pass on our units.
leg_clang() {
  if build clang "sparsepose_core_tests sparsepose_fuzz_replay fuzz_npy" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=Release \
       -DCMAKE_CXX_FLAGS_RELEASE="-O2 -DNDEBUG" -DCMAKE_CXX_FLAGS="-mllvm -openmp-opt-disable" \
       -DSPARSEPOSE_BUILD_FUZZERS=ON -DSPARSEPOSE_BUILD_FUZZ_REPLAY=ON -DSPARSEPOSE_CORE_TESTS_ONE_UNIT=ON \
       -DSPARSEPOSE_BUILD_TOOLS=OFF -DSPARSEPOSE_BUILD_BENCHMARKS=OFF -DSPARSEPOSE_BUILD_EXAMPLES=OFF; then
    echo "=== test clang (core)"
    run_ctest "$out/clang" -E "_NOT_BUILT|^fuzz_"
    echo "=== fuzz corpora: every target's replayed (ASan + UBSan), fuzz_npy's through libFuzzer"
    run_ctest "$out/clang" -R "^fuzz_.*_replay\$|^fuzz_npy_corpus\$"
  fi
}

leg_noomp() {
  if build noomp sparsepose_core_tests -DCMAKE_CXX_COMPILER=g++ -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O2 -DNDEBUG" \
       -DSPARSEPOSE_USE_OPENMP=OFF -DSPARSEPOSE_CORE_TESTS_ONE_UNIT=ON \
       -DSPARSEPOSE_BUILD_TOOLS=OFF -DSPARSEPOSE_BUILD_BENCHMARKS=OFF -DSPARSEPOSE_BUILD_EXAMPLES=OFF; then
    echo "=== test without OpenMP (core)"
    run_ctest "$out/noomp" -E _NOT_BUILT
  fi
  # The shortest leg also cross-compiles the C library and the C examples (scripts/cross.sh), both at once:
  # each build is one large unit (the C library), so one after the other would leave a core idle at the
  # end of CI.
  bash scripts/cross.sh win64 "$out/cross-win64" > "$out/cross-win64.log" 2>&1 &
  local win64_pid=$!
  bash scripts/cross.sh arm64 "$out/cross-arm64" > "$out/cross-arm64.log" 2>&1 &
  local arm64_pid=$!
  check cross-win64 wait_and_print "$win64_pid" "$out/cross-win64.log"
  check cross-arm64 wait_and_print "$arm64_pid" "$out/cross-arm64.log"
}

# wait_and_print PID LOG: waits for the background command PID, prints its LOG, returns its status.
wait_and_print() {
  wait "$1"
  local status=$?
  cat "$2"
  return "$status"
}

# run_leg NAME: runs leg_NAME in the background, its output to $out/NAME.log, its counts to $out/NAME.counts.
run_leg() {
  local name=$1
  (
    start=$SECONDS
    "leg_$name"
    echo "=== leg $name: $((SECONDS - start)) s, ${leg_pass} passed, ${leg_fail} failed"
    echo "$leg_pass $leg_fail" > "$out/$name.counts"
  ) > "$out/$name.log" 2>&1 &
}

total_pass=0
total_fail=0
# finish_leg NAME: prints the leg's log and adds its counts (a leg that wrote none failed).
finish_leg() {
  local name=$1
  cat "$out/$name.log"
  if [ -f "$out/$name.counts" ]; then
    read -r p f < "$out/$name.counts"
    total_pass=$((total_pass + p)); total_fail=$((total_fail + f))
  else
    echo "leg $name ended without counts"; total_fail=$((total_fail + 1))
  fi
}

rm -f "$out"/*.counts "$out"/*.log
# Two legs at a time, the longest first; the next starts as soon as one ends.
legs=(asan gcc clang noomp)
declare -A leg_of_pid=()
running=0
for name in "${legs[@]}"; do
  if [ "$running" -ge 2 ]; then
    wait -n -p done_pid
    finish_leg "${leg_of_pid[$done_pid]}"
    running=$((running - 1))
  fi
  run_leg "$name"
  leg_of_pid[$!]=$name
  running=$((running + 1))
done
while [ "$running" -gt 0 ]; do
  wait -n -p done_pid
  finish_leg "${leg_of_pid[$done_pid]}"
  running=$((running - 1))
done
echo "=== total: ${SECONDS} s"
echo "${total_pass} passed, ${total_fail} failed"
[ "$total_fail" -eq 0 ]

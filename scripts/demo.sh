#!/usr/bin/env bash
# The main command of README.md: installs what is missing, builds the `sparsepose` tool in Release,
# and runs the demo (extra arguments are passed to `sparsepose demo`, e.g. --quick, --out DIR, --force,
# --rows all, --jobs N).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh
jobs=$(nproc 2>/dev/null || echo 2)
cmake -S . -B build-demo -G Ninja -DCMAKE_BUILD_TYPE=Release -DSPARSEPOSE_BUILD_TESTS=OFF \
      -DSPARSEPOSE_BUILD_EXAMPLES=OFF -DSPARSEPOSE_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build build-demo -j"$jobs" --target sparsepose_tool
exec build-demo/tools/sparsepose demo "$@"

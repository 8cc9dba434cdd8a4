#!/usr/bin/env bash
# Cross-compiles the C library (sparsepose_c) and the C examples for the targets integrators ship to, and
# checks what can be checked on this machine:
#
#   bash scripts/cross.sh win64|arm64 [BUILD_DIR]
#
# win64: Windows x86-64 with Debian's MinGW-w64 (cmake/toolchains/x86_64-w64-mingw32.cmake). Checks that
#   sparsepose_c.dll exports every function the C# declarations of examples/csharp/SparsePose.cs import
#   (docs/c_api.md), that it imports nothing but KERNEL32.dll and msvcrt.dll (the C++ runtime and OpenMP
#   linked in), and that the C examples import it by that name. Nothing is run (no Windows here).
# arm64: 64-bit ARM Linux with Debian's g++-aarch64-linux-gnu (cmake/toolchains/aarch64-linux-gnu.cmake),
#   the portable kernel path. Runs the C example under qemu-aarch64 (Debian's qemu-user), and c_track_csv on
#   the shipped model and the bundled OpenXR recording, whose every number must be within 1e-5 m of the
#   reference output tests/data/track/cmu_01_01_openxr.demo_tracker.txt (written on x86-64 with AVX-512;
#   tests_runtime keeps it true to the model; measured difference on the portable ARM path: 2.85e-7 m).
#
# The compilers come from scripts/deps.sh (run by the README's test command). Exit 0 when every check passed.
set -uo pipefail
cd "$(dirname "$0")/.."
target=${1:-}
case "$target" in
  win64) toolchain=cmake/toolchains/x86_64-w64-mingw32.cmake ;;
  arm64) toolchain=cmake/toolchains/aarch64-linux-gnu.cmake ;;
  *) echo "usage: bash scripts/cross.sh win64|arm64 [BUILD_DIR]" >&2; exit 2 ;;
esac
dir=${2:-build-cross/$target}
jobs=$(nproc 2>/dev/null || echo 2)

echo "=== cross $target: configure and build sparsepose_c, c_tracker, c_track_csv in $dir"
cmake -S . -B "$dir" -G Ninja -DCMAKE_TOOLCHAIN_FILE="$toolchain" -DCMAKE_BUILD_TYPE=Release \
  -DSPARSEPOSE_BUILD_TESTS=OFF -DSPARSEPOSE_BUILD_TOOLS=OFF -DSPARSEPOSE_BUILD_BENCHMARKS=OFF >/dev/null &&
  cmake --build "$dir" -j"$jobs" --target sparsepose_c c_tracker c_track_csv || { echo "cross $target: build FAILED"; exit 1; }

fail=0
bad() { echo "cross $target: $*"; fail=1; }

if [ "$target" = win64 ]; then
  objdump=x86_64-w64-mingw32-objdump
  dll="$dir/sparsepose_c.dll"
  [ -f "$dll" ] || { echo "cross win64: $dll was not built"; exit 1; }
  exports=$("$objdump" -p "$dll" | sed -n 's/^[[:space:]]*\[[[:space:]]*[0-9]*\][[:space:]]\{1,\}\(sp_[a-z_0-9]*\)$/\1/p' | sort)
  imported=$(sed -n 's/.*public static extern [^(]* \(sp_[a-z_0-9]*\)(.*/\1/p' examples/csharp/SparsePose.cs | sort -u)
  [ -n "$imported" ] || bad "no DllImport names found in examples/csharp/SparsePose.cs"
  for f in $imported; do
    grep -qx "$f" <<< "$exports" || bad "sparsepose_c.dll does not export $f (imported by examples/csharp/SparsePose.cs)"
  done
  echo "sparsepose_c.dll exports $(wc -l <<< "$exports") sp_* functions; the C# declarations import $(wc -w <<< "$imported")"
  deps=$("$objdump" -p "$dll" | sed -n 's/^[[:space:]]*DLL Name: //p' | sort | tr '\n' ' ')
  echo "sparsepose_c.dll imports: $deps"
  [ "$deps" = "KERNEL32.dll msvcrt.dll " ] || bad "sparsepose_c.dll should import only KERNEL32.dll and msvcrt.dll"
  for exe in c_tracker c_track_csv; do
    exe_deps=$("$objdump" -p "$dir/examples/c_tracker/$exe.exe")
    grep -q "DLL Name: sparsepose_c.dll" <<< "$exe_deps" || bad "$exe.exe does not import sparsepose_c.dll"
  done
else
  run=(qemu-aarch64 -L /usr/aarch64-linux-gnu)
  kind=$(aarch64-linux-gnu-readelf -h "$dir/examples/c_tracker/c_tracker" 2>&1)
  grep -q "AArch64" <<< "$kind" || bad "c_tracker is not an aarch64 program"
  line=$("${run[@]}" "$dir/examples/c_tracker/c_tracker" data/models/tiny_tracker.safetensors 2 | tail -1)
  echo "c_tracker under qemu-aarch64: $line"
  grep -q ": ok$" <<< "$line" || bad "c_tracker under qemu-aarch64 failed"
  out="$dir/c_track_csv.txt"
  ref=tests/data/track/cmu_01_01_openxr.demo_tracker.txt
  if "${run[@]}" "$dir/examples/c_tracker/c_track_csv" data/models/demo_tracker.safetensors \
       tests/data/track/cmu_01_01_openxr.csv openxr none > "$out"; then
    # Line by line, number by number: the largest difference from the x86-64 reference.
    cmp_line=$(awk -v tol=1e-5 '
      /^#/ { next }
      NR == FNR { ref[++n] = $0; next }
      { ++m; k = split(ref[m], r, " ");
        if (k != NF) { print "line " m ": " NF " numbers, the reference has " k; bad = 1; exit }
        for (i = 1; i <= NF; ++i) { d = $i - r[i]; if (d < 0) d = -d; if (d > worst) worst = d } }
      END { if (bad) exit 1;
            if (m != n) { print m " lines, the reference has " n; exit 1 }
            printf "%d pushes, largest difference from the x86-64 reference %.3g m\n", m, worst;
            exit worst > tol }' "$ref" "$out")
    status=$?
    echo "c_track_csv under qemu-aarch64: $cmp_line"
    [ "$status" -eq 0 ] || bad "c_track_csv under qemu-aarch64 differs from $ref by more than 1e-5 m"
  else
    bad "c_track_csv under qemu-aarch64 failed"
  fi
fi
[ "$fail" -eq 0 ] && echo "cross $target: OK"
exit "$fail"

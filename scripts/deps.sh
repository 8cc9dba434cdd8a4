#!/usr/bin/env bash
# Installs the Debian packages sparsepose needs, only those missing (apt-get, through sudo when not root).
set -euo pipefail
# chromium: the viewer test (tests/viewer_browser_test.sh) runs the page in headless chromium.
# mono-mcs, mono-runtime: the C# program of examples/csharp (the C API through P/Invoke), built and run in CI.
# openmpi-bin, libopenmpi-dev: data-parallel training (mpirun -np N sparsepose train; docs/distributed.md),
#   tested by the g++ leg's "mpi" ctests.
# g++-mingw-w64-x86-64-posix, g++-aarch64-linux-gnu, qemu-user: the cross-compiles of scripts/cross.sh.
pkgs=(g++ clang libomp-dev libclang-rt-14-dev cmake ninja-build libeigen3-dev doctest-dev nlohmann-json3-dev chromium
      mono-mcs mono-runtime openmpi-bin libopenmpi-dev g++-mingw-w64-x86-64-posix g++-aarch64-linux-gnu qemu-user)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "installing: ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi

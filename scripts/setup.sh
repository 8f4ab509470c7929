#!/usr/bin/env bash
# Installs (with apt, only what is missing) every Debian package the build,
# the tests and the benchmarks use, then configures and builds in build/.
# Idempotent: a second run installs nothing and rebuilds only what changed.
#   scripts/setup.sh            # packages + build
#   AUXFT_SKIP_APT=1 scripts/setup.sh   # build only
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  g++ cmake make pkg-config git ca-certificates
  libeigen3-dev libopenblas-dev libceres-dev libgoogle-glog-dev libgflags-dev
  libgtest-dev libgmock-dev
  libopencv-dev libyaml-cpp-dev nlohmann-json3-dev libcli11-dev
  python3 python3-numpy python3-torch libtcmalloc-minimal4
  libopenmpi-dev openmpi-bin
  libcpp-httplib-dev  # issue 16: auxft serve (serve/, cpp-httplib)
  chromium chromium-driver  # issue 16: the browser test (ctest serve.browser, tests/serve/browser_test.py)
  libssl-dev  # sha256 (util/sha256.cpp, OpenSSL libcrypto)
  clang-14 libclang-rt-14-dev libomp-14-dev  # issue 15 fuzzing (fuzz/, scripts/fuzz.sh: libFuzzer, clang's OpenMP)
  strace  # issue 15 item 4: CommitSync.RealSystemCallsAreFsyncRenameFsyncInThatOrder (skipped without it)
)

if [ "${AUXFT_SKIP_APT:-0}" != 1 ]; then
  missing=()
  for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing ${missing[*]}"
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
  else
    echo "setup: all ${#PACKAGES[@]} Debian packages present"
  fi
fi

JOBS=$(nproc)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release ${AUXFT_CMAKE_ARGS:-} > build.cmake.log 2>&1 || {
  cat build.cmake.log; exit 1; }
cmake --build build -j "$JOBS"

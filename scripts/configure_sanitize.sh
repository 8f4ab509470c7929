#!/usr/bin/env bash
# Configures build-san/, the one instrumented build dir (issue 15 items 2 and 3): clang-14,
# ASan + UBSan, libFuzzer coverage hooks, tests on, MPI off. It serves both the sanitizer
# suite (scripts/test_sanitize.sh) and the fuzz targets (scripts/fuzz.sh), so this is the
# only place that says how it is configured (docs/reliability.md, "Sanitizer suite").
#   scripts/configure_sanitize.sh     # prints the build dir's absolute path on stdout
# Idempotent: a build dir already configured with these settings is left as it is (a later
# `cmake --build` re-runs cmake itself when a CMakeLists.txt changed); one configured
# otherwise, or not at all, is (re)configured. SANITIZE_BUILD_DIR overrides the directory.
set -euo pipefail
cd "$(dirname "$0")/.."
build=$(realpath -m "${SANITIZE_BUILD_DIR:-build-san}")

# -O2 -g1: -O1 makes the Eigen kernels several times slower under ASan (the tests take
# longer than the build saves), and line tables (-g1) are all a report needs.
settings=(
  -DCMAKE_CXX_COMPILER=clang++-14
  -DAUXFT_SANITIZE=ON
  -DAUXFT_FUZZ=ON
  -DAUXFT_MPI=OFF
  -DCMAKE_BUILD_TYPE=RelWithDebInfo
  "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O2 -g1 -DNDEBUG"
)

# True when every setting above is already what the cache holds.
configured_as_wanted() {
  local cache=$build/CMakeCache.txt setting name value cached
  [[ -f "$cache" ]] || return 1
  for setting in "${settings[@]}"; do
    name=${setting#-D}; name=${name%%=*}
    value=${setting#*=}
    cached=$(sed -n "s/^$name:[A-Z]*=//p" "$cache")
    [[ "$name" == CMAKE_CXX_COMPILER ]] && cached=$(basename "$cached")
    [[ "$cached" == "$value" ]] || return 1
  done
}

if ! configured_as_wanted; then
  log=$(mktemp /tmp/auxft_configure_sanitize.XXXXXX)
  cmake -S . -B "$build" "${settings[@]}" > "$log" 2>&1 || { cat "$log" >&2; rm -f "$log"; exit 1; }
  rm -f "$log"
fi
echo "$build"

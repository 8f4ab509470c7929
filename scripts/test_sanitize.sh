#!/usr/bin/env bash
# CI stage (issue 15 item 3): the ctest suite under AddressSanitizer + UBSan in build-asan/.
# Configures and builds every test target (no benches), runs ctest there, and fails on any
# failing test or on any sanitizer report, also one from a child process (the CLI tests run
# build-asan/apps/auxft) whose exit status a test may have accepted as an expected failure.
# Usage: scripts/test_sanitize.sh [extra ctest arguments, e.g. -L train]
# docs/reliability.md ("Sanitizer suite") says what runs, how long it takes, and why.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
build=$root/build-asan
jobs=$(nproc)

# -O2 -g1: -O1 makes the Eigen kernels several times slower under ASan (the tests take
# longer than the build saved), and line tables (-g1) are all a report needs.
cmake -S . -B "$build" -DAUXFT_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O2 -g1 -DNDEBUG" > /dev/null
mapfile -t test_targets < <(cmake --build "$build" --target help | sed -n 's/^\.\.\. \(.*_tests\)$/\1/p')
start=$SECONDS
cmake --build "$build" -j "$jobs" --target auxft "${test_targets[@]}"
echo "test_sanitize: build took $(( (SECONDS - start) / 60 )) min"

# Reports go to files (one per process, named after the executable) so that a finding in a
# child process is seen even where its test only checked for a nonzero exit.
logs=$build/sanitizer_logs
rm -rf "$logs" && mkdir -p "$logs"
supp=$root/tests/sanitizer_suppressions
# allocator_may_return_null: a huge allocation throws std::bad_alloc as in the release build
# (the tests of issue 15 item 1 check that it is turned into an error naming the input).
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:allocator_may_return_null=1:log_path=$logs/asan:log_exe_name=1"
export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="suppressions=$supp/ubsan.supp:print_stacktrace=1:halt_on_error=1:log_path=$logs/ubsan:log_exe_name=1"

status=0
start=$SECONDS
(cd "$build" && ctest --output-on-failure -j "$jobs" --timeout 3000 "$@") || status=1
echo "test_sanitize: ctest took $(( (SECONDS - start) / 60 )) min"

shopt -s nullglob
reports=("$logs"/*)
if (( ${#reports[@]} > 0 )); then
  status=1
  echo "test_sanitize: ${#reports[@]} sanitizer report(s):"
  for report in "${reports[@]}"; do
    echo "==== $report"
    cat "$report"
  done
fi
exit $status

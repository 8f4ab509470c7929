#!/usr/bin/env bash
# CI stage (issue 15 item 3): the ctest suite under AddressSanitizer + UBSan in build-san/
# (clang-14, configured by scripts/configure_sanitize.sh, shared with the fuzz targets).
#   scripts/test_sanitize.sh [--all] [extra ctest arguments, e.g. -R Safetensors]
# It builds auxft and the test binaries (no benches, no fuzz targets) and runs the CI subset
# below; --all also runs the suites the subset leaves out (every label but mpi: MPI is off
# there). It fails on any failing test and on any sanitizer report, also one from a child
# process (the CLI tests run build-san/apps/auxft) whose exit status a test may have
# accepted as an expected failure. Reports are kept in build-san/sanitizer_logs/.
# docs/reliability.md ("Sanitizer suite") says what runs, how long it takes, and why.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD

# The CI subset, chosen by measured cost (docs/reliability.md, "Sanitizer suite"): the
# non-kernel labels and the fuzz replays, plus two kernel labels (core: the tensor, GEMM and
# convolution kernels; gradcheck: every op's backward in float64). --all adds nn and train
# (whole networks and training runs: ~10 min more) and apps (the CLI tests, hundreds of
# sanitized `auxft` processes: ~15 min more), and the headless-browser test.
CI_LABELS=(util layout data datasets oracle export personalize serve fuzz core gradcheck)
ALL_EXTRA_LABELS=(nn train apps)
CI_EXCLUDED_LABELS=(browser)
# The test binaries behind each label (layout runs cmake scripts, no binary).
binaries_of() {
  case "$1" in
    apps) echo cli_tests disk_tests kill_tests ;;
    serve) echo serve_tests serve_browser_model ;;
    fuzz) cmake --build "$build" --target help | sed -n 's/^\.\.\. \(fuzz_replay_[a-z_]*\).*/\1/p' ;;
    layout) ;;
    *) echo "$1_tests" ;;
  esac
}
all=0
if [[ "${1:-}" == "--all" ]]; then all=1; shift; fi
build=$(scripts/configure_sanitize.sh)
jobs=$(nproc)

join_by() { local IFS=$1; shift; echo "$*"; }
run_labels=("${CI_LABELS[@]}")
(( all )) && run_labels+=("${ALL_EXTRA_LABELS[@]}")
# Only targets this tree defines (a binary whose sources are not there yet has no target).
known=" $(cmake --build "$build" --target help | sed -n 's/^\.\.\. \([^ ]*\).*/\1/p' | tr '\n' ' ') "
targets=(auxft)
for label in "${run_labels[@]}"; do
  for bin in $(binaries_of "$label"); do
    [[ "$known" == *" $bin "* ]] && targets+=("$bin")
  done
done

start=$SECONDS
cmake --build "$build" -j "$jobs" --target "${targets[@]}"
echo "test_sanitize: build took $(( (SECONDS - start) / 60 )) min"

# Reports go to files (one per process, named after the executable) so that a finding in a
# child process is seen even where its test only checked for a nonzero exit.
logs=$build/sanitizer_logs
rm -rf "$logs" && mkdir -p "$logs"
supp=$root/tests/sanitizer_suppressions
# allocator_may_return_null: a huge allocation throws std::bad_alloc as in the release build
# (the tests of issue 15 item 1 check that it is turned into an error naming the input).
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:allocator_may_return_null=1:log_path=$logs/asan:log_exe_name=1"
# OpenCV's gphoto2 backend (camera autodetect through libgphoto2 + libusb, tried by every
# cv::VideoCapture open) leaks ~22 KB in third-party code, in frames LeakSanitizer cannot
# name (an unloaded module): that backend is switched off here, none of our tests uses a camera.
export OPENCV_VIDEOIO_PRIORITY_GPHOTO2=0
export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="suppressions=$supp/ubsan.supp:print_stacktrace=1:halt_on_error=1:log_path=$logs/ubsan:log_exe_name=1"

ctest_run() {  # ctest in the build dir with the common arguments
  (cd "$build" && ctest --output-on-failure -j "$jobs" --timeout 3000 "$@")
}
status=0
start=$SECONDS
labels="^($(join_by '|' "${run_labels[@]}"))\$"
if (( all )); then
  ctest_run -L "$labels" -LE '^mpi$' "$@" || status=1
else
  ctest_run -L "$labels" -LE "^($(join_by '|' mpi "${CI_EXCLUDED_LABELS[@]}"))\$" "$@" || status=1
fi
echo "test_sanitize: ctest took $(( (SECONDS - start) / 60 )) min"

shopt -s nullglob
reports=("$logs"/*)
if (( ${#reports[@]} > 0 )); then
  status=1
  echo "test_sanitize: ${#reports[@]} sanitizer report(s) (kept in $logs):"
  for report in "${reports[@]}"; do
    echo "==== $report"
    cat "$report"
  done
fi
exit $status

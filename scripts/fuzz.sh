#!/usr/bin/env bash
# Runs the libFuzzer targets of fuzz/ (docs/reliability.md, "Fuzzing").
#   scripts/fuzz.sh [target|all] [seconds]
# Uses build-san/ (clang-14: ASan + UBSan + libFuzzer coverage hooks, the same
# build dir as the sanitizer suite; configured by scripts/configure_sanitize.sh
# when it has no CMakeCache.txt yet), builds only the fuzz_<target> executables
# (under /tmp/auxft-san.lock, shared with whoever else builds there), then runs
# each target for the given seconds (default 60; with CI=true, 20) on a
# writable copy of its seed corpus and regression inputs (under /tmp), one
# target at a time, one job. Prints per target: executions, coverage, corpus
# size before -> after, peak RSS, seconds; then a table of all of them.
# Fails (exit 1) on any finding -- crash, sanitizer report, leak, timeout
# (-timeout=5 per input), out-of-memory (-rss_limit_mb=2048) -- and prints
# the reproducer's path; replay it with build-san/fuzz/fuzz_<target> <file>.
# FUZZ_BUILD_DIR (default build-san) and FUZZ_JOBS (build parallelism, 2)
# may be set; FUZZ_NO_BUILD=1 runs the executables already built (while
# another build holds the lock); FUZZ_KEEP=1 keeps the /tmp corpus copies.
set -euo pipefail

cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD=${FUZZ_BUILD_DIR:-build-san}
ALL=(safetensors checkpoint_meta npy openimages_csv yolo_labels data_yaml
     oracle_manifest oracle_shard_header personalize_store onnx torch_pickle serve_request)

what=${1:-all}
if [[ "${CI:-}" == "true" ]]; then seconds=${2:-20}; else seconds=${2:-60}; fi
if [[ "$what" == "all" ]]; then
  targets=("${ALL[@]}")
elif [[ " ${ALL[*]} " == *" $what "* ]]; then
  targets=("$what")
else
  echo "fuzz.sh: unknown target '$what' (one of: all ${ALL[*]})" >&2
  exit 2
fi
if ! [[ "$seconds" =~ ^[1-9][0-9]*$ ]]; then
  echo "fuzz.sh: seconds must be a positive integer, got '$seconds'" >&2
  exit 2
fi

# The largest input worth trying, per target (bytes): a few KiB reach every
# branch of these formats; larger inputs only slow the search down.
max_len_of() {
  case "$1" in
    oracle_shard_header|oracle_manifest) echo 16384 ;;
    *) echo 4096 ;;
  esac
}

if [[ ! -f "$BUILD/CMakeCache.txt" ]]; then
  # One set of sanitizer + fuzzer flags, kept in one place (scripts/configure_sanitize.sh).
  SANITIZE_BUILD_DIR=$BUILD flock /tmp/auxft-san.lock scripts/configure_sanitize.sh > /dev/null
fi
if ! grep -q '^AUXFT_FUZZ:BOOL=ON' "$BUILD/CMakeCache.txt"; then
  echo "fuzz.sh: $BUILD is not configured with -DAUXFT_FUZZ=ON (no libFuzzer targets there)" >&2
  exit 1
fi
if [[ "${FUZZ_NO_BUILD:-0}" != "1" ]]; then
  build_start=$SECONDS
  flock /tmp/auxft-san.lock cmake --build "$BUILD" -j"${FUZZ_JOBS:-2}" --target "${targets[@]/#/fuzz_}" 2>&1 |
    grep -E "error|Error|No rule" || true
  echo "fuzz.sh: build of ${#targets[@]} fuzz target(s) took $((SECONDS - build_start)) s (lock wait included)"
fi
for t in "${targets[@]}"; do
  [[ -x "$BUILD/fuzz/fuzz_$t" ]] || { echo "fuzz.sh: $BUILD/fuzz/fuzz_$t was not built" >&2; exit 1; }
done

work=$(mktemp -d /tmp/auxft_fuzz_run.XXXXXX)
[[ "${FUZZ_KEEP:-0}" == "1" ]] || trap 'rm -rf "$work"' EXIT
# UBSan reports are findings: stop at the first one (libFuzzer then saves the input).
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
export ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=0
export OMP_NUM_THREADS=1 OMP_WAIT_POLICY=PASSIVE

# "<name>: <number>" from libFuzzer's -print_final_stats block, or "?".
final_stat() { sed -n "s/^stat::$1: *//p" "$2" | tail -1 | grep . || echo "?"; }

failed=()
summary=()
for t in "${targets[@]}"; do
  corpus="$work/corpus/$t"
  artifacts="$work/artifacts/$t"
  mkdir -p "$corpus" "$artifacts" "$work/tmp/$t"
  cp -r fuzz/corpus/"$t"/. "$corpus"/
  [[ -d fuzz/regressions/$t ]] && cp -r fuzz/regressions/"$t"/. "$corpus"/
  seeds=$(ls "$corpus" | wc -l)
  dict=()
  [[ -f fuzz/$t.dict ]] && dict=(-dict="$ROOT/fuzz/$t.dict")
  echo "== fuzz_$t: ${seconds}s, corpus $seeds inputs"
  started=$SECONDS
  set +e
  TMPDIR="$work/tmp/$t" "$BUILD/fuzz/fuzz_$t" -max_total_time="$seconds" -max_len="$(max_len_of "$t")" \
      -timeout=5 -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$artifacts/" "${dict[@]}" \
      "$corpus" > "$work/$t.log" 2>&1
  rc=$?
  set -e
  took=$((SECONDS - started))
  execs=$(final_stat number_of_executed_units "$work/$t.log")
  rss=$(final_stat peak_rss_mb "$work/$t.log")
  cov=$(grep -oE "cov: [0-9]+" "$work/$t.log" | tail -1 | grep -oE "[0-9]+" || echo "?")
  line="$(printf '%-20s %6ss %10s execs  cov %6s  corpus %4s -> %-5s  peak RSS %5s MB' \
    "$t" "$took" "$execs" "$cov" "$seeds" "$(ls "$corpus" | wc -l)" "$rss")"
  echo "   $line"
  summary+=("$line")
  if [[ $rc -ne 0 ]] || [[ -n "$(ls -A "$artifacts")" ]]; then
    keep="/tmp/auxft_fuzz_findings/$t"
    mkdir -p "$keep"
    cp "$artifacts"/* "$keep"/ 2>/dev/null || true
    cp "$work/$t.log" "$keep/fuzz.log"
    grep -E "ERROR|runtime error|SUMMARY|terminate|uncaught" "$work/$t.log" | head -5 || true
    echo "fuzz.sh: FINDING in fuzz_$t (exit $rc); reproducer(s):"
    ls -1 "$keep"/* | grep -v fuzz.log | sed 's/^/  /'
    echo "  log: $keep/fuzz.log"
    failed+=("$t")
  fi
done

echo "== summary (target, seconds, executions, coverage, corpus before -> after, peak RSS)"
printf '   %s\n' "${summary[@]}"
if [[ ${#failed[@]} -gt 0 ]]; then
  echo "fuzz.sh: findings in ${failed[*]}" >&2
  exit 1
fi
echo "fuzz.sh: ${#targets[@]} target(s), ${seconds}s each, no findings"

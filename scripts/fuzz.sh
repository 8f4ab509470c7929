#!/usr/bin/env bash
# Runs the libFuzzer targets of fuzz/ (docs/reliability.md, "Fuzzing").
#   scripts/fuzz.sh [target|all] [seconds]
# Builds build-fuzz/ (clang-14, -fsanitize=fuzzer,address,undefined; only the
# fuzz targets and the libraries they link), then runs each target for the
# given seconds (default 60; with CI=true, 20) on a writable copy of its seed
# corpus and regression inputs (under /tmp), one target at a time, one job.
# Fails (exit 1) on any finding -- crash, sanitizer report, leak, timeout
# (-timeout=5 per input), out-of-memory (-rss_limit_mb=2048) -- and prints
# the reproducer's path; replay it with build-fuzz/fuzz/fuzz_<target> <file>.
# FUZZ_BUILD_DIR (default build-fuzz) and FUZZ_JOBS (build parallelism, 2)
# may be set; FUZZ_KEEP=1 keeps the /tmp corpus copies (new inputs found).
set -euo pipefail

cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD=${FUZZ_BUILD_DIR:-build-fuzz}
ALL=(safetensors checkpoint_meta npy openimages_csv yolo_labels data_yaml
     oracle_manifest oracle_shard_header personalize_store onnx torch_pickle)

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
  cmake -S . -B "$BUILD" -DCMAKE_CXX_COMPILER=clang++-14 -DAUXFT_FUZZ=ON -DAUXFT_BUILD_TESTS=OFF \
        -DAUXFT_NATIVE=ON -DAUXFT_MPI=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo > /dev/null
fi
cmake --build "$BUILD" -j"${FUZZ_JOBS:-2}" --target "${targets[@]/#/fuzz_}" 2>&1 | grep -E "error|Error" || true
for t in "${targets[@]}"; do
  [[ -x "$BUILD/fuzz/fuzz_$t" ]] || { echo "fuzz.sh: $BUILD/fuzz/fuzz_$t was not built" >&2; exit 1; }
done

work=$(mktemp -d /tmp/auxft_fuzz_run.XXXXXX)
[[ "${FUZZ_KEEP:-0}" == "1" ]] || trap 'rm -rf "$work"' EXIT
# UBSan reports are findings: stop at the first one (libFuzzer then saves the input).
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
export ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=0
export OMP_NUM_THREADS=1 OMP_WAIT_POLICY=PASSIVE

failed=()
for t in "${targets[@]}"; do
  corpus="$work/corpus/$t"
  artifacts="$work/artifacts/$t"
  mkdir -p "$corpus" "$artifacts" "$work/tmp/$t"
  cp -r fuzz/corpus/"$t"/. "$corpus"/
  [[ -d fuzz/regressions/$t ]] && cp -r fuzz/regressions/"$t"/. "$corpus"/
  dict=()
  [[ -f fuzz/$t.dict ]] && dict=(-dict="$ROOT/fuzz/$t.dict")
  echo "== fuzz_$t: ${seconds}s, corpus $(ls "$corpus" | wc -l) inputs"
  set +e
  TMPDIR="$work/tmp/$t" "$BUILD/fuzz/fuzz_$t" -max_total_time="$seconds" -max_len="$(max_len_of "$t")" \
      -timeout=5 -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$artifacts/" "${dict[@]}" \
      "$corpus" > "$work/$t.log" 2>&1
  rc=$?
  set -e
  grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb|Done [0-9]+ runs" "$work/$t.log" | tr '\n' ' '
  echo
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

if [[ ${#failed[@]} -gt 0 ]]; then
  echo "fuzz.sh: findings in ${failed[*]}" >&2
  exit 1
fi
echo "fuzz.sh: ${#targets[@]} target(s), ${seconds}s each, no findings"

#!/usr/bin/env bash
# Set up (packages + build), then run every test: the ctest suite in build/, the same
# suite's CI subset under ASan + UBSan in build-san/ (scripts/test_sanitize.sh) and the
# libFuzzer smoke run of every fuzz target (scripts/fuzz.sh, 20 s each under CI=true, 60 s
# otherwise). Prints each stage's summary, then one line per stage; exits non-zero when any
# stage failed. AUXFT_TEST_QUICK=1 runs only the first stage (docs/reliability.md says what
# the other two add: about 25 min on 2 cores).
set -uo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh || exit 1

logs=$(mktemp -d /tmp/auxft_test_sh.XXXXXX)
trap 'rm -rf "$logs"' EXIT
stage_ctest() { (cd build && ctest --output-on-failure -j "$(nproc)" --timeout 1500); }
stage_sanitize() { scripts/test_sanitize.sh; }
stage_fuzz() { scripts/fuzz.sh all; }
# The stage's own one-line result: ctest's "N% tests passed, ..." or fuzz.sh's last line.
result_line() { grep -E "tests passed|^fuzz.sh: " "$logs/$1" | tail -1; }

stages=(ctest)
[[ "${AUXFT_TEST_QUICK:-0}" == 1 ]] || stages+=(sanitize fuzz)
summary=()
status=0
for s in "${stages[@]}"; do
  start=$SECONDS
  if "stage_$s" 2>&1 | tee "$logs/$s"; then result=passed; else result=FAILED; status=1; fi
  summary+=("$(printf '%-9s %s (%d min): %s' "$s" "$result" $(( (SECONDS - start + 30) / 60 )) "$(result_line "$s")")")
done
echo "== test.sh summary"
printf '  %s\n' "${summary[@]}"
exit $status

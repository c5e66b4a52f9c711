#!/usr/bin/env bash
# The server and concurrency tests with the CPU deliberately loaded: one busy process per
# core runs beside them (which run as many at once as there are cores), as on a shared CI
# machine. Runs them RUNS times in a row (default 20)
# and stops at the first failure, showing it. After scripts/build.sh (or scripts/test.sh).
#   bash scripts/test-under-load.sh [RUNS] [CTEST_REGEX]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-20}
regex=${2:-'ServerTest|ServerUpdateTest|VulkanServerTest|HttpTest|tools\.server_|tools\.client_|ThreadsAtOnce|ThreadCount'}
[ -d build/tests ] || { echo "test-under-load.sh: no build/tests: run bash scripts/build.sh first" >&2; exit 1; }
busy=()
for _ in $(seq 1 "$(nproc)"); do
  sh -c 'while :; do :; done' &
  busy+=($!)
done
trap 'kill "${busy[@]}" 2>/dev/null || true' EXIT
echo "test-under-load.sh: ${#busy[@]} busy processes beside the tests matching $regex"
for run in $(seq 1 "$runs"); do
  start=$(date +%s)
  if ! ctest --test-dir build -R "$regex" --output-on-failure --parallel "$(nproc)" --timeout 900 >"build/under-load-$run.log" 2>&1; then
    echo "run $run of $runs: FAILED (log: build/under-load-$run.log)"
    grep -E "Failure|FAILED|tests passed" "build/under-load-$run.log" | head -20
    exit 1
  fi
  echo "run $run of $runs: $(grep -o 'tests passed.*' "build/under-load-$run.log") in $(($(date +%s) - start)) s"
  rm -f "build/under-load-$run.log"
done
echo "test-under-load.sh: $runs runs in a row, all green"

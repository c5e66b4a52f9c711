#!/usr/bin/env bash
# Online adds (POST /v1/images) through jaguar-server binaries taking turns, each on a fresh copy
# of INDEX: the seconds each add took (curl's time_total), a row per binary and round.
# Usage: scripts/bench-online-adds.sh INDEX IMAGE_FOLDER SERVER [SERVER...]
#   e.g. scripts/bench-online-adds.sh all.jgi ../shared/data/refs/imagenet /tmp/old-server build/host/jaguar-server
# Env: ADDS (default 5) images added per run, ROUNDS (default 2), PORT (default 18557).
set -euo pipefail
[ $# -ge 3 ] || { sed -n '2,6s/^# \{0,1\}//p' "$0"; exit 2; }
index=$1 folder=$2
shift 2
adds=${ADDS:-5} rounds=${ROUNDS:-2} port=${PORT:-18557}
mapfile -t images < <(find "$folder" -maxdepth 1 -name '*.jpg' | sort | head -n "$adds")
[ ${#images[@]} -gt 0 ] || { echo "no .jpg images in $folder" >&2; exit 2; }
source "$(dirname "$0")/ready.sh"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
token=0123456789abcdef-bench
echo "| server | round | seconds per add |"
echo "|---|---|---|"
for ((round = 1; round <= rounds; round++)); do
  for server in "$@"; do
    cp "$index" "$work/index.jgi"
    rm -f "$work/index.jgi.adds"
    JAGUAR_ADMIN_TOKEN=$token "$server" --index "$work/index.jgi" --backend cpu --port "$port" 2>"$work/log" &
    pid=$!
    until ready "$port"; do
      kill -0 "$pid" 2>/dev/null || { cat "$work/log" >&2; exit 1; }
      sleep 0.5
    done
    times=()
    for i in "${!images[@]}"; do
      times+=("$(curl -s -o /dev/null -w '%{time_total}' -H "Authorization: Bearer $token" \
        -F image=@"${images[$i]}" -F id="bench-add-$i" "localhost:$port/v1/images")")
    done
    kill "$pid"
    wait "$pid" || true
    echo "| $server | $round | ${times[*]} |"
  done
done

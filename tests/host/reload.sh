#!/usr/bin/env bash
# A server without updates serves an index another process rewrites: after jaguar-index add,
# SIGHUP maps the file again and the new reference is served, without a restart.
# Usage: reload.sh JAGUAR_SERVER JAGUAR_INDEX INDEX NEW_IMAGE
set -euo pipefail
server=$1 tool=$2 index=$3 image=$4
work=$(mktemp -d)
cp "$index" "$work/served.jgi"
source "$(dirname "$0")/../support/start_server.sh"
start_server "$server" "$work/served.jgi"
trap 'kill -TERM "$pid" 2>/dev/null; wait "$pid" 2>/dev/null; rm -rf "$work" "$log"' EXIT
count() {
  exec 3<>"/dev/tcp/127.0.0.1/$port"
  printf 'GET /v1/images HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n' >&3
  grep -o '"id":' <&3 | wc -l
  exec 3>&-
}
before=$(count)
"$tool" add "$work/served.jgi" "$image" --backend cpu --allow-other-extractor
[ "$(count)" -eq "$before" ] || { echo "served the new file before SIGHUP"; exit 1; }
kill -HUP "$pid"
for _ in $(seq 1 200); do grep -q "reloaded" "$log" && break; sleep 0.05; done
grep -q "reloaded" "$log" || { echo "no reload logged:"; cat "$log"; exit 1; }
after=$(count)
echo "references: $before before, $after after SIGHUP"
[ "$after" -eq $((before + 1)) ] || { echo "the added reference is not served"; exit 1; }

#!/usr/bin/env bash
# Servers without updates serve an index another process rewrites, without a restart: after
# jaguar-index add, one started with --watch-index 0 maps the new file on SIGHUP only; one that
# watches (--watch-index 0.2) maps it by itself.
# Usage: reload.sh JAGUAR_SERVER JAGUAR_INDEX INDEX NEW_IMAGE
set -euo pipefail
server=$1 tool=$2 index=$3 image=$4
work=$(mktemp -d)
cp "$index" "$work/served.jgi"
source "$(dirname "$0")/../support/start_server.sh"
start_server "$server" "$work/served.jgi" --watch-index 0
signalled_pid=$pid signalled_port=$port signalled_log=$log
trap 'kill -TERM "$signalled_pid" 2>/dev/null; wait "$signalled_pid" 2>/dev/null; rm -rf "$work" "$signalled_log"' EXIT
start_server "$server" "$work/served.jgi" --watch-index 0.2
trap 'kill -TERM "$signalled_pid" "$pid" 2>/dev/null; wait "$signalled_pid" "$pid" 2>/dev/null
      rm -rf "$work" "$signalled_log" "$log"' EXIT
count() {  # count PORT: the references that server lists
  exec 3<>"/dev/tcp/127.0.0.1/$1"
  printf 'GET /v1/images HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n' >&3
  grep -o '"id":' <&3 | wc -l
  exec 3>&-
}
before=$(count "$signalled_port")
"$tool" add "$work/served.jgi" "$image" --backend cpu --allow-other-extractor

for _ in $(seq 1 200); do grep -q "reloaded" "$log" && break; sleep 0.05; done
grep -q "reloaded" "$log" || { echo "the watching server did not reload:"; cat "$log"; exit 1; }
[ "$(count "$port")" -eq $((before + 1)) ] || { echo "the watching server does not serve the addition"; exit 1; }

[ "$(count "$signalled_port")" -eq "$before" ] || { echo "served the new file before SIGHUP"; exit 1; }
kill -HUP "$signalled_pid"
for _ in $(seq 1 200); do grep -q "reloaded" "$signalled_log" && break; sleep 0.05; done
grep -q "reloaded" "$signalled_log" || { echo "no reload logged:"; cat "$signalled_log"; exit 1; }
after=$(count "$signalled_port")
echo "references: $before before, $after after SIGHUP, $(count "$port") watched"
[ "$after" -eq $((before + 1)) ] || { echo "the added reference is not served"; exit 1; }
# Once: the watch does not map the file again and again.
[ "$(grep -c reloaded "$log")" -eq 1 ] || { echo "the watching server reloaded more than once:"; cat "$log"; exit 1; }

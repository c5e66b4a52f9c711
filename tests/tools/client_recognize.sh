#!/usr/bin/env bash
# jaguar-client recognize against a real jaguar-server: the right cover, a JPEG within the
# budget; and a clear failure (exit 1) when no server answers.
# Usage: client_recognize.sh JAGUAR_SERVER JAGUAR_CLIENT INDEX QUERY_JPEG EXPECTED_ID
set -euo pipefail
server=$1 client=$2 index=$3 query=$4 expected=$5
source "$(dirname "$0")/../support/start_server.sh"
start_server "$server" "$index"
trap 'kill "$pid" 2>/dev/null || true; rm -f "$log"' EXIT
out=$("$client" recognize --server "http://127.0.0.1:$port" "$query" --max-bytes 8000 --timeout 300)
echo "$out"
[[ "$out" == *"$query: $expected ("* ]] || { echo "expected $expected"; exit 1; }
bytes=$(sed -n 's/.*JPEG \([0-9]*\) bytes.*/\1/p' <<<"$out")
[ "$bytes" -le 8000 ] || { echo "JPEG of $bytes bytes over the 8000-byte budget"; exit 1; }
kill -TERM "$pid"
wait "$pid"
if "$client" recognize --server "http://127.0.0.1:$port" "$query" --retries 0 --timeout 1 2>/dev/null; then
  echo "no server, yet exit 0"
  exit 1
fi
echo "client ok"

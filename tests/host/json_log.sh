#!/usr/bin/env bash
# jaguar-server --log-format json: every line of its log is one JSON object with a time, a level
# and an event; a request is logged with its method, path, status and time.
# Usage: json_log.sh JAGUAR_SERVER INDEX QUERY_JPEG
set -euo pipefail
server=$1 index=$2 query=$3
source "$(dirname "$0")/../support/start_server.sh"
start_server "$server" "$index" --log-format json
trap 'rm -f "$log"' EXIT
size=$(stat -c %s "$query")
exec 3<>"/dev/tcp/127.0.0.1/$port"
{ printf 'POST /v1/recognize HTTP/1.1\r\nHost: x\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\nConnection: close\r\n\r\n' "$size"; cat "$query"; } >&3
status=$(head -n 1 <&3)
exec 3>&-
kill -TERM "$pid"
wait "$pid"
cat "$log"
[[ "$status" == "HTTP/1.1 200"* ]] || { echo "the recognition answered $status"; exit 1; }
while IFS= read -r line; do
  [[ "$line" == "{"*'"event":"'*'"level":"'*'"time":"20'*"}" ]] || { echo "not a JSON log line: $line"; exit 1; }
done <"$log"
grep -q '"event":"request".*"method":"POST".*"path":"/v1/recognize".*"status":200' "$log" ||
  { echo "no request line for the recognition"; exit 1; }
grep -q '"event":"listening"' "$log" && grep -q '"event":"stopping"' "$log" ||
  { echo "no listening or stopping line"; exit 1; }
echo "json log: every line an object; the recognition logged"

#!/usr/bin/env bash
# jaguar-server as a user runs it: SIGTERM while a recognition is in flight must let that
# request finish (200 with its answer), stop accepting, and exit 0.
# Usage: graceful_shutdown.sh JAGUAR_SERVER INDEX QUERY_JPEG
set -euo pipefail
server=$1 index=$2 query=$3
source "$(dirname "$0")/../support/start_server.sh"
# A read timeout far beyond the test's pauses: the half-sent request must not time out.
start_server "$server" "$index" --read-timeout 300
trap 'rm -f "$log"' EXIT
# A request by hand over bash's /dev/tcp: headers and half the body, then SIGTERM, then (once
# the server says it is stopping) the rest: the request is surely in flight.
exec 3<>"/dev/tcp/127.0.0.1/$port"
size=$(stat -c %s "$query")
half=$((size / 2))
printf 'POST /v1/recognize HTTP/1.1\r\nHost: x\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\nConnection: close\r\n\r\n' "$size" >&3
head -c "$half" "$query" >&3
kill -TERM "$pid"
# The server logs "stopping" once it has seen the signal (a busy machine may take a while).
for _ in $(seq 1 600); do grep -q "stopping" "$log" && break; sleep 0.05; done
grep -q "stopping" "$log" || { echo "SIGTERM not seen within 30 s:"; cat "$log"; exit 1; }
tail -c +$((half + 1)) "$query" >&3
response=$(cat <&3)
exec 3>&-
status=0
wait "$pid" || status=$?
first_line=${response%%$'\r'*}
echo "$first_line"
[[ "$first_line" == "HTTP/1.1 200 OK" ]] || { echo "in-flight request lost: $response"; exit 1; }
[[ "$response" == *'"match":{'* ]] || { echo "no match in: $response"; exit 1; }
if [ "$status" -ne 0 ]; then echo "exit status $status"; cat "$log"; exit 1; fi
if (exec 4<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then echo "still accepting after exit"; exit 1; fi
echo "graceful shutdown: in-flight request answered, exit 0"

#!/usr/bin/env bash
# deploy/server.toml as jaguar-server reads it: the server starts with it (the test's index,
# port and loopback host on the command line win over the file's) and logs JSON, as the file says.
# Usage: example_config.sh JAGUAR_SERVER INDEX CONFIG
set -euo pipefail
server=$1 index=$2 config=$3
source "$(dirname "$0")/../support/start_server.sh"
start_server "$server" "$index" --config "$config" --host 127.0.0.1
trap 'kill -TERM "$pid" 2>/dev/null; wait "$pid" 2>/dev/null; rm -f "$log"' EXIT
grep -q '"event":"listening"' "$log" || { echo "not the config's JSON log:"; cat "$log"; exit 1; }
echo "example config read: $(head -c 120 "$log")"

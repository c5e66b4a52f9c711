#!/usr/bin/env bash
# jaguar-server's flags from a config file (--config) and from JAGUAR_* variables: the file
# gives --demo-image, the environment --log-format; the command line still wins over both.
# Usage: config_env.sh JAGUAR_SERVER INDEX QUERY_JPEG
set -euo pipefail
server=$1 index=$2 query=$3
config=$(mktemp --suffix=.toml)
printf '# a jaguar-server config\ndemo-image = "%s"\nmax-connections = 64\nlog-level = "error"\n' "$query" >"$config"
export JAGUAR_LOG_FORMAT=json
source "$(dirname "$0")/../support/start_server.sh"
start_server "$server" "$index" --config "$config" --log-level info
trap 'kill -TERM "$pid" 2>/dev/null; wait "$pid" 2>/dev/null; rm -f "$log" "$config"' EXIT
exec 3<>"/dev/tcp/127.0.0.1/$port"
printf 'GET /demo/sample.jpg HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n' >&3
status=$(head -n 1 <&3)
exec 3>&-
echo "$status"
[[ "$status" == "HTTP/1.1 200"* ]] || { echo "demo-image from the config file not served"; exit 1; }
head -n 1 "$log" | grep -q '^{".*"event":"listening"' || { echo "log not JSON from JAGUAR_LOG_FORMAT:"; cat "$log"; exit 1; }
echo "config file and environment taken; the command line's --log-level info won (the listening line is there)"

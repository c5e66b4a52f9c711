#!/usr/bin/env bash
# jaguar-server's flags from a config file (--config) and from JAGUAR_* variables, in the order
# deployments expect: the command line wins, then the environment, then the file. The file
# gives --demo-image; the file says log-format text, JAGUAR_LOG_FORMAT json (json wins); the
# file says log-level error, the command line info (info wins); JAGUAR_CORS_ORIGIN lists two
# origins (comma and space). A key no flag has is refused by name.
# Usage: config_env.sh JAGUAR_SERVER INDEX QUERY_JPEG
set -euo pipefail
server=$1 index=$2 query=$3
config=$(mktemp --suffix=.toml)
printf '# a jaguar-server config\ndemo-image = "%s"\nmax-connections = 64\nlog-level = "error"\nlog-format = "text"\n' \
  "$query" >"$config"
export JAGUAR_LOG_FORMAT=json JAGUAR_CORS_ORIGIN="https://a.example, https://b.example"
source "$(dirname "$0")/../support/start_server.sh"
start_server "$server" "$index" --config "$config" --log-level info
trap 'kill -TERM "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; rm -f "$log" "$config"' EXIT
# One request: the first line of the answer.
status_of() {
  exec 3<>"/dev/tcp/127.0.0.1/$port"
  printf "$1" >&3
  local line=
  IFS= read -r -t 10 line <&3 || true
  exec 3>&-
  echo "${line%$'\r'}"
}
status=$(status_of 'GET /demo/sample.jpg HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n')
echo "$status"
[[ "$status" == "HTTP/1.1 200"* ]] || { echo "demo-image from the config file not served"; exit 1; }
head -n 1 "$log" | grep -q '^{".*"event":"listening"' ||
  { echo "log not JSON: JAGUAR_LOG_FORMAT should win over the file's log-format"; cat "$log"; exit 1; }
for origin in https://a.example https://b.example https://c.example; do
  status=$(status_of "OPTIONS /v1/recognize HTTP/1.1\r\nHost: x\r\nOrigin: $origin\r\nAccess-Control-Request-Method: POST\r\nConnection: close\r\n\r\n")
  echo "preflight from $origin: $status"
  want=204
  [ "$origin" = https://c.example ] && want=403
  [[ "$status" == "HTTP/1.1 $want"* ]] || { echo "JAGUAR_CORS_ORIGIN: $origin should get $want"; exit 1; }
done
echo "config file and environment taken; JAGUAR_LOG_FORMAT won over the file, --log-level info over both"

printf 'bogus-option = 3\n' >"$config"
if out=$("$server" --index "$index" --backend cpu --port 0 --config "$config" 2>&1); then
  echo "a config key no flag has was accepted"
  exit 1
fi
echo "$out"
grep -q "a key no option has: bogus-option" <<<"$out" || { echo "the refusal does not name the key"; exit 1; }

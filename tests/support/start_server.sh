# Sourced by the shell tests: start_server SERVER INDEX [ARGS...] starts jaguar-server (CPU
# backend, ARGS added) on a free port, its stderr in $log, and waits until GET /readyz answers
# 200 (over TLS when ARGS have --tls-cert); sets $pid, $port and $scheme, or fails showing the
# log. The start line and the probe are scripts/ready.sh's, as run.sh reads them.
source "$(dirname "${BASH_SOURCE[0]}")/../../scripts/ready.sh"
start_server() {
  log=$(mktemp)
  "$1" --index "$2" --port 0 --backend cpu "${@:3}" 2>"$log" &
  pid=$!
  if ! listening "$log" "$pid" 600; then
    echo "server did not start:"
    cat "$log"
    return 1
  fi
  scheme=$listen_scheme port=$listen_port
  for _ in $(seq 1 1200); do
    ready "$port" 127.0.0.1 "$scheme" && return 0
    sleep 0.05
  done
  echo "server not ready within 60 s:"
  cat "$log"
  return 1
}

# Sourced by the shell tests: start_server SERVER INDEX [ARGS...] starts jaguar-server (CPU
# backend, ARGS added) on a free port, its stderr in $log, and waits until GET /readyz answers
# 200 (over TLS, with openssl s_client, when ARGS have --tls-cert); sets $pid, $port and $scheme,
# or fails showing the log.
start_server() {
  log=$(mktemp)
  "$1" --index "$2" --port 0 --backend cpu "${@:3}" 2>"$log" &
  pid=$!
  port=
  scheme=
  # Scheme and port from one reading of the line (the server writes it whole): two readings could
  # see the log before and after it arrives, and take an https port for plain http.
  local pattern='listening on (https?)://127\.0\.0\.1:([0-9]+)'
  for _ in $(seq 1 600); do
    if [[ "$(grep -m 1 'listening on' "$log")" =~ $pattern ]]; then
      scheme=${BASH_REMATCH[1]} port=${BASH_REMATCH[2]}
      break
    fi
    sleep 0.05
  done
  if [ -z "$port" ]; then
    echo "server did not start:"
    cat "$log"
    return 1
  fi
  local ready='GET /readyz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n'
  for _ in $(seq 1 1200); do
    if [ "$scheme" = https ]; then
      # shellcheck disable=SC2059
      status=$(printf "$ready" | timeout 10 openssl s_client -quiet -connect "127.0.0.1:$port" 2>/dev/null | head -n 1) || true
      [[ "$status" == "HTTP/1.1 200"* ]] && return 0
    elif { exec 9<>"/dev/tcp/127.0.0.1/$port"; } 2>/dev/null; then
      # shellcheck disable=SC2059
      printf "$ready" >&9
      status=
      IFS= read -r -t 10 status <&9 || true
      exec 9>&-
      [[ "$status" == "HTTP/1.1 200"* ]] && return 0
    fi
    sleep 0.05
  done
  echo "server not ready within 60 s:"
  cat "$log"
  return 1
}

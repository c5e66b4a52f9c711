# Sourced by the scripts that start jaguar-server (run.sh, replicas.sh, bench-online-adds.sh) and
# by the shell tests (tests/support/start_server.sh).
#
# listening LOG PID [TRIES]: waits until the server PID has written its start line ("...
# listening on SCHEME://HOST:PORT", at every log level and in either log format) to LOG, and
# sets listen_scheme, listen_host (an IPv6 address in brackets) and listen_port from one reading
# of it; fails when PID stops first, or after TRIES looks 0.05 s apart (default: no limit).
listening() {
  local pattern='listening on (https?)://([^ ;",]+):([0-9]+)' tries=${3:-0} looked=0
  until [[ "$(grep -m 1 -o 'listening on [^ ;",]*' "$1" 2>/dev/null)" =~ $pattern ]]; do
    kill -0 "$2" 2>/dev/null || return 1
    looked=$((looked + 1))
    if [ "$tries" -gt 0 ] && [ "$looked" -ge "$tries" ]; then return 1; fi
    sleep 0.05
  done
  listen_scheme=${BASH_REMATCH[1]} listen_host=${BASH_REMATCH[2]} listen_port=${BASH_REMATCH[3]}
}

# ready PORT [ADDR] [SCHEME] succeeds when GET /readyz on ADDR:PORT (default 127.0.0.1, http;
# https: over TLS, the certificate not checked, as a probe of a self-signed server) answers 200
# within 10 s (a jaguar-server once its kernels are made, HAProxy once a replica is up).
ready() {
  if [ "${3:-http}" = https ]; then
    [ "$(curl -sk --max-time 10 -o /dev/null -w '%{http_code}' "https://${2:-127.0.0.1}:$1/readyz")" = 200 ]
    return
  fi
  { exec 9<>"/dev/tcp/${2:-127.0.0.1}/$1"; } 2>/dev/null || return 1
  printf 'GET /readyz HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n' >&9
  local status=""
  IFS= read -r -t 10 status <&9 || true
  exec 9>&-
  [[ "$status" == "HTTP/1.1 200"* ]]
}

# Sourced by scripts/run.sh and scripts/replicas.sh: ready PORT [ADDR] [SCHEME] succeeds when
# GET /readyz on ADDR:PORT (default 127.0.0.1, http; https: over TLS, the certificate not
# checked, as a probe of a self-signed server) answers 200 within 10 s (a jaguar-server once its
# kernels are made, HAProxy once a replica is up).
ready() {
  if [ "${3:-http}" = https ]; then
    [ "$(curl -sk --max-time 10 -o /dev/null -w '%{http_code}' "https://${2:-127.0.0.1}:$1/readyz")" = 200 ]
    return
  fi
  { exec 3<>"/dev/tcp/${2:-127.0.0.1}/$1"; } 2>/dev/null || return 1
  printf 'GET /readyz HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n' >&3
  local status=""
  IFS= read -r -t 10 status <&3 || true
  exec 3>&-
  [[ "$status" == "HTTP/1.1 200"* ]]
}

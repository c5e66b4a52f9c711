#!/usr/bin/env bash
# Several jaguar-server replicas of one index behind HAProxy, on this machine: recognitions go
# to whichever replica has the fewest requests in flight; reference updates (POST, PATCH and
# DELETE under /v1/images) go to the one writer, which appends to the index's journal or rewrites
# the file; the others map the change by themselves (--watch-index), without a restart. Every
# replica maps the same file, so the index is in memory once. A replica that is not ready (GET /readyz) gets
# no requests. Ctrl-C (or SIGTERM) stops them all.
#
# Usage: scripts/replicas.sh --index FILE [--replicas N] [--port PORT] [--host ADDR]
#          [--backend vulkan|cpu] [--token-file FILE] [-- MORE SERVER OPTIONS]
# The server is build/host/jaguar-server, or $JAGUAR_SERVER. The script gives each replica
# --index, --host, --port, --backend, --watch-index and (the writer) --token-file; the writer's
# token may also come from JAGUAR_ADMIN_TOKEN, which the other replicas do not see.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
server=${JAGUAR_SERVER:-$root/build/host/jaguar-server}

usage() {
  sed -n '2,14s/^# \{0,1\}//p' "$0"
  echo "Options:"
  echo "  --index FILE        the index every replica serves (jaguar-index build); required"
  echo "  --replicas N        server processes, the first of them the writer (default 2)"
  echo "  --port PORT         the balancer's port (default 8080); the replicas take free ports on loopback"
  echo "  --host ADDR         the balancer's listen address (default 127.0.0.1; 0.0.0.0 for phones on the LAN)"
  echo "  --backend B         vulkan or cpu (default vulkan): each replica's --backend"
  echo "  --token-file FILE   the writer's bearer token (jaguar-server --token-file); without it updates are refused"
}

index="" replicas=2 port=8080 host=127.0.0.1 backend=vulkan token_file=""
extra=()
need() { [ $# -ge 2 ] || { echo "replicas.sh: $1 needs a value (see --help)" >&2; exit 2; }; }
while [ $# -gt 0 ]; do
  case "$1" in
    -h | --help) usage; exit 0 ;;
    --index) need "$@"; index=$2; shift 2 ;;
    --replicas) need "$@"; replicas=$2; shift 2 ;;
    --port) need "$@"; port=$2; shift 2 ;;
    --host) need "$@"; host=$2; shift 2 ;;
    --backend) need "$@"; backend=$2; shift 2 ;;
    --token-file) need "$@"; token_file=$2; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    *) echo "replicas.sh: unknown option $1 (see --help; server options go after --)" >&2; exit 2 ;;
  esac
done
[ -n "$index" ] || { echo "replicas.sh: --index FILE is required (see --help)" >&2; exit 2; }
[ -f "$index" ] || { echo "replicas.sh: no index file $index" >&2; exit 2; }
[[ "$replicas" =~ ^[0-9]+$ ]] && [ "$replicas" -ge 1 ] && [ "$replicas" -le 64 ] ||
  { echo "replicas.sh: --replicas must be 1..64, not $replicas" >&2; exit 2; }
[[ "$port" =~ ^[0-9]+$ ]] && [ "$port" -ge 1 ] && [ "$port" -le 65535 ] ||
  { echo "replicas.sh: --port must be 1..65535, not $port" >&2; exit 2; }
for option in "${extra[@]}"; do
  case "$option" in
    --index | --index=* | --host | --host=* | --port | --port=* | --backend | --backend=* | --watch-index | \
      --watch-index=* | --token-file | --token-file=*)
      echo "replicas.sh: $option is the script's to set (see --help), not a server option after --" >&2
      exit 2
      ;;
  esac
done
# Where this machine reaches the balancer (a balancer on every interface answers on loopback).
probe_host=$([ "$host" = 0.0.0.0 ] && echo 127.0.0.1 || echo "$host")
# HAProxy would share a taken port (SO_REUSEPORT) with whatever listens there.
if { exec 3<>"/dev/tcp/$probe_host/$port"; } 2>/dev/null; then
  exec 3>&-
  echo "replicas.sh: port $port is in use on $probe_host; choose another with --port" >&2
  exit 1
fi
command -v haproxy >/dev/null ||
  { echo "replicas.sh: haproxy is not installed (bash scripts/setup.sh, or apt-get install haproxy)" >&2; exit 1; }
[ -x "$server" ] || { echo "replicas.sh: no $server (bash scripts/build.sh, or set JAGUAR_SERVER)" >&2; exit 1; }

work=$(mktemp -d "${TMPDIR:-/tmp}/jaguar-replicas.XXXXXX")
pids=()
stop() {
  trap - EXIT INT TERM
  [ ${#pids[@]} -eq 0 ] || kill -TERM "${pids[@]}" 2>/dev/null || true
  wait 2>/dev/null || true
  rm -rf "$work"
}
trap stop EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# The replicas, on free loopback ports (each says which in its log's "listening on" line).
ports=()
for ((i = 1; i <= replicas; i++)); do
  args=(--index "$index" --host 127.0.0.1 --port 0 --backend "$backend" --watch-index 1)
  [ "$i" -eq 1 ] && [ -n "$token_file" ] && args+=(--token-file "$token_file")
  if [ "$i" -eq 1 ]; then
    "$server" "${args[@]}" "${extra[@]}" 2>"$work/replica-$i.log" &
  else  # readers: no token, so no writer's lock to contend for
    env -u JAGUAR_ADMIN_TOKEN "$server" "${args[@]}" "${extra[@]}" 2>"$work/replica-$i.log" &
  fi
  pids+=($!)
done
source "$root/scripts/ready.sh"
for ((i = 1; i <= replicas; i++)); do
  if ! listening "$work/replica-$i.log" "${pids[$((i - 1))]}" 1200; then
    echo "replicas.sh: replica $i did not start:" >&2
    cat "$work/replica-$i.log" >&2
    exit 1
  fi
  ports+=("$listen_port")
  echo "replica $i$([ "$i" -eq 1 ] && echo " (writer)"): http://127.0.0.1:${ports[$((i - 1))]}, log $work/replica-$i.log"
done

# Every replica ready before HAProxy starts: its first health checks find them up.
echo "replicas.sh: waiting for $replicas replicas to be ready$([ "$backend" = vulkan ] && echo " (a first Vulkan start compiles kernels: up to a minute)")"
for ((i = 1; i <= replicas; i++)); do
  until ready "${ports[$((i - 1))]}"; do
    kill -0 "${pids[$((i - 1))]}" 2>/dev/null ||
      { echo "replicas.sh: replica $i stopped:" >&2; cat "$work/replica-$i.log" >&2; exit 1; }
    sleep 0.2
  done
done
# HAProxy: /readyz is its health check, so a warming or failed replica is skipped.
{
  cat <<EOF
global
  maxconn 4096
  noreuseport
defaults
  mode http
  timeout connect 5s
  timeout client 60s
  timeout server 300s
  timeout http-request 10s
frontend jaguar
  bind $host:$port
  acl update method POST PATCH DELETE
  acl images path_beg /v1/images
  use_backend writer if update images
  default_backend replicas
backend replicas
  balance leastconn
  option httpchk
  http-check send meth GET uri /readyz ver HTTP/1.1 hdr Host localhost
  http-check expect status 200
EOF
  for ((i = 1; i <= replicas; i++)); do
    echo "  server replica$i 127.0.0.1:${ports[$((i - 1))]} check inter 1s fall 2 rise 1"
  done
  cat <<EOF
backend writer
  option httpchk
  http-check send meth GET uri /readyz ver HTTP/1.1 hdr Host localhost
  http-check expect status 200
  server replica1 127.0.0.1:${ports[0]} check inter 1s fall 2 rise 1
EOF
} >"$work/haproxy.cfg"
haproxy -c -q -f "$work/haproxy.cfg" || { echo "replicas.sh: HAProxy refused its configuration" >&2; exit 1; }
haproxy -db -f "$work/haproxy.cfg" 2>"$work/haproxy.log" &
balancer=$!
pids+=("$balancer")

until ready "$port" "$probe_host"; do
  kill -0 "$balancer" 2>/dev/null ||
    { echo "replicas.sh: HAProxy stopped (is port $port taken?):" >&2; cat "$work/haproxy.log" >&2; exit 1; }
  sleep 0.2
done
echo "Ready: http://$probe_host:$port/ balances $replicas replicas; updates go to replica 1."
# Until a signal, or until a process stops: then the others are stopped too.
wait -n "${pids[@]}" || true
for ((i = 0; i < ${#pids[@]}; i++)); do
  kill -0 "${pids[$i]}" 2>/dev/null && continue
  if [ "${pids[$i]}" = "$balancer" ]; then
    echo "replicas.sh: HAProxy stopped; stopping the replicas. Its log:" >&2
    cat "$work/haproxy.log" >&2
  else
    echo "replicas.sh: replica $((i + 1)) stopped; stopping the others. Its log's end:" >&2
    tail -n 20 "$work/replica-$((i + 1)).log" >&2
  fi
done
exit 1

#!/usr/bin/env bash
# scripts/replicas.sh as a user runs it: two replicas of one index behind HAProxy. Recognitions
# through the balancer reach both replicas; an add through the balancer goes to the writer, and
# the other replica serves the new reference by itself (its file watch); a removal likewise;
# SIGTERM to the script stops every process.
# Usage: replicas.sh REPLICAS_SCRIPT JAGUAR_SERVER INDEX QUERY_JPEG EXPECTED_ID NEW_IMAGE
set -euo pipefail
script=$1 server=$2 index=$3 query=$4 expected=$5 image=$6
work=$(mktemp -d)
cp "$index" "$work/served.jgi"
(umask 077 && head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n' >"$work/token")
token=$(cat "$work/token")
runner=
trap '[ -z "$runner" ] || { kill -TERM "$runner" 2>/dev/null; wait "$runner" 2>/dev/null; }; rm -rf "$work"' EXIT

# A free port for the balancer: a few random tries (the script fails clearly on a taken one).
for attempt in 1 2 3 4 5; do
  port=$((20000 + RANDOM % 30000))
  JAGUAR_SERVER=$server bash "$script" --index "$work/served.jgi" --backend cpu --port "$port" \
    --token-file "$work/token" >"$work/out.log" 2>&1 &
  runner=$!
  for _ in $(seq 1 1200); do
    grep -q "^Ready" "$work/out.log" && break
    kill -0 "$runner" 2>/dev/null || break
    sleep 0.05
  done
  grep -q "^Ready" "$work/out.log" && break
  wait "$runner" || true
  runner=
  grep -Eq "port $port is in use|is port $port taken" "$work/out.log" ||
    { echo "replicas.sh did not get ready:"; cat "$work/out.log"; exit 1; }
done
[ -n "$runner" ] || { echo "no free port in five tries"; exit 1; }
cat "$work/out.log"
mapfile -t replica_ports < <(sed -n 's/^replica [0-9]*.*: http:\/\/127.0.0.1:\([0-9]*\),.*/\1/p' "$work/out.log")
[ "${#replica_ports[@]}" -eq 2 ] || { echo "expected two replicas' ports"; exit 1; }
mapfile -t logs < <(sed -n 's/^replica [0-9]*.*, log \(.*\)$/\1/p' "$work/out.log")
url="http://127.0.0.1:$port"
# A second set on the same port is refused (HAProxy alone would share the port with the first).
if second=$(JAGUAR_SERVER=$server bash "$script" --index "$work/served.jgi" --backend cpu --port "$port" 2>&1); then
  echo "a second replicas.sh on port $port started: $second"
  exit 1
fi
[[ "$second" == *"port $port is in use"* ]] || { echo "no clear refusal of a taken port: $second"; exit 1; }

get() {  # get PORT PATH: the body
  exec 3<>"/dev/tcp/127.0.0.1/$1"
  printf 'GET %s HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n' "$2" >&3
  sed '1,/^\r$/d' <&3
  exec 3>&-
}
recognitions() {  # recognitions PORT: POST /v1/recognize answered 200 by that replica
  get "$1" /metrics | sed -n 's/^jaguar_requests_total{path="\/v1\/recognize",status="200"} \([0-9]*\)$/\1/p'
}
# Recognitions through the balancer, two at a time (least connections spreads them).
for _ in 1 2 3; do
  curl -sS -H 'Content-Type: image/jpeg' --data-binary @"$query" "$url/v1/recognize" >"$work/a.json" &
  other=$!
  b=$(curl -sS -H 'Content-Type: image/jpeg' --data-binary @"$query" "$url/v1/recognize")
  wait "$other"
  for answer in "$(cat "$work/a.json")" "$b"; do
    [[ "$answer" == *"\"match\":{"*"\"id\":\"$expected\""* ]] ||
      { echo "not $expected through the balancer: $answer"; exit 1; }
  done
done
for p in "${replica_ports[@]}"; do
  n=$(recognitions "$p")
  echo "replica on port $p answered ${n:-0} recognitions"
  [ "${n:-0}" -ge 1 ] || { echo "the balancer never reached the replica on port $p"; exit 1; }
done

# An add through the balancer: the writer rewrites the file; the other replica follows it.
added=$(curl -sS -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $token" -F image=@"$image" \
  -F id=replicated-cover "$url/v1/images")
[ "$added" = 201 ] || { echo "the add through the balancer answered $added"; exit 1; }
follows() {  # follows PORT ID STATUS: within 10 s, GET /v1/images/ID on that replica answers STATUS
  for _ in $(seq 1 100); do
    { exec 4<>"/dev/tcp/127.0.0.1/$1"; } || return 1
    printf 'GET /v1/images/%s HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n' "$2" >&4
    local status
    IFS= read -r -t 10 status <&4 || true
    exec 4>&-
    [[ "$status" == "HTTP/1.1 $3"* ]] && return 0
    sleep 0.1
  done
  return 1
}
follows "${replica_ports[1]}" replicated-cover 200 || { echo "the read-only replica never served the add"; exit 1; }
grep -q "reloaded" "${logs[1]}" || { echo "no reload in the read-only replica's log"; exit 1; }
for _ in 1 2 3 4; do
  r=$(curl -sS -H 'Content-Type: image/png' --data-binary @"$image" "$url/v1/recognize")
  [[ "$r" == *"\"match\":{"*"\"id\":\"replicated-cover\""* ]] || { echo "the added cover is not recognised: $r"; exit 1; }
done
removed=$(curl -sS -o /dev/null -w '%{http_code}' -X DELETE -H "Authorization: Bearer $token" \
  "$url/v1/images/replicated-cover")
[ "$removed" = 200 ] || { echo "the removal through the balancer answered $removed"; exit 1; }
follows "${replica_ports[1]}" replicated-cover 404 || { echo "the read-only replica still serves the removed cover"; exit 1; }

# SIGTERM stops the balancer and both replicas.
kill -TERM "$runner"
wait "$runner" || true
runner=
for p in "$port" "${replica_ports[@]}"; do
  if { exec 5<>"/dev/tcp/127.0.0.1/$p"; } 2>/dev/null; then
    echo "port $p still answers after the script stopped"
    exit 1
  fi
done
echo "replicas ok: both served, the add and the removal followed by the read-only replica, all stopped"

#!/usr/bin/env bash
# HTTPS as a user sets it up: a self-signed certificate made with openssl (as the README says),
# jaguar-server --tls-cert/--tls-key, jaguar-client --ca-cert recognising the query; a client
# that does not trust the certificate fails with a clear message; after the pair is replaced
# (a renewal) SIGHUP makes the server use the new one without a restart.
# Usage: tls.sh JAGUAR_SERVER JAGUAR_CLIENT INDEX QUERY_JPEG EXPECTED_ID
set -euo pipefail
server=$1 client=$2 index=$3 query=$4 expected=$5
work=$(mktemp -d)
certificate() {  # certificate CERT KEY: a self-signed pair for 127.0.0.1 and localhost
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 2 -subj /CN=localhost \
    -addext "subjectAltName=IP:127.0.0.1,DNS:localhost" -keyout "$2" -out "$1" 2>/dev/null
}
certificate "$work/cert.pem" "$work/key.pem"
source "$(dirname "$0")/../support/start_server.sh"
start_server "$server" "$index" --tls-cert "$work/cert.pem" --tls-key "$work/key.pem"
trap 'kill "$pid" 2>/dev/null || true; rm -rf "$work" "$log"' EXIT
[ "$scheme" = https ] || { echo "the server did not say https:"; cat "$log"; exit 1; }

out=$("$client" recognize --server "https://127.0.0.1:$port" --ca-cert "$work/cert.pem" "$query" --timeout 300)
echo "$out"
[[ "$out" == *"$query: $expected ("* ]] || { echo "expected $expected over HTTPS"; exit 1; }

if err=$("$client" recognize --server "https://127.0.0.1:$port" "$query" --retries 0 --timeout 10 2>&1); then
  echo "a client that does not trust the certificate got an answer: $err"
  exit 1
fi
echo "$err"
[[ "$err" == *"certificate is not trusted; for a self-signed one give --ca-cert"* ]] || { echo "no clear verification failure"; exit 1; }
if "$client" recognize --server "http://127.0.0.1:$port" "$query" --retries 0 --timeout 10 2>/dev/null; then
  echo "plain HTTP to the HTTPS port got an answer"
  exit 1
fi

# Renewal: a new pair over the old files, SIGHUP, and new connections get it.
certificate "$work/renewed.pem" "$work/renewed-key.pem"
cp "$work/renewed.pem" "$work/cert.pem"
cp "$work/renewed-key.pem" "$work/key.pem"
kill -HUP "$pid"
for _ in $(seq 1 200); do grep -q "read the TLS certificate" "$log" && break; sleep 0.05; done
grep -q "read the TLS certificate" "$log" || { echo "no certificate reload logged:"; cat "$log"; exit 1; }
out=$("$client" recognize --server "https://127.0.0.1:$port" --ca-cert "$work/renewed.pem" "$query" --timeout 300)
[[ "$out" == *"$query: $expected ("* ]] || { echo "expected $expected with the renewed certificate: $out"; exit 1; }
echo "https ok: served, refused untrusted and plain clients, renewed on SIGHUP"

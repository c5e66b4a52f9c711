#!/usr/bin/env bash
# One command from a fresh Debian 12 machine to the main program: installs the packages,
# builds, makes a small synthetic index (20 generated covers) and a photo-like query of one,
# starts jaguar-server on it and waits until it is ready (its kernels made: GET /readyz).
# Extra arguments go to the server (try --help, --port).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
demo=build/demo
# Missing, damaged, or written by an older jaguar-index (another format version): make it again.
if ! ./build/index_builder/jaguar-index verify "$demo/demo.jgi" >/dev/null 2>&1; then
  ./build/tools/jaguar-demo-data --out "$demo"
  ./build/index_builder/jaguar-index build --images "$demo/covers" --out "$demo/demo.jgi"
fi
# Readable but older (no signatures for the votes), or with references added online: brought up
# to date in place (a no-op otherwise).
./build/index_builder/jaguar-index compact "$demo/demo.jgi" >/dev/null
# The bearer token for adding, changing and removing references (POST, PATCH, DELETE /v1/images).
token="$demo/admin-token"
if [ ! -s "$token" ]; then
  (umask 077 && head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n' >"$token")
fi
for arg in "$@"; do
  case "$arg" in -h | --help | --version) exec ./build/host/jaguar-server "$@" ;; esac
done
# --allow-other-extractor: the demo index serves either backend (--backend cpu or vulkan), the
# two SIFTs' descriptors being interchangeable. The server's log goes to the terminal and to a
# file, whose "listening on" line says where it listens, whichever of the command line, the
# environment or a --config file set it.
log=$(mktemp)
./build/host/jaguar-server --index "$demo/demo.jgi" --token-file "$token" --demo-image "$demo/query.jpg" \
  --allow-other-extractor "$@" 2> >(tee "$log" >&2) &
server=$!
trap 'rm -f "$log"' EXIT
trap 'kill -TERM "$server" 2>/dev/null; wait "$server"; exit' INT TERM
source scripts/ready.sh
listening "$log" "$server" || { wait "$server"; exit $?; }
scheme=$listen_scheme host=$listen_host port=$listen_port
# A server on every interface answers on loopback too; the phone uses the LAN address. An IPv6
# address is bracketed in the URL, not for the probe.
probe=${host#[} url_host=$host
probe=${probe%]}
if [ "$host" = 0.0.0.0 ] || [ "$host" = "[::]" ]; then
  probe=127.0.0.1
  [ "$host" = "[::]" ] && probe=::1
  url_host=$(hostname -I 2>/dev/null | awk '{print $1}')
  url_host=${url_host:-127.0.0.1}
fi
url="$scheme://$url_host:$port"
curl_tls=
[ "$scheme" = https ] && curl_tls="-k "  # a self-signed certificate: see the README
# Ready: GET /readyz answers 200 once every kernel is made (the first start compiles them, a
# later one reads them from the pipeline cache).
echo "run.sh: waiting for the server to be ready (the first start compiles its kernels: up to a minute on a CPU)"
until ready "$port" "$probe" "$scheme"; do
  kill -0 "$server" 2>/dev/null || { wait "$server"; exit $?; }
  sleep 0.5
done
echo
echo "Ready. Open $url/ in a browser: the demo page recognises a photo you choose"
echo "or the sample frame. In another terminal, recognise the sample query ($demo/query.jpg shows cover-07):"
echo "  curl ${curl_tls}-H 'Content-Type: image/jpeg' --data-binary @$demo/query.jpg $url/v1/recognize"
echo "Add a reference (token in $token), then remove it:"
echo "  curl ${curl_tls}-H \"Authorization: Bearer \$(cat $token)\" -F image=@$demo/new-cover.png -F id=my-cover \\"
echo "       -F name='My cover' -F 'metadata={\"price\": 3}' $url/v1/images"
echo "  curl ${curl_tls}-X DELETE -H \"Authorization: Bearer \$(cat $token)\" $url/v1/images/my-cover"
echo "From a phone's camera: open the page there and photograph $demo/covers/cover-07.png shown on a"
echo "screen (any of the 20 covers in $demo/covers), or add a cover of your own as above."
echo
wait "$server"

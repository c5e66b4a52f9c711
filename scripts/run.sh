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
# Missing, or written by an older jaguar-index (another format version): make it again.
if ! ./build/index_builder/jaguar-index info "$demo/demo.jgi" >/dev/null 2>&1; then
  ./build/tools/jaguar-demo-data --out "$demo"
  ./build/index_builder/jaguar-index build --images "$demo/covers" --out "$demo/demo.jgi"
fi
# The bearer token for adding, changing and removing references (POST, PATCH, DELETE /v1/images).
token="$demo/admin-token"
if [ ! -s "$token" ]; then
  (umask 077 && head -c 16 /dev/urandom | od -An -tx1 | tr -d ' \n' >"$token")
fi
for arg in "$@"; do
  case "$arg" in -h | --help | --version) exec ./build/host/jaguar-server "$@" ;; esac
done
port=8080
args=("$@")
for ((i = 0; i < ${#args[@]}; i++)); do
  case "${args[$i]}" in
    --port) [ $((i + 1)) -lt ${#args[@]} ] && port="${args[$((i + 1))]}" ;;
    --port=*) port="${args[$i]#--port=}" ;;
  esac
done

# --allow-other-extractor: the demo index serves either backend (--backend cpu or vulkan), the
# two SIFTs' descriptors being interchangeable.
./build/host/jaguar-server --index "$demo/demo.jgi" --token-file "$token" --demo-image "$demo/query.jpg" \
  --allow-other-extractor "$@" &
server=$!
trap 'kill -TERM "$server" 2>/dev/null; wait "$server"; exit' INT TERM
# Ready: GET /readyz answers 200 once every kernel is made (the first start compiles them, a
# later one reads them from the pipeline cache).
source scripts/ready.sh
echo "run.sh: waiting for the server to be ready (the first start compiles its kernels: up to a minute on a CPU)"
until ready "$port"; do
  kill -0 "$server" 2>/dev/null || { wait "$server"; exit $?; }
  sleep 0.5
done
echo
echo "Ready. Open http://127.0.0.1:$port/ in a browser: the demo page recognises a photo you choose"
echo "or the sample frame. In another terminal, recognise the sample query ($demo/query.jpg shows cover-07):"
echo "  curl -H 'Content-Type: image/jpeg' --data-binary @$demo/query.jpg http://127.0.0.1:$port/v1/recognize"
echo "Add a reference (token in $token), then remove it:"
echo "  curl -H \"Authorization: Bearer \$(cat $token)\" -F image=@$demo/new-cover.png -F id=my-cover \\"
echo "       -F name='My cover' -F 'metadata={\"price\": 3}' http://127.0.0.1:$port/v1/images"
echo "  curl -X DELETE -H \"Authorization: Bearer \$(cat $token)\" http://127.0.0.1:$port/v1/images/my-cover"
echo
wait "$server"

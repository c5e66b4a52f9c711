#!/usr/bin/env bash
# One command from a fresh Debian 12 machine to the main program: installs the packages,
# builds, makes a small synthetic index (20 generated covers) and a photo-like query of one,
# and starts jaguar-server on it. Extra arguments go to the server (try --help, --port).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
demo=build/demo
if [ ! -f "$demo/demo.jgi" ]; then
  ./build/tools/jaguar-demo-data --out "$demo"
  ./build/index_builder/jaguar-index build --images "$demo/covers" --out "$demo/demo.jgi"
fi
port=8080
args=("$@")
for ((i = 0; i < ${#args[@]}; i++)); do
  [ "${args[$i]}" = "--port" ] && [ $((i + 1)) -lt ${#args[@]} ] && port="${args[$((i + 1))]}"
done
echo
echo "In another terminal, recognise the sample query ($demo/query.jpg shows cover-07):"
echo "  curl -H 'Content-Type: image/jpeg' --data-binary @$demo/query.jpg http://127.0.0.1:$port/v1/recognize"
echo
exec ./build/host/jaguar-server --index "$demo/demo.jgi" "$@"

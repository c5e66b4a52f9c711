#!/usr/bin/env bash
# `cmake --install` of this build into a temporary prefix: the programs (kernels and the demo
# page are inside them), the systemd unit and the example config; the installed server runs.
# Usage: install.sh BUILD_DIR
set -euo pipefail
build=$1
prefix=$(mktemp -d)
trap 'rm -rf "$prefix"' EXIT
cmake --install "$build" --prefix "$prefix" >/dev/null
for f in bin/jaguar-server bin/jaguar-index bin/jaguar-client lib/systemd/system/jaguar-server.service \
  share/jaguar/server.toml; do
  [ -e "$prefix/$f" ] || { echo "not installed: $f"; exit 1; }
done
"$prefix/bin/jaguar-server" --version
"$prefix/bin/jaguar-index" --version
echo "installed into $prefix: $(find "$prefix" -type f | wc -l) files"

#!/usr/bin/env bash
# Configures and builds Jaguar into build/ (Release). Warnings are errors when CI is set.
set -euo pipefail
cd "$(dirname "$0")/.."
werror=OFF
[ -n "${CI:-}" ] && werror=ON
generator=()
command -v ninja >/dev/null 2>&1 && generator=(-G Ninja)
if [ ! -f build/CMakeCache.txt ]; then
  cmake -S . -B build "${generator[@]}" -DCMAKE_BUILD_TYPE=Release -DJAGUAR_WERROR="$werror"
else
  cmake -S . -B build -DJAGUAR_WERROR="$werror" >/dev/null
fi
cmake --build build --parallel "$(nproc)"

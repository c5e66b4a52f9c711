#!/usr/bin/env bash
# One command from a fresh Debian 12 machine to a tested build: installs the packages,
# builds, and runs every test suite (on lavapipe when there is no GPU; validation on).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
./build/tools/jaguar-info --list-devices
(cd build && ctest --output-on-failure --parallel "$(nproc)" --timeout 600)
# The request path under libFuzzer with sanitizers, bounded (a longer run: docs/performance.md).
bash scripts/fuzz.sh 60

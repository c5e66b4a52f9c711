#!/usr/bin/env bash
# One command from a fresh Debian 12 machine to the main program: installs the packages,
# builds, and runs it. Extra arguments go to the program (try --help).
# Until the server lands (issue 6) the main program is jaguar-demo, which runs the first
# pipeline stage on a generated camera frame on the Vulkan device and on the CPU.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
exec ./build/tools/jaguar-demo "$@"

#!/usr/bin/env bash
# Installs every Debian package that Jaguar's build, tests and tools need.
# This file is the one place the dependency list lives. Non-interactive; run as root
# (or with sudo available). Safe to run again: apt-get skips what is installed.
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build pkg-config git
  # Vulkan: loader + headers, lavapipe (Mesa's CPU driver), validation layers, vulkaninfo
  libvulkan-dev mesa-vulkan-drivers vulkan-validationlayers vulkan-tools
  # shader compiler and SPIR-V validator (build time)
  glslang-tools spirv-tools
  # SPIR-V reflection: each kernel's description checked against its shader
  libspirv-cross-c-shared-dev
  # CPU pipeline (oracle and "cloud CPU" baseline): only the OpenCV modules used, not
  # libopencv-dev, which pulls every module (docs/performance.md, "Install size")
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev libopencv-features2d-dev
  libopencv-calib3d-dev libeigen3-dev libflann-dev
  # jaguar-synth: TrueType titles on generated covers (FreeType) and the fonts
  libfreetype-dev fonts-dejavu-core fonts-dejavu-extra
  # command-line parsing for every program (--help, typed options, clear errors)
  libcli11-dev
  # the server's HTTP/1.1 (Boost.Beast on Asio), the clients' (cpp-httplib), and JSON
  libboost-dev libcpp-httplib-dev nlohmann-json3-dev
  # HTTPS (--tls-cert) for the server and the clients; openssl makes the tests' certificates
  libssl-dev openssl
  # tests (VLFeat: the reference our GMM and Fisher vectors are compared with; clang's
  # libFuzzer and sanitizers for the request path's fuzz target, scripts/fuzz.sh)
  libgtest-dev googletest libvlfeat-dev clang libclang-rt-dev
  # the demo page's test in a real headless browser
  chromium
  # replicas behind a load balancer (scripts/replicas.sh), and its test's HTTP requests
  haproxy curl
)

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
    echo "setup.sh: needs root (or sudo) to install packages" >&2; exit 1
  fi
fi

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup.sh: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

echo "setup.sh: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"

#!/usr/bin/env bash
# Installs everything blobtex needs to build, test and benchmark, from Debian packages.
# Safe to run twice: apt-get only installs what is missing.
set -euo pipefail
PACKAGES=(build-essential cmake pkg-config git
  libeigen3-dev nlohmann-json3-dev libcli11-dev libstb-dev zlib1g-dev libtbb-dev libtinygltf-dev
  libgtest-dev libgmock-dev libbenchmark-dev ffmpeg)
bash "$(dirname "$0")/apt-install.sh" setup "${PACKAGES[@]}"

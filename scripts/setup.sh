#!/usr/bin/env bash
# Installs everything blobtex needs to build, test and benchmark, from Debian packages.
# Safe to run twice: apt-get only installs what is missing.
set -euo pipefail
PACKAGES=(build-essential cmake pkg-config git
  libeigen3-dev nlohmann-json3-dev libcli11-dev libstb-dev libtbb-dev libtinygltf-dev
  libgtest-dev libgmock-dev libbenchmark-dev ffmpeg)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  echo "setup: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup: all packages present"
fi

#!/usr/bin/env bash
# Installs what bench/compare_vtk.py needs (numpy and VTK 9 for Python), from Debian packages.
# Only the comparison script uses them: the library, the CLI and the tests do not.
# Safe to run twice: apt-get only installs what is missing.
set -euo pipefail
PACKAGES=(python3 python3-numpy python3-vtk9)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  echo "setup-bench: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup-bench: all packages present"
fi

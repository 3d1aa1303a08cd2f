#!/usr/bin/env bash
# Installs the named Debian packages that are not installed yet (apt-get update first, only
# when something is missing). Usage: scripts/apt-install.sh TAG PACKAGE...
# TAG prefixes the messages (the calling script's name). Safe to run twice.
set -euo pipefail
tag=$1; shift
missing=()
for p in "$@"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  echo "$tag: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "$tag: all packages present"
fi

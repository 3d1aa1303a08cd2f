#!/usr/bin/env bash
# Renders .glb files with a third-party viewer, three.js (GLTFLoader) in headless Chromium,
# to OUT_DIR/<name>.png (640x480, framed from the front, Y up). Our tests read .glb back with
# our own conventions; this shows what another viewer makes of texture v, up axis, winding,
# samplers and mipmaps. Not part of the test suite: installs Debian's chromium (and nodejs/npm
# when node is missing), and three and playwright-core from npm into BUILD/tools/view-glb.
# The page and render driver are scripts/view-glb/{page.html,render.mjs}.
#
#   scripts/view-glb.sh [BUILD] OUT_DIR FILE.glb...     (default BUILD: build)
#   VIEW_GLB_TIMES=0,1.5 scripts/view-glb.sh ...        an animated .glb played to those seconds
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=$root/build
# BUILD is optional: it is there when the first argument is a directory followed by OUT_DIR and
# at least one file (OUT_DIR itself may not exist yet).
if [ $# -ge 3 ] && [ -d "$1" ] && [[ "$3" == *.glb ]] && [[ "$2" != *.glb ]]; then build=$1; shift; fi
[ $# -ge 2 ] || { echo "usage: view-glb.sh [BUILD] OUT_DIR FILE.glb..." >&2; exit 2; }
out=$1; shift
pkgs=(chromium)
command -v node >/dev/null && command -v npm >/dev/null || pkgs+=(nodejs npm)
bash "$root/scripts/apt-install.sh" view-glb "${pkgs[@]}"
mkdir -p "$build/tools/view-glb"
tools=$(cd "$build/tools/view-glb" && pwd)
if [ ! -d "$tools/node_modules/three" ] || [ ! -d "$tools/node_modules/playwright-core" ]; then
  # playwright-core brings no browser of its own (none could be downloaded): Debian's is used.
  (cd "$tools" && { [ -f package.json ] || echo '{"private": true}' > package.json; } &&
   npm install --silent --no-audit --no-fund three playwright-core >/dev/null)
fi
files=()
for f in "$@"; do files+=("$(cd "$(dirname "$f")" && pwd)/$(basename "$f")"); done
node "$root/scripts/view-glb/render.mjs" "$tools" "$out" "${files[@]}"

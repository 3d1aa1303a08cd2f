#!/usr/bin/env bash
# Imports .obj, .ply and .glb files with Blender's own importers (Debian's blender, installed
# here when missing) and renders each with Cycles to OUT_DIR/<name>.png: what a Blender user gets
# from our files, axes, uvs, materials, texture images and flipbook animation included. It prints
# what each import brought (meshes, uv layers, images; for an animated .glb, which frame's mesh
# shows at each time). Not part of the test suite. A PLY's texture comes from its TextureFile
# comment (Blender's importer reads the uvs only). The driver is scripts/view-blender/import.py.
#
#   scripts/view-blender.sh OUT_DIR FILE...
#   VIEW_BLENDER_TIMES=0,0.5,1.9 scripts/view-blender.sh OUT_DIR FLIPBOOK.glb   (seconds)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
[ $# -ge 2 ] || { echo "usage: view-blender.sh OUT_DIR FILE..." >&2; exit 2; }
out=$(mkdir -p "$1" && cd "$1" && pwd); shift
bash "$root/scripts/apt-install.sh" view-blender blender
files=()
for f in "$@"; do files+=("$(cd "$(dirname "$f")" && pwd)/$(basename "$f")"); done
times=()
[ -n "${VIEW_BLENDER_TIMES:-}" ] && times=(--times "$VIEW_BLENDER_TIMES")
# Blender's OBJ importer looks for a relative image name in the working directory first: run it
# from an empty one, so that only the file's own folder can answer.
cd "$(mktemp -d)"
blender -b --factory-startup -noaudio --python "$root/scripts/view-blender/import.py" -- \
  "$out" "${times[@]}" "${files[@]}" 2>&1 | grep -E '^(FILE|  )|Error|rror:' || true
ls "$out"/*.png >/dev/null 2>&1 || { echo "view-blender: nothing rendered" >&2; exit 1; }

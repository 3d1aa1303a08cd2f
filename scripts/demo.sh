#!/usr/bin/env bash
# Sets up, builds and runs the main job on the bundled default scene: renders scenes/demo.json
# to out/demo.png, and exports its textured mesh to out/demo.obj (+ .mtl, .png).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
mkdir -p out
build/blobtex render scenes/demo.json -o out/demo.png
build/blobtex export scenes/demo.json -o out/demo.obj
build/blobtex stats scenes/demo.json

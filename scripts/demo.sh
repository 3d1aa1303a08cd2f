#!/usr/bin/env bash
# Sets up, builds and runs the main job on the bundled default scene.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
mkdir -p out
build/blobtex export scenes/demo.json -o out/demo.obj
build/blobtex stats scenes/demo.json
echo "wrote out/demo.obj"

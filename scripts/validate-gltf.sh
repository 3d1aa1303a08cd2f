#!/usr/bin/env bash
# Checks blobtex's .glb exports with the Khronos glTF validator (the npm package
# gltf-validator): every bundled scene that exports to .glb (color-blend ones through their
# baked atlas), an empty surface, two frames of `animate --meshes glb`, and animated .glb
# flipbooks (`animate -o FILE.glb`) of a single-support and a color-blend scene, and quantized
# ones (`--quantize`). Prints each file's
# errors and warnings; exits 1 when any file has an error. Not part of the test suite, which
# needs nothing outside Debian's packages: this script installs Debian's nodejs and npm when node
# is missing, and the validator into BUILD/tools/.
#
#   scripts/validate-gltf.sh [BUILD]     (default: build, after scripts/build.sh)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=$(cd "${1:-$root/build}" && pwd)
cli=$build/blobtex
[ -x "$cli" ] || { echo "validate-gltf: $cli is not built (scripts/build.sh)" >&2; exit 2; }
command -v node >/dev/null && command -v npm >/dev/null || bash "$root/scripts/apt-install.sh" validate-gltf nodejs npm
tools=$build/tools/gltf
if [ ! -d "$tools/node_modules/gltf-validator" ]; then
  mkdir -p "$tools"
  (cd "$tools" && npm install --silent --no-audit --no-fund gltf-validator >/dev/null)
fi
cat > "$tools/validate.mjs" <<'EOF'
// node validate.mjs FILE...: one line per file, then its errors and warnings; exit 1 on errors.
import validator from 'gltf-validator';
import fs from 'fs';
let failed = false;
for (const f of process.argv.slice(2)) {
  const r = await validator.validateBytes(new Uint8Array(fs.readFileSync(f)), {maxIssues: 20});
  const i = r.issues;
  console.log(`${f}: ${i.numErrors} errors, ${i.numWarnings} warnings, ${i.numInfos} infos`);
  for (const m of i.messages) if (m.severity <= 1) console.log(`  ${m.code} ${m.pointer ?? ''}: ${m.message}`);
  failed ||= i.numErrors > 0;
}
process.exit(failed ? 1 : 0);
EOF
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
files=()
for scene in "$root"/scenes/*.json "$root"/scenes/*/*.json; do
  name=$(basename "$(dirname "$scene")")-$(basename "$scene" .json)
  # Scenes without a surface to export (exit 2) are skipped; color-blend ones give a baked atlas.
  if "$cli" export "$scene" -o "$out/$name.glb" --quiet --resolution 48 2>/dev/null; then files+=("$out/$name.glb"); fi
done
printf '%s\n' '{"blobtex": 1, "iso": 5, "textures": {"c": {"checker": {"cells": [4, 4]}}},' \
  '"model": {"point": {"center": [0, 0, 0], "radius": 1}},' \
  '"texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 2}}, "texture": "c"}}' > "$out/empty.json"
"$cli" export "$out/empty.json" -o "$out/empty.glb" --quiet
"$cli" animate "$root/scenes/demo.json" -o "$out/frames" --meshes glb --frames 0:2 --resolution 48 --quiet
"$cli" animate "$root/scenes/demo.json" -o "$out/demo-flipbook.glb" --frames 0:6 --resolution 48 --quiet
"$cli" animate "$root/scenes/paper/fig07.json" -o "$out/fig07-flipbook.glb" --frames 0:3 --resolution 32 --atlas 256 --quiet
# Quantized (KHR_mesh_quantization): a mesh with uvs in [0, 1] (the demo's) and one past it (the
# label's repeats), and a flipbook.
"$cli" export "$root/scenes/demo.json" -o "$out/demo-quantized.glb" --quantize --resolution 48 --quiet
"$cli" export "$root/scenes/textures/scrolling-label.json" -o "$out/label-quantized.glb" --quantize --resolution 48 --quiet
"$cli" animate "$root/scenes/demo.json" -o "$out/demo-flipbook-quantized.glb" --frames 0:6 --resolution 48 --quantize --quiet
files+=("$out/empty.glb" "$out"/frames/*.glb "$out/demo-flipbook.glb" "$out/fig07-flipbook.glb" "$out/demo-quantized.glb"
        "$out/label-quantized.glb" "$out/demo-flipbook-quantized.glb")
node "$tools/validate.mjs" "${files[@]}"

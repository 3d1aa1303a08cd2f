#!/usr/bin/env bash
# Renders the same pictures with two builds and compares them: a change meant to keep the
# pictures (a faster rasterizer, shader or tracer) must leave every pixel alone.
#
#   bench/same_pictures.sh OLD_BLOBTEX NEW_BLOBTEX [OUT]
#   e.g. bench/same_pictures.sh /tmp/build-old/blobtex build/blobtex
#
# The set: raster renders of scenes/demo.json and of every scene under scenes/primitives,
# scenes/operators and scenes/paper; the demo with trajectories, and with 1, 9 and 16 samples a
# pixel; the PNGs of `blobtex figures`; the demo's 48 animation frames; ray-traced 320x240
# renders of six scenes. Files are compared byte for byte, and the
# ones that differ are decoded and compared pixel by pixel (a change of PNG encoder keeps the
# pixels, not the bytes). Exit 0 when every picture has the same pixels. OUT (default: a
# temporary folder, removed) keeps the renders in OUT/old and OUT/new.
set -euo pipefail
if [[ $# -lt 2 ]]; then
  sed -n '2,6p' "$0" >&2
  exit 2
fi
old=$(realpath "$1") new=$(realpath "$2")
root=$(cd "$(dirname "$0")/.." && pwd)
if [[ $# -ge 3 ]]; then out=$3; mkdir -p "$out"; else out=$(mktemp -d); trap 'rm -rf "$out"' EXIT; fi

render_all() {
  local bin=$1 dir=$2 f name
  rm -rf "$dir"
  mkdir -p "$dir/ray"
  cd "$root"
  for f in scenes/demo.json scenes/primitives/*.json scenes/operators/*.json scenes/paper/*.json; do
    name=$(echo "$f" | tr / _)
    "$bin" render "$f" -o "$dir/$name.png" -q >/dev/null || echo "render failed: $bin $f" >&2
  done
  # The demo with trajectories drawn over it, and with 1, 9 and 16 samples a pixel at an odd size.
  "$bin" render scenes/demo.json --trajectories --every 50 -o "$dir/demo_trajectories.png" -q >/dev/null ||
    echo "trajectories failed: $bin" >&2
  for n in 1 9 16; do
    sed "s/\"samples\": 4/\"samples\": $n/" scenes/demo.json > "$dir/demo_samples$n.json"
    "$bin" render "$dir/demo_samples$n.json" --width 333 --height 211 -o "$dir/demo_samples$n.png" -q >/dev/null ||
      echo "render failed: $bin samples $n" >&2
  done
  "$bin" figures -o "$dir/figures" -q >/dev/null || echo "figures failed: $bin" >&2
  "$bin" animate scenes/demo.json -o "$dir/frames" -q >/dev/null || echo "animate failed: $bin" >&2
  for f in scenes/demo.json scenes/primitives/ring.json scenes/primitives/kernel_metaball.json \
           scenes/primitives/segment.json scenes/operators/union.json scenes/paper/fig06.json; do
    name=$(echo "$f" | tr / _)
    "$bin" render "$f" --renderer ray --width 320 --height 240 -o "$dir/ray/$name.png" -q >/dev/null ||
      echo "ray render failed: $bin $f" >&2
  done
}

render_all "$old" "$out/old"
render_all "$new" "$out/new"

python3 - "$out/old" "$out/new" <<'EOF'
import pathlib, struct, sys, zlib

def pixels(path):
    """Decoded rows of an 8-bit, non-interlaced PNG (what blobtex writes), as bytes."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG"
    at, idat, header = 8, b"", None
    while at < len(data):
        n, kind = struct.unpack(">I4s", data[at:at + 8])
        body = data[at + 8:at + 8 + n]
        if kind == b"IHDR": header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT": idat += body
        at += 12 + n
    width, height, depth, colour, _, _, interlace = header
    assert depth == 8 and interlace == 0, f"{path}: unsupported PNG"
    bpp = {0: 1, 2: 3, 4: 2, 6: 4}[colour]
    raw, stride, prev, rows = zlib.decompress(idat), width * bpp, bytearray(width * bpp), []
    for y in range(height):
        kind, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b, c = prev[i], prev[i - bpp] if i >= bpp else 0
            if kind == 1: line[i] = (line[i] + a) & 255
            elif kind == 2: line[i] = (line[i] + b) & 255
            elif kind == 3: line[i] = (line[i] + (a + b) // 2) & 255
            elif kind == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line))
        prev = line
    return (width, height, colour), b"".join(rows)

old, new = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
names = sorted(p.relative_to(old) for p in old.rglob("*.png"))
same_bytes = same_pixels = 0
differ = []
for name in names:
    a, b = old / name, new / name
    if not b.exists(): differ.append(f"{name}: missing in the new build's set"); continue
    if a.read_bytes() == b.read_bytes(): same_bytes += 1; continue
    if pixels(a) == pixels(b): same_pixels += 1; continue
    differ.append(f"{name}: pixels differ")
missing = len(list(new.rglob("*.png"))) != len(names)
print(f"{len(names)} pictures: {same_bytes} byte-identical, {same_pixels} with the same pixels, {len(differ)} different")
for line in differ: print("  " + line)
if missing: print("  the new build made a different number of pictures")
sys.exit(1 if differ or missing or not names else 0)
EOF

#!/usr/bin/env python3
"""Writes a color-blend scene of N point primitives, each with its own small sphere support and
the one checker texture, scattered over a slab (seeded, so the same N gives the same file):
the many-layer case of the rasterizer and the texturing (docs/performance-history.md, sixteenth session).

    bench/color_blend_scene.py N OUT.json [--resolution R] [--size W H]
"""
import argparse
import json
import random

parser = argparse.ArgumentParser()
parser.add_argument("n", type=int)
parser.add_argument("out")
parser.add_argument("--resolution", type=int, default=128)
parser.add_argument("--size", type=int, nargs=2, default=[400, 300])
args = parser.parse_args()
rng = random.Random(2)
side = 6.0 * (args.n / 1000.0) ** 0.5  # about the same density for every N
prims = []
for _ in range(args.n):
    c = [rng.uniform(-side, side), rng.uniform(-side, side), rng.uniform(-1, 1)]
    prims.append({"point": {"center": c, "radius": 0.6},
                  "support": {"sphere": {"center": c, "radius": 0.7}}, "texture": "c"})
scene = {"blobtex": 1, "textures": {"c": {"checker": {"cells": [16, 8]}}}, "model": {"blend": prims},
         "texturing": {"method": "color-blend"}, "mesh": {"resolution": args.resolution},
         "image": {"width": args.size[0], "height": args.size[1]}}
with open(args.out, "w") as f:
    json.dump(scene, f)

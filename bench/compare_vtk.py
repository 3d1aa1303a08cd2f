#!/usr/bin/python3
"""Scene-to-mesh time of blobtex against numpy sampling + VTK's vtkFlyingEdges3D.

    scripts/setup-bench.sh                       # python3-numpy, python3-vtk9 (Debian)
    bench/compare_vtk.py [SCENE] [--build build] [--runs 7] [--threads 2]

SCENE is a flat blend of point blobs (the shared bench scenes); its box and sample count
(mesh.bounds, mesh.resolution) give the grid both sides use. The timings, alternated round
by round, median of --runs:

  reference, fresh:  numpy dense sampling into a new array (each blob added only over the
                     samples of its own support box) + a new vtkFlyingEdges3D (normals on).
  reference, steady: the same with the array and the filter reused.
  blobtex, fresh:    `blobtex export SCENE -o /tmp/... --quiet`, a whole new process
                     (parse, field, polygonize, Newton projection, normals, PLY write).
  blobtex, steady:   bench_polygonize's scene_to_mesh benchmark on SCENE (parse, field,
                     polygonize in one process, buffers reused), its median.

Uses /usr/bin/python3 because that is where Debian's numpy and vtk live.
"""
import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_SCENE = os.path.join(ROOT, "..", "shared", "bench", "bench_blobs_64.json")


def strip_comments(text):
    """Drops // comments that are outside JSON strings."""
    out, i, n, in_str = [], 0, len(text), False
    while i < n:
        c = text[i]
        if in_str:
            out.append(c)
            if c == "\\" and i + 1 < n:
                out.append(text[i + 1])
                i += 1
            elif c == '"':
                in_str = False
        elif c == '"':
            in_str = True
            out.append(c)
        elif text.startswith("//", i):
            while i < n and text[i] != "\n":
                i += 1
            continue
        else:
            out.append(c)
        i += 1
    return "".join(out)


def load_blobs(path):
    with open(path) as f:
        scene = json.loads(strip_comments(f.read()))
    model = scene["model"]
    children = model.get("blend", [model])
    blobs = []
    for c in children:
        if "point" not in c or set(c) - {"point", "kernel", "weight", "name"}:
            sys.exit(f"{path}: compare_vtk handles a blend of untransformed point blobs only")
        if c.get("kernel", "wyvill") != "wyvill":
            sys.exit(f"{path}: compare_vtk handles the wyvill kernel only")
        p = c["point"]
        blobs.append((p["center"], p["radius"], c.get("weight", 1.0)))
    mesh = scene.get("mesh", {})
    if "bounds" not in mesh:
        sys.exit(f"{path}: needs mesh.bounds (the box both sides sample)")
    return blobs, scene.get("iso", 0.5), mesh["bounds"], mesh.get("resolution", 128)


def grid_of(bounds, resolution):
    """blobtex's grid for explicit bounds: cubic cells, `resolution` along the longest side."""
    lo, hi = bounds["min"], bounds["max"]
    size = [hi[a] - lo[a] for a in range(3)]
    h = max(size) / resolution
    cells = [max(1, math.ceil(size[a] / h - 1e-9)) for a in range(3)]
    origin = [0.5 * (lo[a] + hi[a]) - 0.5 * h * cells[a] for a in range(3)]
    return origin, h, [c + 1 for c in cells]  # samples per axis


class Reference:
    def __init__(self, blobs, iso, bounds, resolution):
        import numpy as np
        import vtk
        from vtk.util import numpy_support
        self.np, self.vtk, self.support = np, vtk, numpy_support
        self.blobs, self.iso = blobs, iso
        self.origin, self.h, self.n = grid_of(bounds, resolution)
        self.axes = [self.origin[a] + self.h * np.arange(self.n[a]) for a in range(3)]
        self.field = None
        self.filter = None

    def sample(self, out):
        np = self.np
        xs, ys, zs = self.axes
        for (c, r, w) in self.blobs:
            sl = []
            for a in range(3):
                i0 = max(0, math.ceil((c[a] - r - self.origin[a]) / self.h))
                i1 = min(self.n[a], math.floor((c[a] + r - self.origin[a]) / self.h) + 1)
                sl.append((i0, i1))
            if any(i0 >= i1 for i0, i1 in sl):
                continue
            inv = 1.0 / (r * r)
            dx = (xs[sl[0][0]:sl[0][1]] - c[0]) ** 2 * inv
            dy = (ys[sl[1][0]:sl[1][1]] - c[1]) ** 2 * inv
            dz = (zs[sl[2][0]:sl[2][1]] - c[2]) ** 2 * inv
            s = dz[:, None, None] + dy[None, :, None]  # one (nz, ny, nx) temporary, then in place
            s = s + dx[None, None, :]
            k = s * (-4.0 / 9)
            k += 17.0 / 9
            k *= s
            k -= 22.0 / 9
            k *= s
            k += 1
            np.multiply(k, s < 1, out=k)
            if w != 1:
                k *= w
            out[sl[2][0]:sl[2][1], sl[1][0]:sl[1][1], sl[0][0]:sl[0][1]] += k
        return out

    def extract(self, values, reuse):
        vtk = self.vtk
        image = vtk.vtkImageData()
        image.SetDimensions(*self.n)
        image.SetOrigin(*self.origin)
        image.SetSpacing(self.h, self.h, self.h)
        image.GetPointData().SetScalars(self.support.numpy_to_vtk(values.ravel(), deep=0))
        fe = self.filter if (reuse and self.filter is not None) else vtk.vtkFlyingEdges3D()
        fe.SetInputData(image)
        fe.SetValue(0, self.iso)
        fe.ComputeNormalsOn()
        fe.ComputeScalarsOff()
        fe.Modified()
        fe.Update()
        if reuse:
            self.filter = fe
        return fe.GetOutput().GetNumberOfPolys()

    def run(self, reuse):
        np = self.np
        t0 = time.perf_counter()
        if reuse and self.field is not None:
            self.field.fill(0)
            values = self.sample(self.field)
        else:
            values = self.sample(np.zeros(self.n[::-1]))
            if reuse:
                self.field = values
        t1 = time.perf_counter()
        triangles = self.extract(values, reuse)
        t2 = time.perf_counter()
        return t1 - t0, t2 - t1, triangles


def blobtex_fresh(build, scene, out):
    t0 = time.perf_counter()
    subprocess.run([os.path.join(build, "blobtex"), "export", scene, "-o", out, "--quiet"], check=True)
    return time.perf_counter() - t0


def blobtex_steady(build, scene, reps):
    """Median wall time of bench_polygonize's scene_to_mesh benchmark for SCENE."""
    stem = os.path.splitext(os.path.basename(scene))[0]
    cmd = [os.path.join(build, "bench", "bench_polygonize"), f"--scene={scene}",
           f"--benchmark_filter=^scene_to_mesh/{re.escape(stem)}(/real_time)?$", "--benchmark_format=json",
           f"--benchmark_repetitions={reps}", "--benchmark_min_time=0.05"]
    data = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    for b in data["benchmarks"]:
        if b.get("aggregate_name") == "median":
            scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b["time_unit"]]
            return b["real_time"] * scale, b.get("triangles", 0), int(b.get("threads", 0))
    raise RuntimeError("no median in the benchmark output")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene", nargs="?", default=DEFAULT_SCENE)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"), help="build folder (blobtex, bench/)")
    ap.add_argument("--runs", type=int, default=7, help="rounds (median over them), at least 5")
    ap.add_argument("--threads", type=int, default=2, help="VTK/TBB threads of the reference")
    args = ap.parse_args()
    runs = max(5, args.runs)
    scene = os.path.abspath(args.scene)

    import vtk
    vtk.vtkSMPTools.Initialize(args.threads)
    blobs, iso, bounds, resolution = load_blobs(scene)
    ref = Reference(blobs, iso, bounds, resolution)
    out = os.path.join(tempfile.gettempdir(), f"compare_vtk_{os.getpid()}.ply")
    print(f"scene {scene}: {len(blobs)} blobs, {'x'.join(map(str, ref.n))} samples, "
          f"vtk {vtk.vtkVersion.GetVTKVersion()} SMP backend {vtk.vtkSMPTools.GetBackend()} "
          f"({vtk.vtkSMPTools.GetEstimatedNumberOfThreads()} threads), {os.cpu_count()} cores")

    ref.run(reuse=True)  # warm-up: imports, the reused buffers, VTK's thread pool
    blobtex_fresh(args.build, scene, out)
    fresh = {"ref_sample": [], "ref_extract": [], "ref_total": [], "blobtex": []}
    steady = {"ref_sample": [], "ref_extract": [], "ref_total": [], "blobtex": []}
    triangles = bench_threads = 0
    for r in range(runs):
        order = [0, 1] if r % 2 == 0 else [1, 0]
        for which in order:
            if which == 0:
                a, b, triangles = ref.run(reuse=False)
                fresh["ref_sample"].append(a); fresh["ref_extract"].append(b); fresh["ref_total"].append(a + b)
                a, b, _ = ref.run(reuse=True)
                steady["ref_sample"].append(a); steady["ref_extract"].append(b); steady["ref_total"].append(a + b)
            else:
                fresh["blobtex"].append(blobtex_fresh(args.build, scene, out))
                t, _, bench_threads = blobtex_steady(args.build, scene, 3)
                steady["blobtex"].append(t)
    os.unlink(out)
    med = lambda xs: statistics.median(xs) * 1e3
    print(f"reference triangles: {triangles}; blobtex benchmark threads: {bench_threads}; median of {runs} rounds (ms)")
    for name, d in (("fresh", fresh), ("steady", steady)):
        print(f"  {name:6s} numpy sampling {med(d['ref_sample']):7.1f}  vtkFlyingEdges3D {med(d['ref_extract']):7.1f}  "
              f"reference total {med(d['ref_total']):7.1f}  blobtex {med(d['blobtex']):7.1f}  "
              f"ratio {med(d['ref_total']) / med(d['blobtex']):5.2f}x")
    print("  (fresh: blobtex is a whole `blobtex export` process, the reference in-process with new buffers)")


if __name__ == "__main__":
    main()

// The floor under a fresh `blobtex export` process (issue 7, target (a)): start-up, a mesh of
// the given size allocated and filled afresh (its first page touches included), normals, and
// the PLY write through the library — everything export does except parse, field and
// polygonize. Run it as a whole process and time it from outside:
//
//     /usr/bin/time -f "%e s" build/bench/bench_export_floor 268712 537364 /tmp/floor.ply
//
// (268 712 vertices and 537 364 triangles: bench_blobs_64 at 256³.) Not a Google Benchmark:
// the point is a fresh process, as the fresh-process target measures it.
#include "blobtex/mesh.hpp"

#include <tbb/parallel_for.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

using namespace blobtex;

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s VERTICES TRIANGLES OUTPUT.ply\n", argv[0]);
    return 2;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const long vertices = std::atol(argv[1]), triangles = std::atol(argv[2]);
  if (vertices < 3 || triangles < 1) return 2;
  TriangleMesh mesh;
  mesh.positions.resize(static_cast<std::size_t>(vertices));
  mesh.normals.resize(static_cast<std::size_t>(vertices));
  mesh.triangles.resize(static_cast<std::size_t>(triangles));
  // Points on a sphere and index triples: data of the right shape, cheap to make, so that
  // the time is start-up, page touches and the write.
  tbb::parallel_for(0L, vertices, [&](long v) {
    const double a = 2.399963 * double(v), z = 1 - 2 * (double(v) + 0.5) / double(vertices), r = std::sqrt(1 - z * z);
    mesh.positions[v] = Vec3(r * std::cos(a), r * std::sin(a), z);
    mesh.normals[v] = mesh.positions[v];
  });
  tbb::parallel_for(0L, triangles, [&](long t) {
    const int a = static_cast<int>(t % (vertices - 2));
    mesh.triangles[t] = Eigen::Vector3i(a, a + 1, a + 2);
  });
  write_ply(mesh, argv[3]);
  const double ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("in-process %.1f ms (mesh %ld vertices, %ld triangles, written to %s)\n", ms, vertices, triangles, argv[3]);
  return 0;
}

// Fault refinement against the ray tracer (docs/method.md §7): for refine = 0, 2, 4, 6, 8 it
// renders the scene with the rasterizer and counts the pixels whose color differs from the
// ray-traced picture's by more than a quarter of full scale, with the vertices added, the
// particles tested and the refinement's time. A measurement, not a Google Benchmark.
//   build/bench/bench_faults SCENE [WIDTH HEIGHT] [DIFF_PREFIX]
// With DIFF_PREFIX, writes DIFF_PREFIX<refine>.png: the raster picture darkened, differing
// pixels red.
#include "blobtex/pipeline.hpp"
#include "blobtex/raytrace.hpp"
#include "blobtex/scene.hpp"

#include <tbb/info.h>

#include <cstdio>
#include <cstdlib>
#include <string>

using namespace blobtex;

namespace {

long differing(const Image& raster, const Image& ray, Image* marked) {
  long n = 0;
  for (int y = 0; y < raster.height; ++y)
    for (int x = 0; x < raster.width; ++x) {
      const bool off = (raster.at(x, y) - ray.at(x, y)).cwiseAbs().maxCoeff() > 0.25f;
      n += off;
      if (marked) marked->set(x, y, off ? Color(1, 0, 0) : Color(0.3f * raster.at(x, y)));
    }
  return n;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: bench_faults SCENE [WIDTH HEIGHT] [DIFF_PREFIX]\n");
    return 2;
  }
  try {
    Scene scene = load_scene(argv[1]);
    const int width = argc > 3 ? std::atoi(argv[2]) : scene.image.width;
    const int height = argc > 3 ? std::atoi(argv[3]) : scene.image.height;
    const std::string prefix = argc > 4 ? argv[4] : "";
    const Image ray = render_ray_traced(scene, 0, width, height).image;
    std::printf("%s at %dx%d, mesh.resolution %d, %d cores\n", argv[1], width, height, scene.mesh.resolution,
                tbb::info::default_concurrency());
    std::printf("refine  vertices  added  tested  refine_ms  pixels_off_ray\n");
    for (int levels : {0, 2, 4, 6, 8}) {
      scene.mesh.refine = levels;
      const TexturedMesh mesh = build_textured_mesh(scene, {});
      const Image raster = render_textured_mesh(scene, mesh, width, height);
      Image marked = raster;
      const long off = differing(raster, ray, prefix.empty() ? nullptr : &marked);
      std::printf("%6d  %8zu  %5lld  %6lld  %9.1f  %14ld\n", levels, mesh.mesh.positions.size(),
                  mesh.faults.vertices_added, mesh.faults.tested, 1e3 * mesh.faults.seconds, off);
      if (!prefix.empty()) write_png(marked, prefix + std::to_string(levels) + ".png");
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_faults: %s\n", e.what());
    return 2;
  }
  return 0;
}

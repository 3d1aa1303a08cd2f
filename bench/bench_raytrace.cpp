// Ray tracer throughput: rays (primary + shadow) and particles per second at 800×600; and the
// intersector alone, one ray at a time (scalar) against a tile of rays per batched call.
//   build/bench/bench_raytrace [--benchmark_filter=demo]
// Rates are per wall-clock second (UseRealTime): the work runs on TBB worker threads.
#include "blobtex/raytrace.hpp"

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace {

using namespace blobtex;

// A scene, its field at t = 0 and its render settings, prepared once per file.
struct Prepared {
  Scene scene;
  std::optional<Field> field;
  RenderSettings render;
};

// The shared blob scenes have no texturing: give them a checker on an enclosing sphere, and a
// camera framing their mesh box (so that no polygonization is needed to frame them).
void add_texturing(Scene& scene) {
  if (scene.texturing.support) return;
  scene.textures["checker"] = TextureSpec{CheckerPattern{16, 8}};
  const Aabb box = scene.mesh.bounds ? *scene.mesh.bounds : Field(scene.model, scene.iso).bounds();
  scene.texturing.support = SupportSpec{SphereShape{box.center(), 0.5 * box.diagonal()}, {}};
  scene.texturing.texture = "checker";
  if (!scene.camera) scene.camera = frame_bounds(box, 4.0 / 3.0);
}

const Prepared* prepare(const std::string& file) {
  static std::map<std::string, std::unique_ptr<Prepared>> cache;
  auto& slot = cache[file];
  if (!slot) {
    if (!std::filesystem::exists(file)) return nullptr;
    slot = std::make_unique<Prepared>();
    slot->scene = load_scene(file);
    add_texturing(slot->scene);
    slot->field.emplace(slot->scene.model, slot->scene.iso);
    slot->render = ray_render_settings(slot->scene, *slot->field, 800, 600);
  }
  return slot.get();
}

// `texture` false: rays only (primary + shadow), no particles — the cost of the ray caster itself.
// `threads` > 0 caps TBB (tbb::global_control) to show the 1 → 2 thread speed-up.
void ray_trace_scene(benchmark::State& state, const std::string& file, int samples, bool texture, int threads = 0) {
  std::optional<tbb::global_control> limit;
  if (threads > 0) limit.emplace(tbb::global_control::max_allowed_parallelism, threads);
  const Prepared* p = prepare(file);
  if (!p) {
    state.SkipWithError(("missing scene " + file).c_str());
    return;
  }
  RaySettings settings;
  settings.render = p->render;
  settings.render.image.samples = samples;
  settings.texture = texture;
  double rays = 0, particles = 0, hits = 0;
  for (auto _ : state) {
    const RayImage out = ray_trace(p->scene, *p->field, settings);
    benchmark::DoNotOptimize(out.image.rgb.data());
    rays += double(out.stats.rays());
    particles += double(out.stats.particles);
    hits += double(out.stats.hits);
  }
  state.counters["rays/s"] = benchmark::Counter(rays, benchmark::Counter::kIsRate);
  state.counters["particles/s"] = benchmark::Counter(particles, benchmark::Counter::kIsRate);
  state.counters["hits"] = benchmark::Counter(hits, benchmark::Counter::kAvgIterations);
  state.counters["threads"] = double(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
}

// The 1 spp primary rays of the render's view in tiles of 8 × 32 pixels, ordered as ray_trace
// batches them, and per tile the shadow rays of its hits towards the first light.
struct Rays {
  std::vector<std::vector<RayQuery>> primary, shadow;
};

// Pixel (x, y)'s primary ray, and its shadow ray when it hits a point the light faces.
void add_pixel(const View& view, const SurfaceIntersector& isect, const Vec3& to_light, int x, int y, std::vector<RayQuery>& primary,
               std::vector<RayQuery>& shadow) {
  const Ray ray = view.primary_ray(x + 0.5, y + 0.5);
  primary.push_back({ray, view.z_near / std::max(ray.direction.dot(view.forward), 1e-12)});
  const auto hit = isect.intersect(primary.back().ray, primary.back().t_max, {primary.back().t_min});
  if (!hit) return;
  const Vec3 n = hit->normal.dot(ray.direction) > 0 ? Vec3(-hit->normal) : hit->normal;
  if (n.dot(to_light) > 0) shadow.push_back({Ray{hit->point + 1e-4 * isect.scene_size() * n, to_light}});
}

const Rays* tile_rays(const std::string& file) {
  static std::map<std::string, std::unique_ptr<Rays>> cache;
  auto& slot = cache[file];
  if (slot) return slot.get();
  const Prepared* p = prepare(file);
  if (!p) return nullptr;
  slot = std::make_unique<Rays>();
  const ImageSettings& im = p->render.image;
  const View view = make_view(p->render.camera, im.width, im.height, p->render.z_near);
  const SurfaceIntersector isect(*p->field, &p->scene.model);
  const Light light = p->render.lights.empty() ? default_light(p->render.camera) : p->render.lights[0];
  const Vec3 to_light = -light.direction.normalized();
  for (int y0 = 0; y0 < im.height; y0 += 8)
    for (int x0 = 0; x0 < im.width; x0 += 32) {
      auto& primary = slot->primary.emplace_back();
      auto& shadow = slot->shadow.emplace_back();
      const int x1 = std::min(im.width, x0 + 32), y1 = std::min(im.height, y0 + 8);
      for (int xb = x0; xb < x1; xb += 8)  // 8 × 8 blocks, as ray_trace orders them
        for (int y = y0; y < y1; ++y)
          for (int x = xb; x < std::min(x1, xb + 8); ++x) add_pixel(view, isect, to_light, x, y, primary, shadow);
    }
  return slot.get();
}

// SurfaceIntersector alone on the tiles, in parallel over tiles: `batched` one call per tile,
// else one call per ray. Both give the same hits (counted as a check).
void intersect_tiles(benchmark::State& state, const std::string& file, bool shadow, bool batched, int threads) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  const Prepared* p = prepare(file);
  const Rays* rays = p ? tile_rays(file) : nullptr;
  if (!rays) {
    state.SkipWithError(("missing scene " + file).c_str());
    return;
  }
  const auto& tiles = shadow ? rays->shadow : rays->primary;
  const SurfaceIntersector isect(*p->field, &p->scene.model);
  double count = 0, hits = 0;
  for (auto _ : state) {
    std::atomic<long long> found{0};
    tbb::parallel_for(size_t(0), tiles.size(), [&](size_t t) {
      const std::vector<RayQuery>& q = tiles[t];
      thread_local std::vector<std::optional<RayHit>> out;
      out.resize(q.size());
      if (batched) isect.intersect(q, out, shadow);
      else
        for (size_t k = 0; k < q.size(); ++k) out[k] = isect.intersect(q[k].ray, q[k].t_max, {q[k].t_min, shadow});
      long long n = 0;
      for (const auto& h : out) n += h ? 1 : 0;
      found += n;
    });
    for (const auto& q : tiles) count += double(q.size());
    hits += double(found);
  }
  state.counters["rays/s"] = benchmark::Counter(count, benchmark::Counter::kIsRate);
  state.counters["hits"] = benchmark::Counter(hits, benchmark::Counter::kAvgIterations);
  state.counters["threads"] = double(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));
}

const std::string demo = BLOBTEX_SOURCE_DIR "/scenes/demo.json";
const std::string blobs64 = BLOBTEX_SOURCE_DIR "/../shared/bench/bench_blobs_64.json";

}  // namespace

BENCHMARK_CAPTURE(ray_trace_scene, demo_800x600_1spp, demo, 1, true)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(ray_trace_scene, demo_800x600_4spp, demo, 4, true)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(ray_trace_scene, demo_800x600_1spp_rays_only, demo, 1, false)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(ray_trace_scene, demo_800x600_4spp_rays_only, demo, 4, false)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(ray_trace_scene, blobs_64_800x600_1spp, blobs64, 1, true)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(ray_trace_scene, blobs_64_800x600_4spp, blobs64, 4, true)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(ray_trace_scene, blobs_64_800x600_1spp_rays_only, blobs64, 1, false)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(ray_trace_scene, blobs_64_800x600_4spp_rays_only, blobs64, 4, false)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

BENCHMARK_CAPTURE(ray_trace_scene, demo_800x600_1spp_rays_only_1thread, demo, 1, false, 1)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(ray_trace_scene, demo_800x600_1spp_rays_only_2threads, demo, 1, false, 2)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(ray_trace_scene, demo_800x600_1spp_1thread, demo, 1, true, 1)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(ray_trace_scene, demo_800x600_1spp_2threads, demo, 1, true, 2)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

// intersect/<scene>_<primary|shadow>_<scalar|batched>_<threads>: the intersector alone.
#define BLOBTEX_INTERSECT(scene, file, kind, shadow)                                                                         \
  BENCHMARK_CAPTURE(intersect_tiles, scene##_##kind##_scalar_1thread, file, shadow, false, 1)->Unit(benchmark::kMillisecond)->UseRealTime(); \
  BENCHMARK_CAPTURE(intersect_tiles, scene##_##kind##_batched_1thread, file, shadow, true, 1)->Unit(benchmark::kMillisecond)->UseRealTime(); \
  BENCHMARK_CAPTURE(intersect_tiles, scene##_##kind##_scalar_2threads, file, shadow, false, 2)->Unit(benchmark::kMillisecond)->UseRealTime(); \
  BENCHMARK_CAPTURE(intersect_tiles, scene##_##kind##_batched_2threads, file, shadow, true, 2)->Unit(benchmark::kMillisecond)->UseRealTime()
BLOBTEX_INTERSECT(demo, demo, primary, false);
BLOBTEX_INTERSECT(demo, demo, shadow, true);
BLOBTEX_INTERSECT(blobs_64, blobs64, primary, false);
BLOBTEX_INTERSECT(blobs_64, blobs64, shadow, true);

BENCHMARK_MAIN();

// Ray tracer throughput: rays (primary + shadow) and particles per second at 800×600.
//   build/bench/bench_raytrace [--benchmark_filter=demo]
// Rates are per wall-clock second (UseRealTime): the work runs on TBB worker threads.
#include "blobtex/raytrace.hpp"

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>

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

BENCHMARK_MAIN();

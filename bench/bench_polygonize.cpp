// Polygonizer throughput on the shared blob scenes and the demo scene.
//   build-mesh/bench/bench_polygonize [--benchmark_filter=blobs_64]
// Rates are per wall-clock second (UseRealTime): the work runs on TBB worker threads.
#include "blobtex/mesh.hpp"
#include "blobtex/scene.hpp"

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>

namespace {

using namespace blobtex;

// A scene and its field at t = 0, loaded once per file (the field points into the scene).
struct Loaded {
  Scene scene;
  std::optional<Field> field;
};

const Loaded* load(const std::string& file) {
  static std::map<std::string, std::unique_ptr<Loaded>> cache;
  auto& slot = cache[file];
  if (!slot) {
    if (!std::filesystem::exists(file)) return nullptr;
    slot = std::make_unique<Loaded>();
    slot->scene = load_scene(file);
    slot->field.emplace(slot->scene.model, slot->scene.iso);
  }
  return slot.get();
}

// `resolution` 0: the scene's own mesh.resolution. `threads` 0: TBB's default.
void polygonize_scene(benchmark::State& state, const std::string& file, int resolution, int threads) {
  const Loaded* loaded = load(file);
  if (!loaded) {
    state.SkipWithError(("missing scene " + file).c_str());
    return;
  }
  std::optional<tbb::global_control> limit;
  if (threads > 0) limit.emplace(tbb::global_control::max_allowed_parallelism, threads);
  PolygonizeSettings settings;
  settings.resolution = resolution > 0 ? resolution : loaded->scene.mesh.resolution;
  settings.bounds = loaded->scene.mesh.bounds;
  double evaluations = 0, triangles = 0;
  PolygonizeStats stats;
  TriangleMesh mesh;
  for (auto _ : state) {
    mesh = polygonize(*loaded->field, settings, &stats);
    benchmark::DoNotOptimize(mesh.triangles.data());
    evaluations += double(stats.field_evaluations);
    triangles += double(mesh.triangles.size());
  }
  const int concurrency = static_cast<int>(std::min<size_t>(
      tbb::this_task_arena::max_concurrency(),
      tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism)));
  state.counters["evals/s"] = benchmark::Counter(evaluations, benchmark::Counter::kIsRate);
  state.counters["tris/s"] = benchmark::Counter(triangles, benchmark::Counter::kIsRate);
  state.counters["triangles"] = double(mesh.triangles.size());
  state.counters["cells_visited"] = double(stats.cells_visited);
  state.counters["visited_%"] = 100.0 * double(stats.cells_visited) / double(std::max(1LL, stats.cells_total));
  state.counters["evals"] = double(stats.field_evaluations);
  state.counters["threads"] = concurrency;
  state.SetLabel("grid " + std::to_string(settings.resolution) + " cells");
}

const std::string kShared = BLOBTEX_SOURCE_DIR "/../shared/bench/";
const std::string kDemo = BLOBTEX_SOURCE_DIR "/scenes/demo.json";

// Scene files say resolution 255 (256³ samples) over [-1.4, 1.4]³.
BENCHMARK_CAPTURE(polygonize_scene, blobs_16, kShared + "bench_blobs_16.json", 0, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(polygonize_scene, blobs_64, kShared + "bench_blobs_64.json", 0, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(polygonize_scene, blobs_256, kShared + "bench_blobs_256.json", 0, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(polygonize_scene, demo_256, kDemo, 256, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
// One thread, for the scaling figure (compare with the rows above).
BENCHMARK_CAPTURE(polygonize_scene, blobs_64_1thread, kShared + "bench_blobs_64.json", 0, 1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(polygonize_scene, demo_256_1thread, kDemo, 256, 1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();

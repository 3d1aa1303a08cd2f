// Polygonizer throughput on the shared blob scenes and the demo scene, and scene-to-mesh time
// (parse, field, polygonize with projection and normals) in one process.
//   build/bench/bench_polygonize [--benchmark_filter=blobs_64]
//   build/bench/bench_polygonize --scene=FILE [--benchmark_filter=^scene_to_mesh/]   (any scene)
// Rates are per wall-clock second (UseRealTime): the work runs on TBB worker threads. The
// "threads" counter is the concurrency the run had; */1thread rows are limited to one.
// Steady state: freed memory stays in the process (mallopt below), so that repeated runs reuse
// their buffers, as the numpy/VTK reference of bench/compare_vtk.py reuses its arrays.
#include "blobtex/mesh.hpp"
#include "blobtex/scene.hpp"
#include "mesh/fans.hpp"

#include <benchmark/benchmark.h>
#include <malloc.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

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

int concurrency() {
  return static_cast<int>(std::min<size_t>(tbb::this_task_arena::max_concurrency(),
                                           tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism)));
}

void report(benchmark::State& state, const PolygonizeStats& stats, const TriangleMesh& mesh, double evaluations,
            double triangles, int resolution) {
  state.counters["evals/s"] = benchmark::Counter(evaluations, benchmark::Counter::kIsRate);
  state.counters["tris/s"] = benchmark::Counter(triangles, benchmark::Counter::kIsRate);
  state.counters["triangles"] = double(mesh.triangles.size());
  state.counters["cells_visited"] = double(stats.cells_visited);
  state.counters["visited_%"] = 100.0 * double(stats.cells_visited) / double(std::max(1LL, stats.cells_total));
  state.counters["evals"] = double(stats.field_evaluations);
  state.counters["threads"] = concurrency();
  state.SetLabel("grid " + std::to_string(resolution) + " cells");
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
  report(state, stats, mesh, evaluations, triangles, settings.resolution);
}

// The whole in-process scene-to-mesh: parse the file, compile the field, polygonize (vertex
// projection and normals included), as `blobtex export` does before writing the file.
void scene_to_mesh(benchmark::State& state, const std::string& file, int threads) {
  if (!std::filesystem::exists(file)) {
    state.SkipWithError(("missing scene " + file).c_str());
    return;
  }
  std::optional<tbb::global_control> limit;
  if (threads > 0) limit.emplace(tbb::global_control::max_allowed_parallelism, threads);
  double evaluations = 0, triangles = 0;
  PolygonizeStats stats;
  TriangleMesh mesh;
  int resolution = 0;
  for (auto _ : state) {
    const Scene scene = load_scene(file);
    const Field field(scene.model, scene.iso);
    PolygonizeSettings settings;
    settings.resolution = resolution = scene.mesh.resolution;
    settings.bounds = scene.mesh.bounds;
    mesh = polygonize(field, settings, &stats);
    benchmark::DoNotOptimize(mesh.triangles.data());
    evaluations += double(stats.field_evaluations);
    triangles += double(mesh.triangles.size());
  }
  report(state, stats, mesh, evaluations, triangles, resolution);
}

const std::string kShared = BLOBTEX_SOURCE_DIR "/../shared/bench/";
const std::string kDemo = BLOBTEX_SOURCE_DIR "/scenes/demo.json";

// The fan choice alone (mesh_detail::best_fan) on random m-gons, every apex allowed: the loops
// of a cell pass that have a choice (bench_blobs_64 at 256³: 130 k quads, 50 k pentagons,
// 12.7 k hexagons). Random loops make the choice's branches as unpredictable as real ones.
void best_fan(benchmark::State& state) {
  const int m = static_cast<int>(state.range(0)), loops = 2000;
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<blobtex::Vec3> g(static_cast<size_t>(loops) * m);
  for (blobtex::Vec3& p : g) p = blobtex::Vec3(u(rng), u(rng), u(rng));
  long long sum = 0;
  for (auto _ : state) {
    for (int n = 0; n < loops; ++n) sum += blobtex::mesh_detail::best_fan(&g[size_t(n) * m], m, (1u << m) - 1);
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(state.iterations() * loops);
  state.counters["ns/loop"] =
      benchmark::Counter(double(state.iterations()) * loops, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["threads"] = 1;
}
BENCHMARK(best_fan)->Arg(4)->Arg(5)->Arg(6);

// Scene files say resolution 255 (256³ samples) over [-1.4, 1.4]³.
BENCHMARK_CAPTURE(polygonize_scene, blobs_16, kShared + "bench_blobs_16.json", 0, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(polygonize_scene, blobs_64, kShared + "bench_blobs_64.json", 0, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(polygonize_scene, blobs_256, kShared + "bench_blobs_256.json", 0, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(polygonize_scene, blobs_64_512, kShared + "bench_blobs_64.json", 511, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(polygonize_scene, demo_256, kDemo, 256, 0)->Unit(benchmark::kMillisecond)->UseRealTime();
// One thread, for the scaling figure (compare with the rows above).
BENCHMARK_CAPTURE(polygonize_scene, blobs_64_1thread, kShared + "bench_blobs_64.json", 0, 1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(polygonize_scene, blobs_256_1thread, kShared + "bench_blobs_256.json", 0, 1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(polygonize_scene, demo_256_1thread, kDemo, 256, 1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

// --scene=FILE (repeatable) adds scene_to_mesh/<name> and scene_to_mesh/<name>/1thread for
// that file; without it they run on bench_blobs_64.json.
int main(int argc, char** argv) {
  mallopt(M_MMAP_THRESHOLD, 1 << 30);  // steady state: keep freed buffers for reuse
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  std::vector<std::string> scenes;
  std::vector<char*> rest;
  for (int a = 0; a < argc; ++a) {
    if (std::strncmp(argv[a], "--scene=", 8) == 0) scenes.emplace_back(argv[a] + 8);
    else rest.push_back(argv[a]);
  }
  if (scenes.empty()) scenes.push_back(kShared + "bench_blobs_64.json");
  for (const std::string& file : scenes) {
    const std::string name = std::filesystem::path(file).stem().string();
    benchmark::RegisterBenchmark(("scene_to_mesh/" + name).c_str(), scene_to_mesh, file, 0)
        ->Unit(benchmark::kMillisecond)->UseRealTime();
    benchmark::RegisterBenchmark(("scene_to_mesh/" + name + "/1thread").c_str(), scene_to_mesh, file, 1)
        ->Unit(benchmark::kMillisecond)->UseRealTime();
  }
  int count = static_cast<int>(rest.size());
  benchmark::Initialize(&count, rest.data());
  if (benchmark::ReportUnrecognizedArguments(count, rest.data())) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

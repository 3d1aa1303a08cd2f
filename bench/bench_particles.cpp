// Particles traced per second for each motion model × integrator, and the full demo render.
#include "blobtex/pipeline.hpp"
#include "blobtex/scene.hpp"

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <memory>

using namespace blobtex;

namespace {

struct Prepared {
  Scene scene;
  std::unique_ptr<Field> field;
  std::vector<Vec3> points;
};

// The scene's mesh vertices (polygonized once). Scenes without texturing get a sphere support
// enclosing them and a checker.
Prepared& prepared(const std::string& path, int resolution) {
  static std::map<std::string, std::unique_ptr<Prepared>> cache;
  auto& slot = cache[path];
  if (!slot) {
    slot = std::make_unique<Prepared>();
    slot->scene = load_scene(path);
    Scene& s = slot->scene;
    s.mesh.resolution = resolution;
    slot->field = std::make_unique<Field>(s.model, s.iso, 0);
    if (!s.texturing.support) {
      const Aabb b = slot->field->bounds();
      s.texturing.support = SupportSpec{SphereShape{b.center(), 0.5 * b.size().maxCoeff()}, {}};
      s.textures["bench"] = TextureSpec{CheckerPattern{16, 8}};
      s.texturing.texture = "bench";
    }
    PolygonizeSettings ps;
    ps.resolution = resolution;
    ps.bounds = s.mesh.bounds;
    slot->points = polygonize(*slot->field, ps).positions;
  }
  return *slot;
}

const std::string kDemo = BLOBTEX_SOURCE_DIR "/scenes/demo.json";
const std::string kBlobs64 = BLOBTEX_SOURCE_DIR "/../shared/bench/bench_blobs_64.json";
const std::string kBlobs256 = BLOBTEX_SOURCE_DIR "/../shared/bench/bench_blobs_256.json";
const std::string kSegments64 = BLOBTEX_SOURCE_DIR "/bench/bench_segments_64.json";  // skeletal models
const std::string kPolylines64 = BLOBTEX_SOURCE_DIR "/bench/bench_polylines_64.json";

void trace(benchmark::State& state, const std::string& path, int resolution, MotionModel motion, Integrator integrator) {
  Prepared& p = prepared(path, resolution);
  Scene scene = p.scene;
  scene.texturing.method = Method::single;
  scene.texturing.motion = motion;
  scene.texturing.integrator = integrator;
  TraceCounts counts;
  for (auto _ : state) {
    const TexturingResult r = compute_texture_coordinates(scene, *p.field, 0, p.points);
    counts = r.counts;
    benchmark::DoNotOptimize(r.layers.data());
  }
  const double n = static_cast<double>(p.points.size());
  state.counters["particles/s"] = benchmark::Counter(n, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["particles"] = n;
  state.counters["steps/particle"] = counts.steps / n;
  state.counters["evals/particle"] = counts.field_evaluations / n;
  state.counters["lost"] = static_cast<double>(counts.lost);
  state.counters["threads"] = tbb::this_task_arena::max_concurrency();
}

void register_traces() {
  const std::pair<const char*, MotionModel> motions[] = {
      {"kinematic", MotionModel::kinematic}, {"dynamic", MotionModel::dynamic}, {"electric", MotionModel::electric}};
  const std::pair<const char*, Integrator> integrators[] = {
      {"euler", Integrator::euler}, {"rk4", Integrator::rk4}, {"rk45", Integrator::rk45}};
  for (const auto& [scene_name, path, res] : {std::tuple{"demo", kDemo, 128}, std::tuple{"blobs64", kBlobs64, 128}})
    for (const auto& [mname, m] : motions)
      for (const auto& [iname, i] : integrators)
        benchmark::RegisterBenchmark((std::string("trace/") + scene_name + "/" + mname + "/" + iname).c_str(),
                                     [path = path, res = res, m = m, i = i](benchmark::State& s) { trace(s, path, res, m, i); })
            ->Unit(benchmark::kMillisecond)
            ->Iterations(2)
            ->UseRealTime();
  for (const auto& [scene_name, path] : {std::pair{"segments64", kSegments64}, std::pair{"polylines64", kPolylines64}})
    benchmark::RegisterBenchmark((std::string("trace/") + scene_name + "/kinematic/rk45").c_str(), [path = path](benchmark::State& s) {
      trace(s, path, 128, MotionModel::kinematic, Integrator::rk45);
    })->Unit(benchmark::kMillisecond)->Iterations(2)->UseRealTime();
}

// The tracer against the field that drives it (issue 7): particles in lockstep batches of 64
// consecutive mesh vertices as texturing runs them (`batch`), or one at a time (`scalar`), on 1
// or 2 threads. The reference is one *batched* gradient evaluation at the points the particles
// visit: paths are recorded once, then Field::samples is timed over each particle batch's path
// points, concatenated particle by particle (so each chunk of 64 holds consecutive points of
// one or two paths: at least as clustered as the tracer's stage points), with the same threads.
// ratio = tracer ns per evaluation / reference ns per evaluation (target ≤ 1.3). Path points
// reached through flat space (strides) are not in the reference: the tracer evaluates nothing there.
constexpr std::size_t kBatch = 64;

template <class F>
void for_batches(std::size_t count, F&& f) {
  tbb::parallel_for(std::size_t(0), (count + kBatch - 1) / kBatch,
                    [&](std::size_t b) { f(b * kBatch, std::min(kBatch, count - b * kBatch)); });
}

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Median wall seconds of Field::samples over the recorded path points of each batch.
double reference_seconds(const Field& field, const std::vector<std::vector<Vec3>>& batches) {
  std::vector<std::vector<FieldSample>> out(batches.size());
  for (std::size_t b = 0; b < batches.size(); ++b) out[b].resize(batches[b].size());
  std::vector<double> times;
  for (int rep = 0; rep < 5; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    tbb::parallel_for(std::size_t(0), batches.size(), [&](std::size_t b) { field.samples(batches[b], out[b]); });
    times.push_back(seconds_since(t0));
  }
  return median(times);
}

void tracer(benchmark::State& state, const std::string& path, bool batched, int threads) {
  Prepared& p = prepared(path, 128);
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  const Field& field = *p.field;
  const SupportSurface support = global_support(p.scene, 0);
  TraceSettings settings = resolve_trace_settings(p.scene.texturing, field.bounds().diagonal());
  const std::size_t n = p.points.size();
  const std::span<const Vec3> points(p.points);
  std::vector<TraceResult> results(n);
  auto run = [&](const ParticleTracer& t) {
    for_batches(n, [&](std::size_t first, std::size_t m) {
      if (batched) return t.trace(points.subspan(first, m), std::span(results).subspan(first, m));
      for (std::size_t k = first; k < first + m; ++k) results[k] = t.trace(points[k]);
    });
  };
  const ParticleTracer tracer({&field, -1, {}}, support, settings);
  std::vector<double> times;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    run(tracer);
    times.push_back(seconds_since(t0));
  }
  TraceCounts counts;
  for (const TraceResult& r : results) counts.add(r);
  settings.record_path = true;  // once more with paths, for the reference points
  run(ParticleTracer({&field, -1, {}}, support, settings));
  // Reference points: the path points the tracer integrated to. Those it reached by a flat
  // segment (a stride, or the flat step before one) cost it no (or only trivial) evaluations,
  // so they are left out; `ratio_all_points` keeps them, as this benchmark did before strides.
  std::vector<std::vector<Vec3>> visited((n + kBatch - 1) / kBatch), all_points(visited.size());
  for (std::size_t k = 0; k < n; ++k) {
    const std::vector<Vec3>& path = results[k].path;
    all_points[k / kBatch].insert(all_points[k / kBatch].end(), path.begin(), path.end());
    for (std::size_t j = 0; j < path.size(); ++j)
      if (j == 0 || field.flat_until(path[j - 1], path[j]) < 1) visited[k / kBatch].push_back(path[j]);
  }
  const double evals = static_cast<double>(counts.field_evaluations);
  const double tracer_ns = 1e9 * median(times) / evals;
  const auto ns_per_point = [&](const std::vector<std::vector<Vec3>>& batches) {
    std::size_t points = 0;
    for (const auto& v : batches) points += v.size();
    return 1e9 * reference_seconds(field, batches) / static_cast<double>(points);
  };
  const double ref_ns = ns_per_point(visited);
  state.counters["ratio_all_points"] = tracer_ns / ns_per_point(all_points);
  state.counters["particles/s"] = static_cast<double>(n) / median(times);
  state.counters["evals/particle"] = evals / static_cast<double>(n);
  state.counters["ns/eval"] = tracer_ns;
  state.counters["ref_ns/eval"] = ref_ns;
  state.counters["ratio"] = tracer_ns / ref_ns;
  state.counters["threads"] = tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism);
}

void register_tracers() {
  for (const auto& [scene_name, path] : {std::pair{"demo", kDemo}, std::pair{"blobs64", kBlobs64}, std::pair{"blobs256", kBlobs256},
                                  std::pair{"segments64", kSegments64}})
    for (bool batched : {true, false})
      for (int threads : {1, 2})
        benchmark::RegisterBenchmark((std::string("tracer/") + scene_name + (batched ? "/batch" : "/scalar") +
                                      "/threads:" + std::to_string(threads)).c_str(),
                                     [path = path, batched, threads](benchmark::State& s) { tracer(s, path, batched, threads); })
            ->Unit(benchmark::kMillisecond)
            ->Iterations(3)
            ->UseRealTime();
}

// A Figure 6-like object: a generalized cylinder blended with four spheres, each primitive with a
// support of its own (color-blend) or one common support placed in each frame (transform-blend).
Scene composite_scene(const std::string& method) {
  const bool own = method == "color-blend";
  auto prim = [&](const std::string& body, const std::string& at, const std::string& support) {
    return "{" + body + ", \"transform\": {\"translate\": " + at + "}" + (own ? ", \"support\": " + support : "") + "}";
  };
  const std::string ball = R"({"sphere": {"center": [0,0,0], "radius": 0.8}})";
  const std::string text = R"({"blobtex": 1, "textures": {"c": {"checker": {"cells": [16, 8]}}},
    "model": {"blend": [)" +
      prim(R"("polyline": {"points": [[-1.5,0,0],[0,0.3,0],[1.5,0,0]], "radii": [0.9, 1.1, 0.9]})", "[0,0,0]",
           R"({"cylinder": {"center": [0,0,0], "axis": [1,0,0], "radius": 1.2, "height": 4}})") + "," +
      prim(R"("point": {"center": [0,0,0], "radius": 0.9})", "[-1.7,0,0.6]", ball) + "," +
      prim(R"("point": {"center": [0,0,0], "radius": 0.9})", "[1.7,0,0.6]", ball) + "," +
      prim(R"("point": {"center": [0,0,0], "radius": 0.9})", "[-1.7,0,-0.6]", ball) + "," +
      prim(R"("point": {"center": [0,0,0], "radius": 0.9})", "[1.7,0,-0.6]", ball) + R"(]},
    "texturing": {"method": ")" + method + R"(", "support": {"sphere": {"center": [0,0,0], "radius": 2.6}}, "texture": "c"}})";
  return parse_scene(text, "composite.json");
}

void composite(benchmark::State& state, const std::string& method) {
  const Scene scene = composite_scene(method);
  const Field field(scene.model, scene.iso, 0);
  PolygonizeSettings ps;
  ps.resolution = 96;
  const TriangleMesh mesh = polygonize(field, ps);
  TexturingOptions options;
  options.triangles = &mesh.triangles;
  TraceCounts counts;
  for (auto _ : state) {
    const TexturingResult r = compute_texture_coordinates(scene, field, 0, mesh.positions, options);
    counts = r.counts;
  }
  const double n = static_cast<double>(mesh.positions.size());
  state.counters["vertices/s"] = benchmark::Counter(n, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["particles/s"] = benchmark::Counter(static_cast<double>(counts.particles()), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["particles/vertex"] = counts.particles() / n;
  state.counters["lost"] = static_cast<double>(counts.lost);
  state.counters["threads"] = tbb::this_task_arena::max_concurrency();
}
BENCHMARK_CAPTURE(composite, single, std::string("single"))->Unit(benchmark::kMillisecond)->Iterations(2)->UseRealTime();
BENCHMARK_CAPTURE(composite, color_blend, std::string("color-blend"))->Unit(benchmark::kMillisecond)->Iterations(2)->UseRealTime();
BENCHMARK_CAPTURE(composite, transform_blend, std::string("transform-blend"))->Unit(benchmark::kMillisecond)->Iterations(2)->UseRealTime();

void BM_RenderDemo(benchmark::State& state) {
  const Scene scene = load_scene(kDemo);
  for (auto _ : state) {
    const TexturedMesh mesh = build_textured_mesh(scene, {});
    const Image image = render_textured_mesh(scene, mesh, 800, 600);
    benchmark::DoNotOptimize(image.rgb.data());
  }
  state.counters["threads"] = tbb::this_task_arena::max_concurrency();
}
BENCHMARK(BM_RenderDemo)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  register_traces();
  register_tracers();
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

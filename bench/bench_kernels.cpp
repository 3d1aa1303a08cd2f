// Every kernel on every skeleton, so that the non-wyvill kernels and the rings can be held
// against the wyvill points the rest of bench/ measures: scene to mesh (256³ over [-1.4, 1.4]³)
// and batched samples on the layout of bench_blobs_64 (its 64 centres), and particles on the
// bundled kernel and ring scenes.
//   build/bench/bench_kernels [--benchmark_filter=mesh/]
#include "blobtex/mesh.hpp"
#include "blobtex/pipeline.hpp"
#include "blobtex/scene.hpp"

#include <benchmark/benchmark.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstddef>
#include <map>
#include <memory>
#include <string>

using namespace blobtex;

namespace {

const std::string kBlobs64 = BLOBTEX_SOURCE_DIR "/../shared/bench/bench_blobs_64.json";

// A unit direction that varies with the blob's index (no random state: the same scene every run).
Vec3 direction(int i) {
  const double a = 2.399963 * i, z = std::cos(1.7 * i);  // golden-angle spiral
  return Vec3(std::sqrt(1 - z * z) * std::cos(a), std::sqrt(1 - z * z) * std::sin(a), z);
}

// bench_blobs_64 with every primitive's skeleton (point, segment or ring at its centre) and kernel
// replaced; blobbiness is the default 3. Segments are 0.3 long and rings have a major radius of
// 0.25, both of radius 0.3; points keep their 0.35.
Scene kernel_scene(Kernel kernel, const std::string& skeleton) {
  Scene scene = load_scene(kBlobs64);
  for (std::size_t i = 0; i < scene.model.children.size(); ++i) {
    Primitive& p = scene.model.children[i].primitive;
    const Vec3 c = std::get<PointSkeleton>(p.skeleton).center, d = direction(static_cast<int>(i));
    p.kernel = kernel;
    if (skeleton == "segment") p.skeleton = SegmentSkeleton{c - 0.15 * d, c + 0.15 * d, 0.3, 0.3};
    if (skeleton == "ring") p.skeleton = RingSkeleton{c, d, 0.25, 0.3};
  }
  scene.mesh.bounds = Aabb{Vec3::Constant(-1.4), Vec3::Constant(1.4)};
  return scene;
}

struct Prepared {
  Scene scene;
  std::unique_ptr<Field> field;
  std::vector<Vec3> points;  // mesh vertices at resolution 96: consecutive ones lie close together
};

Prepared& prepared(Kernel kernel, const std::string& skeleton) {
  static std::map<std::pair<Kernel, std::string>, std::unique_ptr<Prepared>> cache;
  auto& slot = cache[{kernel, skeleton}];
  if (!slot) {
    slot = std::make_unique<Prepared>();
    slot->scene = kernel_scene(kernel, skeleton);
    slot->field = std::make_unique<Field>(slot->scene.model, slot->scene.iso, 0);
    PolygonizeSettings ps;
    ps.resolution = 96;
    ps.bounds = slot->scene.mesh.bounds;
    slot->points = polygonize(*slot->field, ps).positions;
  }
  return *slot;
}

void mesh(benchmark::State& state, Kernel kernel, const std::string& skeleton) {
  const Prepared& p = prepared(kernel, skeleton);
  PolygonizeSettings ps;
  ps.resolution = 256;
  ps.bounds = p.scene.mesh.bounds;
  std::size_t triangles = 0;
  for (auto _ : state) {
    const Field field(p.scene.model, p.scene.iso, 0);  // scene to mesh: the field is built too
    triangles = polygonize(field, ps).triangles.size();
  }
  state.counters["triangles"] = static_cast<double>(triangles);
  state.counters["tris/s"] = benchmark::Counter(static_cast<double>(triangles), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["threads"] = tbb::this_task_arena::max_concurrency();
}

// Batched values and gradients at points near the surface (what the tracer and the ray tracer
// ask for), one thread.
void samples(benchmark::State& state, Kernel kernel, const std::string& skeleton) {
  const Prepared& p = prepared(kernel, skeleton);
  std::vector<FieldSample> out(p.points.size());
  for (auto _ : state) {
    p.field->samples(p.points, out);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["samples/s"] = benchmark::Counter(static_cast<double>(p.points.size()), benchmark::Counter::kIsIterationInvariantRate);
}

// Kinematic rk45 particles from the mesh vertices (resolution 128) of a bundled scene, to its
// own support: the kernel scenes (two blended points) and the ring.
void trace(benchmark::State& state, const std::string& file) {
  Scene scene = load_scene(BLOBTEX_SOURCE_DIR "/scenes/primitives/" + file);
  scene.texturing.motion = MotionModel::kinematic;
  scene.texturing.integrator = Integrator::rk45;
  const Field field(scene.model, scene.iso, 0);
  PolygonizeSettings ps;
  ps.resolution = 128;
  ps.bounds = scene.mesh.bounds;
  const std::vector<Vec3> points = polygonize(field, ps).positions;
  TraceCounts counts;
  for (auto _ : state) {
    const TexturingResult r = compute_texture_coordinates(scene, field, 0, points);
    counts = r.counts;
    benchmark::DoNotOptimize(r.layers.data());
  }
  const double n = static_cast<double>(points.size());
  state.counters["particles/s"] = benchmark::Counter(n, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["evals/particle"] = counts.field_evaluations / n;
  state.counters["threads"] = tbb::this_task_arena::max_concurrency();
}

void register_all() {
  const std::pair<const char*, Kernel> kernels[] = {
      {"wyvill", Kernel::wyvill}, {"metaball", Kernel::metaball}, {"blinn", Kernel::blinn}};
  for (const char* skeleton : {"point", "segment", "ring"})
    for (const auto& [name, kernel] : kernels) {
      const std::string tail = std::string(name) + "/" + skeleton;
      benchmark::RegisterBenchmark(("mesh/" + tail).c_str(), [k = kernel, skeleton](benchmark::State& s) { mesh(s, k, skeleton); })
          ->Unit(benchmark::kMillisecond)
          ->MinTime(1)
          ->UseRealTime();
      benchmark::RegisterBenchmark(("samples/" + tail).c_str(),
                                   [k = kernel, skeleton](benchmark::State& s) { samples(s, k, skeleton); })
          ->Unit(benchmark::kMillisecond)
          ->MinTime(0.5);
    }
  for (const char* file : {"kernel_wyvill.json", "kernel_metaball.json", "kernel_blinn.json", "ring.json", "ring_torus.json",
                           "polyline.json"})
    benchmark::RegisterBenchmark((std::string("trace/") + file).c_str(), [file](benchmark::State& s) { trace(s, file); })
        ->Unit(benchmark::kMillisecond)
        ->MinTime(1)
        ->UseRealTime();
}

}  // namespace

int main(int argc, char** argv) {
  register_all();
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

// Field evaluations per second: scalar against batch, with the grid index (a flat blend) and
// without it (the same model nested in a tree), values and gradients, lattices and bounds.
//   build/bench/bench_field [--benchmark_filter=blobs_64]
// Points: "scattered" are uniform in the scene's box; "clustered" come in tight groups of 64
// (what rays, particle batches and polygonizer rows look like). Rates count points evaluated.
#include "blobtex/field.hpp"
#include "blobtex/scene.hpp"

#include <benchmark/benchmark.h>

#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

namespace {

using namespace blobtex;

struct Loaded {
  Scene scene;
  Node nested;                       // blend{model}: evaluated through the tree, no index
  Node rotated;                      // the model turned as a whole: every primitive's L rotates
  std::optional<Field> field, plain, turned;
  Aabb box;
};

const Loaded* load(const std::string& file) {
  static std::map<std::string, std::unique_ptr<Loaded>> cache;
  auto& slot = cache[file];
  if (!slot) {
    if (!std::filesystem::exists(file)) return nullptr;
    slot = std::make_unique<Loaded>();
    slot->scene = load_scene(file);
    slot->nested.kind = NodeKind::blend;
    slot->nested.children.push_back(slot->scene.model);
    slot->field.emplace(slot->scene.model, slot->scene.iso);
    slot->plain.emplace(slot->nested, slot->scene.iso);
    slot->rotated = slot->scene.model;
    slot->rotated.transform.fixed.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()));
    slot->turned.emplace(slot->rotated, slot->scene.iso);
    slot->box = slot->scene.mesh.bounds ? *slot->scene.mesh.bounds : slot->field->bounds();
  }
  return slot.get();
}

std::vector<Vec3> points(const Aabb& box, bool clustered, int count = 1 << 16) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0, 1), d(-0.02, 0.02);
  std::vector<Vec3> out;
  Vec3 centre = box.center();
  for (int k = 0; k < count; ++k) {
    if (!clustered || k % 64 == 0) centre = box.min + box.size().cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
    out.push_back(clustered ? Vec3(centre + Vec3(d(rng), d(rng), d(rng))) : centre);
  }
  return out;
}

// Which form of the scene's field: kTree (nested, no index), kIndexed (as loaded), kTurned
// (indexed, rotated as a whole about the origin).
enum Form { kTree = 0, kIndexed = 1, kTurned = 2 };
const Field* pick(const Loaded* l, int form) { return form == kTurned ? &*l->turned : form == kIndexed ? &*l->field : &*l->plain; }

void value_scalar(benchmark::State& state, const std::string& file, int indexed, bool clustered) {
  const Loaded* l = load(file);
  if (!l) return state.SkipWithError("missing scene");
  const Field& f = *pick(l, indexed);
  const std::vector<Vec3> pts = points(l->box, clustered);
  for (auto _ : state) {
    double sum = 0;
    for (const Vec3& p : pts) sum += f.value(p);
    benchmark::DoNotOptimize(sum);
  }
  state.counters["evals/s"] = benchmark::Counter(double(pts.size()) * state.iterations(), benchmark::Counter::kIsRate);
}

void value_batch(benchmark::State& state, const std::string& file, int indexed, bool clustered) {
  const Loaded* l = load(file);
  if (!l) return state.SkipWithError("missing scene");
  const Field& f = *pick(l, indexed);
  const std::vector<Vec3> pts = points(l->box, clustered);
  std::vector<double> out(pts.size());
  for (auto _ : state) {
    f.values(pts, out);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["evals/s"] = benchmark::Counter(double(pts.size()) * state.iterations(), benchmark::Counter::kIsRate);
}

void sample_scalar(benchmark::State& state, const std::string& file, int indexed, bool clustered) {
  const Loaded* l = load(file);
  if (!l) return state.SkipWithError("missing scene");
  const Field& f = *pick(l, indexed);
  const std::vector<Vec3> pts = points(l->box, clustered);
  for (auto _ : state) {
    Vec3 sum = Vec3::Zero();
    for (const Vec3& p : pts) sum += f.sample(p).gradient;
    benchmark::DoNotOptimize(sum);
  }
  state.counters["evals/s"] = benchmark::Counter(double(pts.size()) * state.iterations(), benchmark::Counter::kIsRate);
}

void sample_batch(benchmark::State& state, const std::string& file, int indexed, bool clustered) {
  const Loaded* l = load(file);
  if (!l) return state.SkipWithError("missing scene");
  const Field& f = *pick(l, indexed);
  const std::vector<Vec3> pts = points(l->box, clustered);
  std::vector<FieldSample> out(pts.size());
  for (auto _ : state) {
    f.samples(pts, out);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["evals/s"] = benchmark::Counter(double(pts.size()) * state.iterations(), benchmark::Counter::kIsRate);
}

// The polygonizer's access pattern: 17³ lattices over 16-cell blocks of the scene's 255-cell
// grid, each through a window gathered for its block (gathers included).
void lattice(benchmark::State& state, const std::string& file, int indexed) {
  const Loaded* l = load(file);
  if (!l) return state.SkipWithError("missing scene");
  const Field& f = *pick(l, indexed);
  const double h = l->box.size().maxCoeff() / 255;
  const int n = 17, blocks = 16;
  std::vector<double> xs(n), ys(n), zs(n), out(n * n * n);
  const std::vector<LatticeRow> rows(n * n, LatticeRow{0, n});
  FieldWindow window;
  double evaluated = 0;
  for (auto _ : state) {
    for (int bz = 0; bz < blocks; ++bz)
      for (int by = 0; by < blocks; ++by)
        for (int bx = 0; bx < blocks; ++bx) {
          for (int i = 0; i < n; ++i) {
            xs[i] = l->box.min.x() + h * (16 * bx + i);
            ys[i] = l->box.min.y() + h * (16 * by + i);
            zs[i] = l->box.min.z() + h * (16 * bz + i);
          }
          window.reset(f, Aabb{Vec3(xs[0], ys[0], zs[0]), Vec3(xs[n - 1], ys[n - 1], zs[n - 1])});
          if (window.gathered() == 0) continue;
          window.values_lattice(xs, ys, zs, rows, out);
          evaluated += double(out.size());
          benchmark::DoNotOptimize(out.data());
        }
  }
  state.counters["evals/s"] = benchmark::Counter(evaluated, benchmark::Counter::kIsRate);
}

// value_range over boxes of 4 cells (the polygonizer's sub-blocks), through a block window.
void range(benchmark::State& state, const std::string& file, int indexed) {
  const Loaded* l = load(file);
  if (!l) return state.SkipWithError("missing scene");
  const Field& f = *pick(l, indexed);
  const double side = 4 * l->box.size().maxCoeff() / 255;
  const std::vector<Vec3> corners = points(l->box, false, 1 << 14);
  FieldWindow window;
  for (auto _ : state) {
    double sum = 0;
    for (const Vec3& c : corners) {
      const Aabb box{c, c + Vec3::Constant(side)};
      window.reset(f, box);
      const ValueRange r = window.value_range(box);
      sum += r.hi - r.lo;
    }
    benchmark::DoNotOptimize(sum);
  }
  state.counters["ranges/s"] = benchmark::Counter(double(corners.size()) * state.iterations(), benchmark::Counter::kIsRate);
}

// One point under SceneLimits::max_depth − 1 alternating unions and differences, each with a small
// point off the surface: the walk down the one-hot operators that sheet() and crease_choices()
// take (each subtree's value kept for the call), against one plain evaluation.
Node nested_chain() {
  const auto point = [](const Vec3& c, double r) {
    Node n;
    n.primitive.skeleton = PointSkeleton{c, r};
    return n;
  };
  Node model = point(Vec3::Zero(), 1);
  for (int level = 1; level < SceneLimits::max_depth; ++level) {
    Node up;
    up.kind = level % 2 ? NodeKind::union_ : NodeKind::difference;
    up.children = {std::move(model), point(Vec3(0.1 * level, 2, 0), 0.5)};
    model = std::move(up);
  }
  return model;
}

void nested(benchmark::State& state, int what) {
  const Node model = nested_chain();
  const Field field(model, 0.5);
  const Vec3 x(0.45, 0.1, 0);
  for (auto _ : state) {
    if (what == 0) benchmark::DoNotOptimize(field.value(x));
    if (what == 1) benchmark::DoNotOptimize(field.sheet(x));
    if (what == 2) benchmark::DoNotOptimize(field.crease_choices(x));
  }
  state.counters["calls/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(nested, value, 0);
BENCHMARK_CAPTURE(nested, sheet, 1);
BENCHMARK_CAPTURE(nested, crease_choices, 2);

const std::string kBlobs = BLOBTEX_SOURCE_DIR "/../shared/bench/bench_blobs_64.json";
const std::string kDemo = BLOBTEX_SOURCE_DIR "/scenes/demo.json";
const std::string kSegments = BLOBTEX_SOURCE_DIR "/bench/bench_segments_64.json";
const std::string kPolylines = BLOBTEX_SOURCE_DIR "/bench/bench_polylines_64.json";

#define FIELD_BENCH(fn, name, ...) BENCHMARK_CAPTURE(fn, name, __VA_ARGS__)->Unit(benchmark::kMillisecond)

FIELD_BENCH(value_scalar, blobs_64/indexed/scattered, kBlobs, true, false);
FIELD_BENCH(value_batch, blobs_64/indexed/scattered, kBlobs, true, false);
FIELD_BENCH(value_scalar, blobs_64/indexed/clustered, kBlobs, true, true);
FIELD_BENCH(value_batch, blobs_64/indexed/clustered, kBlobs, true, true);
FIELD_BENCH(value_scalar, blobs_64/tree/clustered, kBlobs, false, true);
FIELD_BENCH(value_batch, blobs_64/tree/clustered, kBlobs, false, true);
FIELD_BENCH(sample_scalar, blobs_64/indexed/clustered, kBlobs, true, true);
FIELD_BENCH(sample_batch, blobs_64/indexed/clustered, kBlobs, true, true);
FIELD_BENCH(sample_scalar, blobs_64/tree/clustered, kBlobs, false, true);
FIELD_BENCH(sample_batch, blobs_64/tree/clustered, kBlobs, false, true);
FIELD_BENCH(value_scalar, blobs_64/tree/scattered, kBlobs, false, false);
FIELD_BENCH(value_batch, blobs_64/tree/scattered, kBlobs, false, false);
FIELD_BENCH(sample_scalar, blobs_64/indexed/scattered, kBlobs, true, false);
FIELD_BENCH(sample_batch, blobs_64/indexed/scattered, kBlobs, true, false);
FIELD_BENCH(lattice, blobs_64/indexed, kBlobs, true);
FIELD_BENCH(lattice, blobs_64/tree, kBlobs, false);
FIELD_BENCH(range, blobs_64/indexed, kBlobs, true);
FIELD_BENCH(value_scalar, demo/clustered, kDemo, true, true);
FIELD_BENCH(value_batch, demo/clustered, kDemo, true, true);
FIELD_BENCH(sample_batch, demo/clustered, kDemo, true, true);
FIELD_BENCH(lattice, demo, kDemo, true);
FIELD_BENCH(value_scalar, segments_64/indexed/scattered, kSegments, true, false);
FIELD_BENCH(value_batch, segments_64/indexed/scattered, kSegments, true, false);
FIELD_BENCH(sample_scalar, segments_64/indexed/scattered, kSegments, true, false);
FIELD_BENCH(sample_batch, segments_64/indexed/scattered, kSegments, true, false);
FIELD_BENCH(value_batch, segments_64/indexed/clustered, kSegments, true, true);
FIELD_BENCH(sample_batch, segments_64/indexed/clustered, kSegments, true, true);
FIELD_BENCH(lattice, segments_64/indexed, kSegments, true);
FIELD_BENCH(value_scalar, blobs_64/turned/scattered, kBlobs, kTurned, false);
FIELD_BENCH(sample_scalar, blobs_64/turned/scattered, kBlobs, kTurned, false);
FIELD_BENCH(sample_batch, blobs_64/turned/clustered, kBlobs, kTurned, true);
FIELD_BENCH(lattice, blobs_64/turned, kBlobs, kTurned);
FIELD_BENCH(value_scalar, polylines_64/indexed/scattered, kPolylines, true, false);
FIELD_BENCH(sample_scalar, polylines_64/indexed/scattered, kPolylines, true, false);
FIELD_BENCH(sample_batch, polylines_64/indexed/clustered, kPolylines, true, true);

}  // namespace

BENCHMARK_MAIN();

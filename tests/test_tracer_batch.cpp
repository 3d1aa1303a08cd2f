// The lockstep batch tracer against the scalar one, bit for bit, on random scenes: every motion
// model × integrator, the composite field, held crease choices, own primitives, lost and coasted
// particles, recorded paths; any batch size; texturing on any thread count.
#include "model_builders.hpp"
#include "blobtex/mesh.hpp"
#include "blobtex/particles.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/texturing.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <random>

using namespace blobtex;
using namespace blobtex::test_models;

namespace {

Node blob(const Vec3& c, double radius) {
  Node n;
  n.primitive.skeleton = PointSkeleton{c, radius};
  return n;
}

// A blend of point blobs, some segments, some scaled.
Node random_blend(Rng& r, int count, double spread) {
  Node node = op(NodeKind::blend, {});
  for (int i = 0; i < count; ++i) {
    const Vec3 c = r.vec(spread);
    Node p = blob(c, r(0.5, 0.9));
    if (r.pick(4) == 0) p.primitive.skeleton = SegmentSkeleton{c, c + r.vec(0.5), 0.6, 0.7};
    if (r.pick(3) == 0) p.transform.fixed.scale = Vec3(r(0.8, 1.2), r(0.8, 1.2), r(0.8, 1.2));
    node.children.push_back(std::move(p));
  }
  return node;
}

// Mesh vertices of the field's surface (consecutive vertices lie close), every `every`-th.
std::vector<Vec3> surface_points(const Field& field, int every, int resolution = 20) {
  PolygonizeSettings ps;
  ps.resolution = resolution;
  const std::vector<Vec3> all = polygonize(field, ps).positions;
  std::vector<Vec3> out;
  for (std::size_t k = 0; k < all.size(); k += every) out.push_back(all[k]);
  return out;
}

TraceSettings settings_for(MotionModel m, Integrator i) {
  TraceSettings s;
  s.motion = m;
  s.integrator = i;
  s.step = 0.02;
  s.max_step = 0.1;
  s.error_tolerance = 1e-7;
  s.crossing_tolerance = 1e-7;
  s.max_steps = 3000;
  s.max_length = 15;
  return s;
}

void expect_same(const TraceResult& a, const TraceResult& b) {
  EXPECT_EQ(a.outcome, b.outcome);
  EXPECT_EQ(a.steps, b.steps);
  EXPECT_EQ(a.field_evaluations, b.field_evaluations);
  EXPECT_EQ(a.length, b.length);
  for (int c = 0; c < 3; ++c) EXPECT_EQ(a.hit[c], b.hit[c]);
  EXPECT_EQ(a.uv.x(), b.uv.x());
  EXPECT_EQ(a.uv.y(), b.uv.y());
  ASSERT_EQ(a.path.size(), b.path.size());
  for (std::size_t k = 0; k < a.path.size(); ++k)
    for (int c = 0; c < 3; ++c) EXPECT_EQ(a.path[k][c], b.path[k][c]);
}

// Each job traced alone (the scalar tracer) against all of them in batches of `batch`.
TraceCounts expect_batch_matches_scalar(std::span<const TraceJob> jobs, const TraceSettings& settings, std::size_t batch) {
  std::vector<TraceResult> out(jobs.size());
  for (std::size_t first = 0; first < jobs.size(); first += batch) {
    const std::size_t n = std::min(batch, jobs.size() - first);
    trace_batch(jobs.subspan(first, n), settings, std::span(out).subspan(first, n));
  }
  TraceCounts counts;
  for (std::size_t k = 0; k < jobs.size(); ++k) {
    TraceSettings s = settings;
    s.record_path = jobs[k].record_path;
    const TraceResult scalar = ParticleTracer(jobs[k].field, *jobs[k].support, s).trace(jobs[k].start);
    SCOPED_TRACE(k);
    expect_same(out[k], scalar);
    counts.add(scalar);
  }
  return counts;
}

}  // namespace

TEST(TracerBatch, CompositeFieldMatchesScalarForEveryModelAndIntegrator) {
  TraceCounts total;
  for (unsigned scene = 0; scene < 3; ++scene) {
    Rng r(100 + scene);
    const Node model = random_blend(r, 6 + 4 * scene, 0.8);
    const Field field(model, 0.5);
    const std::vector<Vec3> points = surface_points(field, 3);
    // An enclosing sphere beyond the kernels' reach (coasting), a plane (some never get there).
    const SupportSurface sphere(SphereShape{Vec3(r(-0.2, 0.2), 0, 0), 2.8});
    const SupportSurface plane(PlaneShape{Vec3(0, 0, 1.4), Vec3::UnitZ(), std::nullopt, Vec2(2, 2)});
    for (MotionModel m : {MotionModel::kinematic, MotionModel::dynamic, MotionModel::electric})
      for (Integrator i : {Integrator::euler, Integrator::rk4, Integrator::rk45}) {
        SCOPED_TRACE(testing::Message() << "scene " << scene << " motion " << int(m) << " integrator " << int(i));
        TraceSettings s = settings_for(m, i);
        if (scene == 2) s.max_steps = 40;  // lost on steps, mid-bisection too
        std::vector<TraceJob> jobs;
        for (std::size_t k = 0; k < points.size(); ++k)
          jobs.push_back({points[k], {&field, -1, {}}, k % 3 == 0 ? &plane : &sphere, k % 5 == 0});
        // More jobs than are in flight at once: finished particles make way for the next.
        ASSERT_GT(points.size(), 100u);
        total.add(expect_batch_matches_scalar(jobs, s, scene == 1 ? 64 : 1000));
      }
  }
  EXPECT_GT(total.reached, 0);
  EXPECT_GT(total.coasted, 0);
  EXPECT_GT(total.lost, 0);
}

TEST(TracerBatch, HeldCreaseChoicesMatchScalar) {
  Rng r(7);
  const Node model = op(NodeKind::union_, {random_blend(r, 5, 0.6), random_blend(r, 5, 0.6)});
  const Field field(model, 0.5);
  const std::vector<Vec3> points = surface_points(field, 2);
  const SupportSurface sphere(SphereShape{Vec3::Zero(), 2.2});
  std::vector<std::vector<int>> held;
  for (const Vec3& p : points) held.push_back(field.crease_choices(p));
  ASSERT_FALSE(held.front().empty());
  for (MotionModel m : {MotionModel::kinematic, MotionModel::electric})
    for (Integrator i : {Integrator::rk4, Integrator::rk45}) {
      std::vector<TraceJob> jobs;
      for (std::size_t k = 0; k < points.size(); ++k) jobs.push_back({points[k], {&field, -1, held[k]}, &sphere, k % 4 == 0});
      expect_batch_matches_scalar(jobs, settings_for(m, i), 64);
    }
}

TEST(TracerBatch, OwnPrimitivesMatchScalar) {
  Rng r(11);
  const Node model = random_blend(r, 5, 0.7);
  const Field field(model, 0.5);
  const std::vector<Vec3> points = surface_points(field, 2);
  std::vector<SupportSurface> supports;
  for (int i = 0; i < field.primitive_count(); ++i)
    supports.emplace_back(SphereShape{field.primitive_bounds(i).center(), 1.2});
  for (MotionModel m : {MotionModel::kinematic, MotionModel::dynamic})
    for (Integrator i : {Integrator::euler, Integrator::rk45}) {
      std::vector<TraceJob> jobs;  // as color-blend: each point once per primitive
      for (std::size_t k = 0; k < points.size(); ++k)
        for (int p = 0; p < field.primitive_count(); p += 2) jobs.push_back({points[k], {&field, p, {}}, &supports[p], k % 7 == 0});
      expect_batch_matches_scalar(jobs, settings_for(m, i), 64);
    }
}

TEST(TracerBatch, AnyBatchSizeGivesTheSameResults) {
  Rng r(3);
  const Node model = random_blend(r, 12, 0.9);
  const Field field(model, 0.5);
  const std::vector<Vec3> points = surface_points(field, 1, 32);
  ASSERT_GT(points.size(), 1000u);
  const SupportSurface sphere(SphereShape{Vec3::Zero(), 2.6});
  TraceSettings s = settings_for(MotionModel::kinematic, Integrator::rk45);
  s.record_path = true;
  const ParticleTracer tracer({&field, -1, {}}, sphere, s);
  std::vector<std::vector<TraceResult>> runs;
  for (std::size_t batch : {1, 64, 1000}) {
    std::vector<TraceResult> out(points.size());
    for (std::size_t first = 0; first < points.size(); first += batch) {
      const std::size_t n = std::min(batch, points.size() - first);
      tracer.trace(std::span(points).subspan(first, n), std::span(out).subspan(first, n));
    }
    runs.push_back(std::move(out));
  }
  for (std::size_t k = 0; k < points.size(); ++k) {
    SCOPED_TRACE(k);
    expect_same(runs[0][k], runs[1][k]);
    expect_same(runs[0][k], runs[2][k]);
    expect_same(runs[0][k], tracer.trace(points[k]));
  }
}

TEST(TracerBatch, TexturingGivesTheSameBitsOnAnyThreadCount) {
  for (const char* method : {"single", "color-blend", "transform-blend"}) {
    const std::string text = std::string(R"({"blobtex": 1, "textures": {"c": {"checker": {"cells": [8, 4]}}},
      "model": {"blend": [{"point": {"center": [-0.6, 0, 0], "radius": 1.0}},
                          {"point": {"center": [0.6, 0.1, 0], "radius": 0.9}, "transform": {"scale": [1, 1.2, 0.9]}}]},
      "texturing": {"method": ")") + method + R"(", "support": {"sphere": {"center": [0, 0, 0], "radius": 1.8}},
                    "texture": "c", "integrator": "rk45"}})";
    const Scene scene = parse_scene(text, "threads.json");
    const Field field(scene.model, scene.iso, 0);
    const std::vector<Vec3> points = surface_points(field, 1);
    TexturingOptions options;
    options.record_paths = true;
    options.path_every = 5;
    std::vector<TexturingResult> runs;
    for (int threads : {1, 2}) {
      tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
      runs.push_back(compute_texture_coordinates(scene, field, 0, points, options));
    }
    SCOPED_TRACE(method);
    ASSERT_EQ(runs[0].layers.size(), runs[1].layers.size());
    for (std::size_t l = 0; l < runs[0].layers.size(); ++l)
      for (std::size_t k = 0; k < points.size(); ++k) {
        EXPECT_EQ(runs[0].layers[l].uv_at(k).x(), runs[1].layers[l].uv_at(k).x());
        EXPECT_EQ(runs[0].layers[l].uv_at(k).y(), runs[1].layers[l].uv_at(k).y());
      }
    EXPECT_EQ(runs[0].outcomes, runs[1].outcomes);
    EXPECT_EQ(runs[0].counts.steps, runs[1].counts.steps);
    EXPECT_EQ(runs[0].counts.field_evaluations, runs[1].counts.field_evaluations);
    ASSERT_EQ(runs[0].trajectories.size(), runs[1].trajectories.size());
    for (std::size_t t = 0; t < runs[0].trajectories.size(); ++t)
      EXPECT_EQ(runs[0].trajectories[t].path, runs[1].trajectories[t].path);
  }
}

// The same blobs as a flat blend (grid index, SoA batches) and nested one level down (the
// tree paths): the same uv, outcome and step count at every vertex, bit for bit (issue 7:
// fast paths against plain ones, "same UVs").
TEST(TracerBatch, IndexedAndTreeFieldsTextureAlike) {
  Rng r(7);
  std::string blobs;
  for (int i = 0; i < 24; ++i) {
    const Vec3 c = r.vec(1.0);
    blobs += std::string(i ? "," : "") + R"({"point": {"center": [)" + std::to_string(c.x()) + "," +
             std::to_string(c.y()) + "," + std::to_string(c.z()) + R"(], "radius": )" + std::to_string(r(0.35, 0.5)) +
             "}}";
  }
  for (const char* method : {"single", "transform-blend"}) {
    const std::string texturing = std::string(R"("texturing": {"method": ")") + method +
                                  R"(", "support": {"sphere": {"center": [0, 0, 0], "radius": 2}}, "texture": "c"})";
    const std::string head = R"({"blobtex": 1, "textures": {"c": {"checker": {"cells": [8, 4]}}}, )";
    const Scene flat = parse_scene(head + R"("model": {"blend": [)" + blobs + "]}, " + texturing + "}", "flat.json");
    const Scene nested =
        parse_scene(head + R"("model": {"blend": [{"blend": [)" + blobs + "]}]}, " + texturing + "}", "nested.json");
    const Field flat_field(flat.model, flat.iso, 0), nested_field(nested.model, nested.iso, 0);
    const std::vector<Vec3> points = surface_points(flat_field, 3, 40);
    ASSERT_GT(points.size(), 500u);
    const TexturingResult a = compute_texture_coordinates(flat, flat_field, 0, points, {});
    const TexturingResult b = compute_texture_coordinates(nested, nested_field, 0, points, {});
    SCOPED_TRACE(method);
    ASSERT_EQ(a.layers.size(), b.layers.size());
    for (std::size_t l = 0; l < a.layers.size(); ++l)
      for (std::size_t k = 0; k < points.size(); ++k) {
        ASSERT_EQ(a.layers[l].uv_at(k).x(), b.layers[l].uv_at(k).x()) << k;
        ASSERT_EQ(a.layers[l].uv_at(k).y(), b.layers[l].uv_at(k).y()) << k;
      }
    EXPECT_EQ(a.outcomes, b.outcomes);
    EXPECT_EQ(a.counts.steps, b.counts.steps);
    EXPECT_EQ(a.counts.field_evaluations, b.counts.field_evaluations);
  }
}

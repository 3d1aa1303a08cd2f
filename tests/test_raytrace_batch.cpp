// The batched ray query against the scalar one, bit for bit: random blob scenes (flat blends and
// CSG trees), random rays of every kind (hits, misses, grazing, inside starts, camera tiles,
// shadow packets), any_hit on and off, batch sizes 1, 7, 64 and 1000; and the packet culling.
#include "model_builders.hpp"
#include "blobtex/raytrace.hpp"
#include "raytrace/march.hpp"

#include <gtest/gtest.h>

#include <string>

using namespace blobtex;
using namespace blobtex::test_models;

namespace {

constexpr double inf = std::numeric_limits<double>::infinity();

// A blend of `count` blobs: wyvill points, with `mixed` other kernels, skeletons, weights and
// transforms; centred near `near`'s points when given (so that intersections are not empty).
Node random_blend(Rng& r, int count, bool mixed, double radius, const std::vector<Vec3>& near = {}) {
  Node node = op(NodeKind::blend, {});
  for (int i = 0; i < count; ++i) {
    const Vec3 c = near.empty() ? r.vec() : Vec3(near[size_t(i) % near.size()] + r.vec(0.2));
    Node p = primitive(PointSkeleton{c, radius * r(0.7, 1.3)});
    if (mixed) {
      switch (r.pick(5)) {
        case 0: p.primitive.kernel = Kernel::metaball; break;
        case 1: p.primitive.kernel = Kernel::blinn; break;
        case 2: p.primitive.skeleton = SegmentSkeleton{c, c + r.vec(0.4), radius, radius * r(0.5, 1.2)}; break;
        case 3: p.primitive.skeleton = RingSkeleton{c, r.vec().normalized(), 0.3, 0.12}; break;
        default: break;
      }
      p.primitive.weight = r(0.7, 1.5);
      if (r.pick(2)) {
        TransformSpec t;
        t.translate = r.vec(0.3);
        t.scale = Vec3(r(0.6, 1.4), r(0.6, 1.4), r(0.6, 1.4));
        t.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(r(0, 3), r.vec().normalized()));
        p.transform.fixed = t;
      }
    }
    node.children.push_back(std::move(p));
  }
  return node;
}

// A CSG tree of the given kind over small overlapping blends (ricci n from 0.7: below 1 too).
Node random_tree(Rng& r, NodeKind kind) {
  std::vector<Vec3> centres;
  for (int i = 0; i < 3; ++i) centres.push_back(r.vec());
  Node node = op(kind, {random_blend(r, 6, true, 0.5, centres), random_blend(r, 5, false, 0.5, centres)});
  node.ricci_n = r(0.7, 4);
  if (r.pick(2)) node.children.push_back(op(NodeKind::union_, {random_blend(r, 3, true, 0.6), random_blend(r, 2, false, 0.6)}));
  return node;
}

// Flat blends: few and many blobs, plain and mixed.
std::vector<Node> flat_scenes() {
  Rng r(7);
  return {random_blend(r, 4, false, 0.6), random_blend(r, 64, false, 0.35), random_blend(r, 24, true, 0.45)};
}

// One tree per operator.
std::vector<Node> tree_scenes() {
  Rng r(8);
  std::vector<Node> out;
  for (NodeKind k : {NodeKind::union_, NodeKind::intersection, NodeKind::difference, NodeKind::blend, NodeKind::ricci})
    out.push_back(random_tree(r, k));
  return out;
}

// Camera tiles: 16 × 16 rays from one eye over a narrow cone, row by row, per tile.
void add_camera_tiles(Rng& r, std::vector<RayQuery>& q) {
  for (int tile = 0; tile < 2; ++tile) {
    const Vec3 eye = 4.5 * r.vec().normalized();
    const Vec3 forward = (r.vec(0.3) - eye).normalized();
    const Vec3 right = forward.cross(Vec3::UnitZ()).normalized(), up = right.cross(forward);
    for (int y = 0; y < 16; ++y)
      for (int x = 0; x < 16; ++x)
        q.push_back({Ray{eye, (forward + 0.02 * (x - 8) * right + 0.02 * (y - 8) * up).normalized()}, 0.1 * r(0, 1), inf});
  }
}

// Random rays with random ranges, from outside and from inside the surface.
void add_random_rays(const Field& field, Rng& r, std::vector<RayQuery>& q) {
  for (int k = 0; k < 300; ++k) {
    const Vec3 o = r.vec(2.5), d = r.vec().normalized();
    const double t_min = r.pick(3) == 0 ? r(0, 1) : 0.0, t_max = r.pick(3) == 0 ? r(1, 5) : inf;
    q.push_back({Ray{o, d}, t_min, t_max});
  }
  for (int k = 0, found = 0; k < 20000 && found < 100; ++k) {
    const Vec3 o = r.vec(1.2);
    if (field.value(o) < field.iso()) continue;
    ++found;
    q.push_back({Ray{o, r.vec().normalized()}, 0, inf});
  }
}

// From the scalar hits: grazing rays (perpendicular to the normal, just outside or inside the
// hit point) and shadow packets (one direction, origins just off the surface).
void add_grazing_and_shadow_rays(const SurfaceIntersector& isect, Rng& r, std::vector<RayQuery>& q) {
  const Vec3 light = r.vec().normalized();
  const size_t n = q.size();
  for (size_t k = 0; k < n; k += 2) {
    const auto hit = isect.intersect(q[k].ray, q[k].t_max, {q[k].t_min});
    if (!hit) continue;
    const Vec3 side = hit->normal.cross(r.vec()).normalized();
    const Vec3 near = hit->point + (r.pick(2) ? 1 : -1) * 1e-4 * hit->normal;
    q.push_back({Ray{near - side, side}, 0, inf});
    q.push_back({Ray{hit->point + 1e-4 * isect.scene_size() * hit->normal, light}, 0, inf});
  }
}

std::vector<RayQuery> all_queries(const Field& field, const SurfaceIntersector& isect, unsigned seed) {
  Rng r(seed);
  std::vector<RayQuery> q;
  add_camera_tiles(r, q);
  add_random_rays(field, r, q);
  add_grazing_and_shadow_rays(isect, r, q);
  q.push_back({Ray{Vec3(9, 9, 9), Vec3::UnitX()}, 0, inf});  // misses the field's box
  q.push_back({Ray{Vec3(0, 0, 0), Vec3::UnitX()}, 2, 1});    // empty range
  return q;
}

// The scalar answers: the reference.
struct Scalar {
  std::vector<std::optional<RayHit>> hits;
  std::vector<long long> counts;
  Scalar(const SurfaceIntersector& isect, const std::vector<RayQuery>& q, bool any_hit) : counts(q.size(), 0) {
    for (size_t k = 0; k < q.size(); ++k) hits.push_back(isect.intersect(q[k].ray, q[k].t_max, {q[k].t_min, any_hit, &counts[k]}));
  }
};

// Batches of `size` against the scalar answers, every number compared exactly.
void expect_same(const SurfaceIntersector& isect, const std::vector<RayQuery>& q, const Scalar& ref, size_t size, bool any_hit,
                 const std::string& what) {
  for (size_t first = 0; first < q.size(); first += size) {
    const std::span<const RayQuery> batch = std::span(q).subspan(first, std::min(size, q.size() - first));
    std::vector<std::optional<RayHit>> out(batch.size(), RayHit{});  // not nullopt: misses must be written
    std::vector<long long> counts(batch.size(), -1);
    const long long total = isect.intersect(batch, out, any_hit, counts);
    long long expected_total = 0;
    for (size_t k = 0; k < batch.size(); ++k) {
      const std::optional<RayHit>& hit = ref.hits[first + k];
      const std::string at = what + ", ray " + std::to_string(first + k);
      expected_total += ref.counts[first + k];
      ASSERT_EQ(counts[k], ref.counts[first + k]) << at;
      ASSERT_EQ(out[k].has_value(), hit.has_value()) << at;
      if (!hit) continue;
      EXPECT_EQ(out[k]->t, hit->t) << at;
      for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(out[k]->point[c], hit->point[c]) << at;
        EXPECT_EQ(out[k]->normal[c], hit->normal[c]) << at;
      }
      EXPECT_EQ(out[k]->entering, hit->entering) << at;
    }
    EXPECT_EQ(total, expected_total) << what;
  }
}

// The rays exercise every branch: hits, misses, exits from inside, refined normals.
void expect_variety(const std::vector<RayQuery>& q, const Scalar& ref, bool any_hit, const std::string& what) {
  int hits = 0, misses = 0, exits = 0, refined = 0;
  for (size_t k = 0; k < q.size(); ++k) {
    const auto& hit = ref.hits[k];
    misses += hit ? 0 : 1;
    if (!hit) continue;
    ++hits;
    exits += hit->entering ? 0 : 1;
    refined += hit->normal != -q[k].ray.direction ? 1 : 0;
  }
  EXPECT_GT(hits, 100) << what;
  EXPECT_GT(misses, 50) << what;
  EXPECT_GT(exits, 20) << what;
  EXPECT_EQ(refined > hits / 2, !any_hit) << what;
}

// Each scene, with and without the model's tree bounds, any_hit off and on, every batch size.
void check_scenes(const std::vector<Node>& models) {
  for (size_t s = 0; s < models.size(); ++s) {
    const Field field(models[s], 0.5);
    for (const bool tree : {false, true}) {
      const SurfaceIntersector isect(field, tree ? &models[s] : nullptr);
      const std::vector<RayQuery> q = all_queries(field, isect, unsigned(100 + s));
      for (const bool any_hit : {false, true}) {
        const std::string what = "scene " + std::to_string(s) + (tree ? " (tree)" : "") + (any_hit ? ", any hit" : "");
        const Scalar ref(isect, q, any_hit);
        expect_variety(q, ref, any_hit, what);
        for (const size_t size : {1, 7, 64, 1000}) {
          expect_same(isect, q, ref, size, any_hit, what + ", batch " + std::to_string(size));
          if (::testing::Test::HasFatalFailure()) return;
        }
      }
    }
  }
}

}  // namespace

TEST(IntersectBatch, FlatBlendsSameBitsAsScalarQueries) { check_scenes(flat_scenes()); }
TEST(IntersectBatch, TreesSameBitsAsScalarQueries) { check_scenes(tree_scenes()); }

// The one-ray path of the batch (a batch of one) and an empty batch; mismatched spans throw.
TEST(IntersectBatch, EdgeCases) {
  const Node model = primitive(PointSkeleton{Vec3::Zero(), 1});
  const Field field(model, 0.5);
  const SurfaceIntersector isect(field);
  std::vector<std::optional<RayHit>> none;
  EXPECT_EQ(isect.intersect(std::span<const RayQuery>{}, none), 0);
  const RayQuery q{Ray{Vec3(-3, 0, 0), Vec3::UnitX()}, 0, inf};
  std::vector<std::optional<RayHit>> out(1);
  long long count = 0;
  const auto hit = isect.intersect(q.ray, q.t_max, {0, false, &count});
  ASSERT_TRUE(hit);
  EXPECT_EQ(isect.intersect(std::span(&q, 1), out), count);
  ASSERT_TRUE(out[0]);
  EXPECT_EQ(out[0]->t, hit->t);
  EXPECT_THROW(isect.intersect(std::span(&q, 1), none), std::invalid_argument);
  std::vector<long long> two(2);
  EXPECT_THROW(isect.intersect(std::span(&q, 1), out, false, two), std::invalid_argument);
}

namespace {

// A corner of the box, at random.
Vec3 corner(const Aabb& box, Rng& r) {
  return Vec3(r.pick(2) ? box.min.x() : box.max.x(), r.pick(2) ? box.min.y() : box.max.y(), r.pick(2) ? box.min.z() : box.max.z());
}

// Rays of one packet: a common origin (a camera tile), a common direction (a shadow packet), or
// anything; with `edges`, some aimed exactly at a corner of `box` (the rounding edge case) and
// some directions with exact zeros.
std::vector<RayQuery> random_packet(const Aabb& box, raytrace_detail::PacketBounds& bounds, Rng& r, int kind, bool edges) {
  std::vector<RayQuery> rays;
  const Vec3 eye = r.vec(3), dir = r.vec().normalized();
  for (int k = 0; k < 64; ++k) {
    Vec3 o = kind == 0 ? eye : r.vec(3), d = kind == 1 ? dir : (dir + r.vec(kind == 0 ? 0.05 : 1)).normalized();
    if (edges && r.pick(8) == 0) d[r.pick(3)] = 0;
    if (d.squaredNorm() == 0) d = Vec3::UnitX();
    if (edges && r.pick(4) == 0) {
      if (kind == 1) o = corner(box, r) - r(0.5, 3) * d;
      else d = (corner(box, r) - o).normalized();
    }
    const double lo = r.pick(2) ? 0.0 : r(0, 2), hi = r.pick(2) ? inf : r(2, 6);
    rays.push_back({Ray{o, d}, lo, hi});
    bounds.add(rays.back().ray, lo, hi);
  }
  return rays;
}

}  // namespace

// may_hit never rejects a box that clip_box lets some ray of the packet meet (it is what keeps
// the culled spans identical), and it does reject most far-away boxes of coherent packets.
TEST(IntersectBatch, PacketCullingIsConservative) {
  Rng r(5);
  int rejected_coherent = 0, boxes_coherent = 0, touched = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    const int kind = trial % 3;
    const bool edges = trial % 2 == 0;
    Aabb box;
    box.extend(r.vec(3));
    box.extend(box.min + r.vec(1).cwiseAbs());
    if (trial % 7 == 0) box.max = box.min;  // a degenerate box: a point
    raytrace_detail::PacketBounds bounds;
    const std::vector<RayQuery> rays = random_packet(box, bounds, r, kind, edges);
    bool any = false;
    for (const RayQuery& q : rays) {
      double lo = q.t_min, hi = q.t_max;
      any = any || raytrace_detail::clip_box(box, q.ray, lo, hi);
    }
    const bool kept = raytrace_detail::may_hit(box, bounds);
    if (any) {
      ASSERT_TRUE(kept) << "trial " << trial;
    }
    touched += any ? 1 : 0;
    if (kind == 0 && !edges) {
      ++boxes_coherent;
      rejected_coherent += kept ? 0 : 1;
    }
  }
  EXPECT_GT(touched, 1000);
  EXPECT_GT(rejected_coherent, boxes_coherent / 2);
  // A box touched by a ray exactly at a face, through an axis with zero direction.
  raytrace_detail::PacketBounds grazing;
  const Ray along{Vec3(0, 1, 0), Vec3::UnitX()};
  grazing.add(along, 0, inf);
  const Aabb face{Vec3(2, 1, -1), Vec3(3, 2, 1)};
  double lo = 0, hi = inf;
  ASSERT_TRUE(raytrace_detail::clip_box(face, along, lo, hi));
  EXPECT_TRUE(raytrace_detail::may_hit(face, grazing));
  EXPECT_FALSE(raytrace_detail::may_hit(Aabb{Vec3(-3, 1, -1), Vec3(-2, 2, 1)}, grazing));  // behind the origin
  EXPECT_FALSE(raytrace_detail::may_hit(Aabb{}, grazing));
}

// Polygonizer, mesh measures and OBJ/PLY export.
#include "model_builders.hpp"
#include "blobtex/mesh.hpp"
#include "blobtex/output.hpp"
#include "mesh/cube_table.hpp"
#include "mesh/fans.hpp"
#include "scratch_dir.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

using namespace blobtex;
using namespace blobtex::test_models;
namespace fs = std::filesystem;

namespace {

constexpr double kPi = std::numbers::pi;

Node point(const Vec3& c, double radius) { return primitive(PointSkeleton{c, radius}); }

// q with wyvill k(q) = 0.5, by bisection on the formula of DESIGN §2.
double wyvill_half_q() {
  const auto k = [](double q) { return 1 - 4.0 / 9 * std::pow(q, 6) + 17.0 / 9 * std::pow(q, 4) - 22.0 / 9 * q * q; };
  double lo = 0, hi = 1;
  for (int i = 0; i < 200; ++i) (k(0.5 * (lo + hi)) > 0.5 ? lo : hi) = 0.5 * (lo + hi);
  return 0.5 * (lo + hi);
}

TriangleMesh mesh_of(const Field& field, int resolution, PolygonizeStats* stats = nullptr) {
  PolygonizeSettings s;
  s.resolution = resolution;
  return polygonize(field, s, stats);
}

// Every triangle has three distinct vertices and (but for `flips_allowed`, a fraction) winds
// the way its vertex normals point; positions are finite and normals unit.
void expect_clean(const TriangleMesh& mesh, double flips_allowed = 0) {
  size_t flipped = 0;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    ASSERT_TRUE(t[0] != t[1] && t[1] != t[2] && t[2] != t[0]);
    const Vec3 n = (mesh.positions[t[1]] - mesh.positions[t[0]]).cross(mesh.positions[t[2]] - mesh.positions[t[0]]);
    flipped += n.dot(mesh.normals[t[0]] + mesh.normals[t[1]] + mesh.normals[t[2]]) < 0;
  }
  EXPECT_LE(double(flipped), flips_allowed * double(mesh.triangles.size()));
  for (size_t v = 0; v < mesh.positions.size(); ++v) {
    ASSERT_TRUE(mesh.positions[v].allFinite());
    ASSERT_NEAR(mesh.normals[v].norm(), 1, 1e-9);
  }
}

void expect_closed(const MeshMeasures& m) {
  EXPECT_GT(m.triangles, 0);
  EXPECT_EQ(m.boundary_edges, 0);
  EXPECT_EQ(m.nonmanifold_edges, 0);
  EXPECT_EQ(2 * m.edges, 3 * m.triangles);  // every edge in exactly two triangles
}

const fs::path& temp_dir() { return blobtex::test::scratch_dir("blobtex_test_mesh_"); }

}  // namespace

TEST(CubeTable, LoopsUseEveryCrossedEdgeOnceAndCloseOverFaces) {
  using namespace mesh_detail;
  const auto faces_of = [](int e) {
    const CubeEdge& edge = cube_edges()[e];
    int mask = 0;
    for (int d = 0; d < 3; ++d)
      if (d != edge.axis) mask |= 1 << (2 * d + (edge.corner0 >> d & 1));
    return mask;
  };
  int centre_loops = 0;
  for (int config = 0; config < 256; ++config)
    for (int joined = 0; joined < 64; ++joined) {
      const CubeCase& cc = cube_case(config, joined);
      int used = 0, total = 0;
      for (int l = 0; l < cc.loop_count; ++l) {
        const int m = cc.loop_length[l];
        ASSERT_GE(m, 3);
        for (int v = 0; v < m; ++v) {
          const int e = cc.edges[total + v], next = cc.edges[total + (v + 1) % m];
          ASSERT_FALSE(used >> e & 1);
          used |= 1 << e;
          ASSERT_TRUE(faces_of(e) & faces_of(next)) << "consecutive loop vertices share a face";
        }
        if (cc.apex_mask[l] == 0) ++centre_loops;
        total += m;
      }
      int crossed = 0;
      for (int e = 0; e < 12; ++e) {
        const CubeEdge& edge = cube_edges()[e];
        if ((config >> edge.corner0 & 1) != (config >> edge.corner1 & 1)) crossed |= 1 << e;
      }
      ASSERT_EQ(used, crossed) << "config " << config;
    }
  EXPECT_GT(centre_loops, 0);  // tunnels through joined faces need a centre vertex
  EXPECT_EQ(cube_case(1, 0).loop_count, 1);
  EXPECT_EQ(cube_case(0b10000001, 0).loop_count, 2);  // opposite corners: two triangles
}

namespace {

// The qualities of fan a's triangles over the loop g[0 … m−1], ascending, by the unsquared
// formula 2√3 |(b − a)×(c − a)| / (|ab|² + |bc|² + |ca|²).
std::vector<double> fan_qualities(const std::vector<Vec3>& g, int a) {
  const int m = static_cast<int>(g.size());
  std::vector<double> q;
  for (int t = 1; t + 1 < m; ++t) {
    const Vec3 &p = g[a], &u = g[(a + t) % m], &w = g[(a + t + 1) % m];
    const double l2 = (u - p).squaredNorm() + (w - u).squaredNorm() + (p - w).squaredNorm();
    q.push_back(2 * std::sqrt(3.0) * (u - p).cross(w - p).norm() / l2);
  }
  std::sort(q.begin(), q.end());
  return q;
}

// A random non-empty set of allowed apexes for an m-gon, as the cube table makes them: in a
// quad, a diagonal allows both of its fans.
unsigned random_apex_mask(std::mt19937& rng, int m) {
  unsigned mask = std::uniform_int_distribution<unsigned>(1, (1u << m) - 1)(rng);
  if (m == 4) {
    const unsigned diagonals = (mask | mask >> 2) & 0b11;
    mask = diagonals | diagonals << 2;
  }
  return mask;
}

}  // namespace

TEST(Fans, TheChosenFanHasTheBestWorstTriangle) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 4000; ++trial) {
    const int m = 4 + trial % 9;  // 4 … 12
    std::vector<Vec3> g;
    for (int v = 0; v < m; ++v) {  // a wobbly loop, as a cell's vertex loop is
      const double angle = 2 * kPi * v / m + 0.4 * u(rng);
      g.emplace_back(std::cos(angle), std::sin(angle), 0.5 * u(rng));
    }
    const unsigned mask = random_apex_mask(rng, m);
    const int chosen = mesh_detail::best_fan(g.data(), m, mask);
    ASSERT_TRUE(mask >> chosen & 1) << "trial " << trial;
    double best_worst = 0;
    for (int a = 0; a < m; ++a)
      if (mask >> a & 1) best_worst = std::max(best_worst, fan_qualities(g, a).front());
    ASSERT_GE(fan_qualities(g, chosen).front(), best_worst * (1 - 1e-12)) << "trial " << trial << ", m " << m;
  }
}

// Fans 2 and 4 of a pentagon share the ear at vertex 3. Made thin, it is both fans' worst
// triangle, and their second worst must decide (not the rounding of the shared ear).
TEST(Fans, ASharedWorstEarLeavesTheChoiceToTheSecondWorst) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  int decided_by_the_second = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    std::vector<Vec3> g;
    for (int v = 0; v < 5; ++v) {
      const double angle = 2 * kPi * v / 5 + 0.3 * u(rng);
      g.emplace_back(std::cos(angle), std::sin(angle), 0.3 * u(rng));
    }
    g[3] = 0.5 * (g[2] + g[4]) + 0.02 * Vec3(u(rng), u(rng), u(rng));  // a thin ear at 3
    const std::vector<double> q2 = fan_qualities(g, 2), q4 = fan_qualities(g, 4);
    const int chosen = mesh_detail::best_fan(g.data(), 5, 1u << 2 | 1u << 4);
    ASSERT_TRUE(chosen == 2 || chosen == 4);
    ASSERT_NEAR(q2.front(), q4.front(), 1e-12);  // the same ear
    if (std::abs(q2[1] - q4[1]) < 1e-9) continue;
    ++decided_by_the_second;
    EXPECT_EQ(chosen, q2[1] > q4[1] ? 2 : 4) << "trial " << trial << ": second worst " << q2[1] << " against " << q4[1];
  }
  EXPECT_GT(decided_by_the_second, 1900);
}

// On integer corners every triangle's measure n²/l2² is an exact fraction, so ties are exact:
// the chosen fan must be the lexicographic best by (worst, second worst) measure, the lowest
// apex on a full tie, for quads (the two diagonals) and longer loops alike.
TEST(Fans, OnIntegerLoopsTheWorstThenTheSecondWorstDecide) {
  struct Ratio {
    long long num, den;  // den > 0
    bool operator<(const Ratio& o) const { return num * o.den < o.num * den; }
    bool operator==(const Ratio& o) const { return num * o.den == o.num * den; }
  };
  const auto measure = [](const Eigen::Vector3i& a, const Eigen::Vector3i& b, const Eigen::Vector3i& c) {
    const Eigen::Vector3i u = b - a, v = c - a, w = c - b;
    const long long l2 = u.squaredNorm() + v.squaredNorm() + w.squaredNorm();
    return l2 > 0 ? Ratio{u.cross(v).squaredNorm(), l2 * l2} : Ratio{0, 1};
  };
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> coord(0, 3);
  int ties_of_the_worst = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    const int m = 4 + trial % 4;
    std::vector<Eigen::Vector3i> corners;
    std::vector<Vec3> g;
    for (int v = 0; v < m; ++v) {
      corners.emplace_back(coord(rng), coord(rng), coord(rng));
      g.push_back(corners.back().cast<double>());
    }
    const unsigned mask = random_apex_mask(rng, m);
    int expected = -1;
    std::array<Ratio, 2> best{};
    for (int a = 0; a < m; ++a) {
      if (!(mask >> a & 1)) continue;
      std::vector<Ratio> q;
      for (int t = 1; t + 1 < m; ++t) q.push_back(measure(corners[a], corners[(a + t) % m], corners[(a + t + 1) % m]));
      std::sort(q.begin(), q.end());
      const std::array<Ratio, 2> key{q[0], q[1 % q.size()]};
      if (expected >= 0 && key[0] == best[0]) ++ties_of_the_worst;
      if (expected < 0 || best[0] < key[0] || (key[0] == best[0] && best[1] < key[1])) expected = a, best = key;
    }
    ASSERT_EQ(mesh_detail::best_fan(g.data(), m, mask), expected) << "trial " << trial << ", m " << m << ", mask " << mask;
  }
  EXPECT_GT(ties_of_the_worst, 1000);
}

TEST(Measure, Tetrahedron) {
  TriangleMesh t;
  t.positions = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1)};
  t.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  const MeshMeasures m = measure(t);
  EXPECT_EQ(m.vertices, 4);
  EXPECT_EQ(m.edges, 6);
  EXPECT_EQ(m.triangles, 4);
  EXPECT_EQ(m.euler_characteristic, 2);
  EXPECT_EQ(m.components, 1);
  expect_closed(m);
  EXPECT_NEAR(m.volume, 1.0 / 6, 1e-15);
  EXPECT_NEAR(m.area, 1.5 + std::sqrt(3.0) / 2, 1e-14);
  std::swap(t.triangles[0][1], t.triangles[0][2]);  // flip one face: still closed, no longer oriented
  EXPECT_LT(measure(t).volume, 1.0 / 6);
}

TEST(Measure, BoundaryNonManifoldAndComponents) {
  TriangleMesh t;
  t.positions = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, -1, 0), Vec3(0, 0, 1), Vec3(5, 5, 5)};
  t.triangles = {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}};  // three triangles on edge 0–1; vertex 5 isolated
  const MeshMeasures m = measure(t);
  EXPECT_EQ(m.edges, 7);
  EXPECT_EQ(m.nonmanifold_edges, 1);
  EXPECT_EQ(m.boundary_edges, 6);
  EXPECT_EQ(m.components, 1);
  EXPECT_EQ(m.euler_characteristic, 6 - 7 + 3);
  EXPECT_EQ(count_boundary_edges(t), 6);
  t.triangles.push_back({5, 5, 5});  // degenerate triangle: no edges, but a component
  EXPECT_EQ(measure(t).components, 2);
  t.triangles.push_back({2, 2, 4});  // degenerate: its edge 2–4 twice (so not on the boundary), 2–2 none
  EXPECT_EQ(measure(t).boundary_edges, 6);
  EXPECT_EQ(measure(t).edges, 8);
  EXPECT_EQ(count_boundary_edges(t), 6);
  t.triangles.push_back({0, 1, 9});
  EXPECT_THROW(measure(t), std::invalid_argument);
}

// The boundary count alone agrees with measure()'s on a big mesh, whose edges are sorted in
// parallel: a sphere cut open by bounds through its middle.
TEST(Measure, BoundaryCountOfAnOpenSphere) {
  const Field field(point(Vec3(0, 0, 0), 1.0), 0.5);
  PolygonizeSettings s;
  s.resolution = 96;
  s.bounds = Aabb{Vec3(-1.2, -1.2, -1.2), Vec3(1.2, 1.2, 0.013)};
  const TriangleMesh open = polygonize(field, s);
  const MeshMeasures m = measure(open);
  EXPECT_GT(m.boundary_edges, 100);  // the rim of the cut
  EXPECT_EQ(count_boundary_edges(open), m.boundary_edges);
  EXPECT_EQ(count_boundary_edges(mesh_of(field, 48, nullptr)), 0);
}

TEST(Polygonize, LoneWyvillPointIsAnAccurateSphere) {
  const Node node = point(Vec3(0.1, -0.2, 0.3), 1.0);
  const Field field(node, 0.5);
  PolygonizeStats stats;
  const TriangleMesh mesh = mesh_of(field, 64, &stats);
  const MeshMeasures m = measure(mesh);
  expect_closed(m);
  EXPECT_EQ(m.euler_characteristic, 2);
  EXPECT_EQ(m.components, 1);
  expect_clean(mesh);
  const double r = wyvill_half_q();
  EXPECT_NEAR(r, 0.5, 1e-12);
  EXPECT_NEAR(m.area / (4 * kPi * r * r), 1, 0.01);
  EXPECT_NEAR(m.volume / (4.0 / 3 * kPi * r * r * r), 1, 0.01);
  ASSERT_EQ(mesh.normals.size(), mesh.positions.size());
  for (size_t v = 0; v < mesh.positions.size(); ++v) {
    const FieldSample s = field.sample(mesh.positions[v]);
    ASSERT_LT(std::abs(s.value - 0.5) / s.gradient.norm(), 1e-6);
    const Vec3 radial = (mesh.positions[v] - Vec3(0.1, -0.2, 0.3)).normalized();
    ASSERT_NEAR(mesh.normals[v].norm(), 1, 1e-12);
    ASSERT_LT((mesh.normals[v] - radial).norm(), 1e-6);
  }
  EXPECT_EQ(stats.cells_total, 64LL * 64 * 64);  // default bounds: a cube, padded inside the count
  EXPECT_GT(stats.cells_visited, 0);
  EXPECT_GE(stats.field_evaluations, stats.cells_visited);
  EXPECT_GE(stats.seconds, 0);
}

// The default bounds scale with the model: a point 1e-10 across (found by fuzzing) is meshed as
// finely as one of radius 1, not as the octahedron of a grid one cell across it, which an
// absolute pad on its bounds made it.
TEST(Polygonize, ATinyPointIsMeshedAsFinelyAsALargeOne) {
  const TriangleMesh large = mesh_of(Field(point(Vec3(0.3, 0, 0), 1.0), 0.5), 24);
  const double s = 1e-10;
  const TriangleMesh tiny = mesh_of(Field(point(Vec3(0.3 * s, 0, 0), s), 0.5), 24);
  EXPECT_EQ(tiny.positions.size(), large.positions.size());
  const MeshMeasures m = measure(tiny);
  expect_closed(m);
  const double r = wyvill_half_q() * s;
  EXPECT_NEAR(m.volume / (4.0 / 3 * kPi * r * r * r), 1, 0.05);
}

TEST(Polygonize, RingIsATorus) {
  const Node node = primitive(RingSkeleton{Vec3::Zero(), Vec3(0, 0.6, 0.8), 1.0, 0.5});
  const Field field(node, 0.5);
  const MeshMeasures m = measure(mesh_of(field, 64));
  expect_closed(m);
  EXPECT_EQ(m.euler_characteristic, 0);
  EXPECT_EQ(m.components, 1);
  const double tube = 0.25, major = 1.0;  // wyvill: surface where d = R / 2
  EXPECT_NEAR(m.volume / (2 * kPi * kPi * major * tube * tube), 1, 0.02);
}

TEST(Polygonize, TwoFarPointsAreTwoSpheres) {
  const Node node = op(NodeKind::blend, {point(Vec3(-3, 0, 0), 1), point(Vec3(3, 1, 0), 1)});
  const Field field(node, 0.5);
  const MeshMeasures m = measure(mesh_of(field, 96));
  expect_closed(m);
  EXPECT_EQ(m.components, 2);
  EXPECT_EQ(m.euler_characteristic, 4);
  EXPECT_NEAR(m.volume / (2 * 4.0 / 3 * kPi * 0.125), 1, 0.02);
}

TEST(Polygonize, SegmentIsACapsule) {
  const Node node = primitive(SegmentSkeleton{Vec3(-1, 0, 0), Vec3(1, 0.5, 0), 0.8, 0.8});
  const Field field(node, 0.5);
  const MeshMeasures m = measure(mesh_of(field, 96));
  expect_closed(m);
  EXPECT_EQ(m.euler_characteristic, 2);
  const double r = 0.4, length = std::sqrt(4.25);
  EXPECT_NEAR(m.volume / (kPi * r * r * length + 4.0 / 3 * kPi * r * r * r), 1, 0.02);
  EXPECT_NEAR(m.area / (2 * kPi * r * length + 4 * kPi * r * r), 1, 0.02);
}

TEST(Polygonize, IntersectionIsALens) {
  const double d = 0.5, r = 0.5;  // spheres of radius r, centres d apart
  const Node node = op(NodeKind::intersection, {point(Vec3(0, 0, 0), 1), point(Vec3(d, 0, 0), 1)});
  const Field field(node, 0.5);
  const MeshMeasures m = measure(mesh_of(field, 80));
  expect_closed(m);
  EXPECT_EQ(m.euler_characteristic, 2);
  EXPECT_NEAR(m.volume / (kPi * (4 * r + d) * (2 * r - d) * (2 * r - d) / 12), 1, 0.03);
}

TEST(Polygonize, UnionAndRicciOfOverlappingPointsAreOneClosedSurface) {
  for (NodeKind kind : {NodeKind::union_, NodeKind::ricci, NodeKind::blend}) {
    const Node node = op(kind, {point(Vec3(0, 0, 0), 1), point(Vec3(0.6, 0.2, 0), 0.9)});
    const Field field(node, 0.5);
    const TriangleMesh mesh = mesh_of(field, 64);
    const MeshMeasures m = measure(mesh);
    expect_closed(m);
    expect_clean(mesh);
    EXPECT_EQ(m.euler_characteristic, 2);
    EXPECT_EQ(m.components, 1);
    EXPECT_GT(m.volume, 4.0 / 3 * kPi * 0.125);  // more than the larger ball alone
  }
}

// Explicit bounds that cut the surface leave it open along the cut (no capping).
TEST(Polygonize, BoundsCuttingTheSurfaceLeaveItOpen) {
  const Node node = point(Vec3::Zero(), 1);
  const Field field(node, 0.5);
  PolygonizeSettings s;
  s.resolution = 32;
  s.bounds = Aabb{Vec3(-1, -1, 0), Vec3(1, 1, 1)};  // the upper half of the sphere
  const TriangleMesh mesh = polygonize(field, s);
  const MeshMeasures m = measure(mesh);
  EXPECT_GT(m.boundary_edges, 0);
  EXPECT_EQ(m.nonmanifold_edges, 0);
  EXPECT_EQ(m.euler_characteristic, 1);  // a disc
  EXPECT_NEAR(m.area / (2 * kPi * 0.25), 1, 0.03);
}

TEST(Polygonize, DifferenceBitesAndHollows) {
  const Node bite = op(NodeKind::difference, {point(Vec3::Zero(), 1), point(Vec3(0.5, 0, 0), 0.6)});
  const Field bite_field(bite, 0.5);
  const MeshMeasures b = measure(mesh_of(bite_field, 64));
  expect_closed(b);
  EXPECT_EQ(b.euler_characteristic, 2);
  EXPECT_EQ(b.components, 1);
  // A small ball removed from inside a big one: an outer and an inward-facing inner sphere.
  const Node hollow = op(NodeKind::difference, {point(Vec3::Zero(), 2), point(Vec3(0.1, 0, 0), 0.8)});
  const Field hollow_field(hollow, 0.5);
  const MeshMeasures h = measure(mesh_of(hollow_field, 96));
  expect_closed(h);
  EXPECT_EQ(h.components, 2);
  EXPECT_EQ(h.euler_characteristic, 4);
  EXPECT_NEAR(h.volume / (4.0 / 3 * kPi * (1 - 0.4 * 0.4 * 0.4)), 1, 0.015);
}

TEST(Polygonize, ManySmallBlobsAtCoarseResolutionStayManifold) {
  for (unsigned seed : {1u, 2u, 3u, 4u, 5u, 6u}) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0, 1);
    Node node = op(NodeKind::blend, {});
    for (int i = 0; i < 30; ++i) node.children.push_back(point(Vec3(u(rng), u(rng), u(rng)), 0.3));
    const Field field(node, 0.5);
    for (int resolution : {9, 13, 24}) {
      const TriangleMesh mesh = mesh_of(field, resolution);
      const MeshMeasures m = measure(mesh);
      SCOPED_TRACE("seed " + std::to_string(seed) + " resolution " + std::to_string(resolution));
      expect_closed(m);
      expect_clean(mesh, 0.03);  // blobs of a cell or two: plain MC folds a few triangles there
      EXPECT_EQ(m.euler_characteristic % 2, 0);
      EXPECT_GT(m.volume, 0);
    }
  }
}

TEST(Polygonize, SameMeshWhateverTheThreads) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  Node node = op(NodeKind::blend, {});
  for (int i = 0; i < 40; ++i) node.children.push_back(point(Vec3(u(rng), u(rng), u(rng)), 0.4));
  const Field field(node, 0.5);
  const TriangleMesh many = mesh_of(field, 100);
  TriangleMesh one;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    one = mesh_of(field, 100);
  }
  ASSERT_GT(many.triangles.size(), 1000u);
  ASSERT_EQ(many.positions.size(), one.positions.size());
  ASSERT_EQ(many.triangles.size(), one.triangles.size());
  EXPECT_TRUE(many.positions == one.positions);
  EXPECT_TRUE(many.normals == one.normals);
  EXPECT_TRUE(many.triangles == one.triangles);
  expect_closed(measure(many));
  expect_clean(many);
}

TEST(Polygonize, WorkFollowsTheSurface) {
  const Node node = op(NodeKind::blend, {point(Vec3(-9, -9, -9), 0.5), point(Vec3(9, 9, 9), 0.5)});
  const Field field(node, 0.5);
  PolygonizeSettings s;
  s.resolution = 256;
  s.bounds = Aabb{Vec3::Constant(-10), Vec3::Constant(10)};
  PolygonizeStats stats;
  const MeshMeasures m = measure(polygonize(field, s, &stats));
  EXPECT_EQ(stats.cells_total, 256LL * 256 * 256);
  EXPECT_LT(stats.cells_visited, stats.cells_total / 20);
  EXPECT_LT(stats.field_evaluations, stats.cells_total / 20);
  expect_closed(m);
  EXPECT_EQ(m.euler_characteristic, 4);
}

TEST(Polygonize, ExplicitBoundsGiveCubicCells) {
  const Node node = point(Vec3(1, 0.5, 0.25), 0.8);
  const Field field(node, 0.5);
  PolygonizeSettings s;
  s.resolution = 40;
  s.bounds = Aabb{Vec3(0, 0, 0), Vec3(2, 1, 0.5)};
  PolygonizeStats stats;
  polygonize(field, s, &stats);
  EXPECT_EQ(stats.cells_total, 40LL * 20 * 10);
}

// Blocks are 16³ cells and look up the vertices of shared edges from the blocks that own them,
// which keep only the edges on their low faces. A sphere on the corner where eight blocks meet,
// then on a seam line and on a seam plane, puts edges of every axis on every kind of seam: each
// mesh must be one closed sphere (a missing shared vertex throws, a duplicated one opens it).
TEST(Polygonize, SurfacesAcrossBlockSeamsAreClosed) {
  for (const Vec3& centre : {Vec3(0, 0, 0), Vec3(0.013, 0, 0), Vec3(0.013, -0.021, 0), Vec3(0.4, 0.3, 0.2)}) {
    const Node node = point(centre, 1.0);
    const Field field(node, 0.5);
    PolygonizeSettings s;
    s.resolution = 32;  // cells of 1/16: the block boundaries at cell 16 are the planes x, y, z = 0
    s.bounds = Aabb{Vec3::Constant(-1), Vec3::Constant(1)};
    const TriangleMesh mesh = polygonize(field, s);
    const MeshMeasures m = measure(mesh);
    expect_closed(m);
    EXPECT_EQ(m.euler_characteristic, 2) << centre.transpose();
    EXPECT_EQ(m.components, 1) << centre.transpose();
    expect_clean(mesh);
  }
}

TEST(Polygonize, ProgressCancellationAndBadInput) {
  const Node node = point(Vec3::Zero(), 1);
  const Field field(node, 0.5);
  PolygonizeSettings s;
  s.resolution = 48;
  std::atomic<int> calls{0};
  std::atomic<bool> saw_end{false};
  s.progress.report = [&](double f) {
    ++calls;
    if (f == 1.0) saw_end = true;
    EXPECT_GE(f, 0);
    EXPECT_LE(f, 1);
  };
  polygonize(field, s);
  EXPECT_GT(calls.load(), 2);
  EXPECT_TRUE(saw_end.load());
  std::atomic<bool> cancel{true};
  s.progress.cancel = &cancel;
  EXPECT_THROW(polygonize(field, s), Cancelled);
  s.progress.cancel = nullptr;
  s.resolution = 0;
  EXPECT_THROW(polygonize(field, s), InputError);
  s.resolution = 16;
  s.bounds = Aabb{Vec3::Constant(5), Vec3::Constant(6)};  // far from the blob: nothing there
  PolygonizeStats stats;
  EXPECT_TRUE(polygonize(field, s, &stats).triangles.empty());
  EXPECT_EQ(stats.cells_visited, 0);
}

TEST(Polygonize, NoNewtonStepsStillClosed) {
  const Node node = point(Vec3::Zero(), 1);
  const Field field(node, 0.5);
  PolygonizeSettings s;
  s.resolution = 32;
  s.newton_steps = 0;
  const TriangleMesh mesh = polygonize(field, s);
  expect_closed(measure(mesh));
  for (const Vec3& p : mesh.positions) ASSERT_NEAR(p.norm(), 0.5, 1e-3);  // edge roots only
}

namespace {
TriangleMesh small_mesh(bool uvs) {
  const Node node = point(Vec3(0.25, 0, 0), 1);
  const Field field(node, 0.5);
  TriangleMesh mesh = mesh_of(field, 12);
  if (uvs)
    for (const Vec3& p : mesh.positions) mesh.uvs.emplace_back(p.x() + 0.5, p.y() * 0.25);
  return mesh;
}

std::string read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}
}  // namespace

TEST(MeshIo, ObjRoundTrip) {
  for (bool uvs : {false, true}) {
    const TriangleMesh mesh = small_mesh(uvs);
    const fs::path file = temp_dir() / (uvs ? "uv.obj" : "plain.obj");
    write_obj(mesh, file, uvs ? std::optional<fs::path>("/some/where/skin.mtl") : std::nullopt);
    std::istringstream in(read_all(file));
    std::string line, tag;
    size_t v = 0, vn = 0, vt = 0, f = 0, mtllib = 0, usemtl = 0;
    while (std::getline(in, line)) {
      std::istringstream ls(line);
      ls >> tag;
      if (tag == "v") {
        Vec3 p;
        ls >> p.x() >> p.y() >> p.z();
        ASSERT_LT((p - mesh.positions[v]).norm(), 1e-6);
        ++v;
      } else if (tag == "vn") ++vn;
      else if (tag == "vt") ++vt;
      else if (tag == "mtllib") { ++mtllib; EXPECT_EQ(line, "mtllib skin.mtl"); }
      else if (tag == "usemtl") { ++usemtl; EXPECT_EQ(line, "usemtl blobtex"); }
      else if (tag == "f") {
        const Eigen::Vector3i& t = mesh.triangles[f];
        std::ostringstream want;
        want << "f";
        for (int c = 0; c < 3; ++c) want << ' ' << t[c] + 1 << (uvs ? "/" : "//") << (uvs ? std::to_string(t[c] + 1) + "/" : "") << t[c] + 1;
        ASSERT_EQ(line, want.str());
        ++f;
      }
    }
    EXPECT_EQ(v, mesh.positions.size());
    EXPECT_EQ(vn, mesh.normals.size());
    EXPECT_EQ(vt, uvs ? mesh.positions.size() : 0u);
    EXPECT_EQ(f, mesh.triangles.size());
    EXPECT_EQ(mtllib, uvs ? 1u : 0u);
    EXPECT_EQ(usemtl, uvs ? 1u : 0u);
  }
}

TEST(MeshIo, PlyRoundTrip) {
  for (bool uvs : {false, true}) {
    const TriangleMesh mesh = small_mesh(uvs);
    const fs::path file = temp_dir() / "mesh.ply";
    write_ply(mesh, file);
    const std::string data = read_all(file);
    const size_t end = data.find("end_header\n");
    ASSERT_NE(end, std::string::npos);
    std::istringstream header(data.substr(0, end));
    std::string line;
    size_t vertices = 0, faces = 0, properties = 0;
    std::vector<std::string> names;
    std::getline(header, line);
    EXPECT_EQ(line, "ply");
    std::getline(header, line);
    EXPECT_EQ(line, "format binary_little_endian 1.0");
    while (std::getline(header, line)) {
      if (line.rfind("element vertex ", 0) == 0) vertices = std::stoul(line.substr(15));
      if (line.rfind("element face ", 0) == 0) faces = std::stoul(line.substr(13));
      if (line.rfind("property float ", 0) == 0) ++properties, names.push_back(line.substr(15));
    }
    EXPECT_EQ(vertices, mesh.positions.size());
    EXPECT_EQ(faces, mesh.triangles.size());
    // The uvs go under both names readers know: u v (VTK) and s t (Blender before 4.0).
    const std::vector<std::string> position_normal{"x", "y", "z", "nx", "ny", "nz"};
    std::vector<std::string> expected = position_normal;
    if (uvs) expected.insert(expected.end(), {"u", "v", "s", "t"});
    EXPECT_EQ(names, expected);
    const char* body = data.data() + end + 11;
    ASSERT_EQ(data.size() - (end + 11), vertices * properties * 4 + faces * 13);
    const auto f32 = [&](size_t offset) { float x; std::memcpy(&x, body + offset, 4); return x; };
    const size_t last = vertices - 1, stride = properties * 4;
    EXPECT_FLOAT_EQ(f32(last * stride + 4), float(mesh.positions[last].y()));
    EXPECT_FLOAT_EQ(f32(last * stride + 20), float(mesh.normals[last].z()));
    if (uvs)
      for (size_t v : {size_t(0), last}) {
        EXPECT_EQ(f32(v * stride + 24), float(mesh.uvs[v].x()));
        EXPECT_EQ(f32(v * stride + 28), float(mesh.uvs[v].y()));
        EXPECT_EQ(f32(v * stride + 32), float(mesh.uvs[v].x()));
        EXPECT_EQ(f32(v * stride + 36), float(mesh.uvs[v].y()));
      }
    const char* face = body + vertices * stride + (faces - 1) * 13;
    EXPECT_EQ(face[0], 3);
    std::int32_t idx[3];
    std::memcpy(idx, face + 1, 12);
    EXPECT_EQ(Eigen::Vector3i(idx[0], idx[1], idx[2]), mesh.triangles.back());
  }
}

// The body is encoded in parallel, 1 MiB of records at a time: a mesh of several such chunks
// reads back record for record, across the chunk boundaries.
TEST(MeshIo, PlyRecordsAcrossChunks) {
  TriangleMesh mesh;
  const int n = 100000, faces = 150001;  // vertices span 3 chunks (24-byte records), faces 2
  for (int v = 0; v < n; ++v) {
    mesh.positions.emplace_back(v, 0.5 * v, -0.25 * v);
    mesh.normals.emplace_back(1, 0, v % 7);
  }
  for (int t = 0; t < faces; ++t) mesh.triangles.emplace_back(t % n, (t + 1) % n, (3 * t) % n);
  const fs::path file = temp_dir() / "chunks.ply";
  write_ply(mesh, file);
  const std::string data = read_all(file);
  const size_t end = data.find("end_header\n");
  ASSERT_NE(end, std::string::npos);
  const char* body = data.data() + end + 11;
  ASSERT_EQ(data.size() - (end + 11), size_t(n) * 24 + size_t(faces) * 13);
  for (int v = 0; v < n; ++v) {
    float x[6];
    std::memcpy(x, body + size_t(v) * 24, 24);
    ASSERT_EQ(x[0], float(v)) << v;
    ASSERT_EQ(x[1], float(0.5 * v)) << v;
    ASSERT_EQ(x[2], float(-0.25 * v)) << v;
    ASSERT_EQ(x[5], float(v % 7)) << v;
  }
  for (int t = 0; t < faces; ++t) {
    const char* f = body + size_t(n) * 24 + size_t(t) * 13;
    ASSERT_EQ(f[0], 3) << t;
    std::int32_t idx[3];
    std::memcpy(idx, f + 1, 12);
    ASSERT_EQ(Eigen::Vector3i(idx[0], idx[1], idx[2]), mesh.triangles[t]) << t;
  }
}

// OBJ lines are encoded in parallel, 8192 to a chunk and 16 chunks to a round: a mesh of many
// chunks and two rounds of faces comes out as the same lines, in order, as one serial pass.
TEST(MeshIo, ObjLinesAcrossChunks) {
  TriangleMesh mesh;
  const int n = 100000, faces = 150001;
  for (int v = 0; v < n; ++v) {
    mesh.positions.emplace_back(v * 1e-3, -0.5 * v, 1.0 / (v + 1));
    mesh.normals.emplace_back(0, v % 3, 1);
  }
  for (int t = 0; t < faces; ++t) mesh.triangles.emplace_back(t % n, (t + 7) % n, (5 * t) % n);
  const fs::path file = temp_dir() / "chunks.obj";
  write_obj(mesh, file);
  const auto num = [](auto x) {
    char tmp[40];
    return std::string(tmp, std::to_chars(tmp, tmp + sizeof tmp, x).ptr);
  };
  std::string expected = "# blobtex: " + num(100000LL) + " vertices, " + num(150001LL) + " triangles\n";
  for (const std::vector<Vec3>* vs : {&mesh.positions, &mesh.normals})
    for (const Vec3& p : *vs)
      expected += (vs == &mesh.positions ? "v " : "vn ") + num(float(p.x())) + " " + num(float(p.y())) + " " +
                  num(float(p.z())) + "\n";
  for (const Eigen::Vector3i& t : mesh.triangles) {
    expected += "f";
    for (int c = 0; c < 3; ++c) expected += " " + num(t[c] + 1LL) + "//" + num(t[c] + 1LL);
    expected += "\n";
  }
  const std::string data = read_all(file);
  ASSERT_EQ(data.size(), expected.size());
  EXPECT_TRUE(data == expected);
}

TEST(MeshIo, MissingDirectoryThrowsAndLeavesNothing) {
  const TriangleMesh mesh = small_mesh(false);
  const fs::path dir = temp_dir() / "does" / "not" / "exist";
  EXPECT_THROW(write_obj(mesh, dir / "a.obj"), RunError);
  EXPECT_THROW(write_ply(mesh, dir / "a.ply"), RunError);
  EXPECT_FALSE(fs::exists(dir));
  // A failed write never clobbers a good file.
  const fs::path good = temp_dir() / "keep.obj";
  write_obj(mesh, good);
  const std::string before = read_all(good);
  TriangleMesh bad = mesh;
  bad.triangles.push_back({0, 1, 1 << 30});
  EXPECT_THROW(write_obj(bad, good), std::invalid_argument);
  EXPECT_EQ(read_all(good), before);
}

// Files written inside write_together appear when it returns, all of them; if it throws, none
// does and no temporary stays; a call inside another lands with the outer one.
TEST(MeshIo, FilesWrittenTogetherLandTogetherOrNotAtAll) {
  const fs::path dir = temp_dir() / "group";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const auto put = [](const fs::path& p, const std::string& text) {
    write_atomically(p, [&](std::ostream& out) { out << text; });
  };
  const auto count = [&] { return std::distance(fs::directory_iterator(dir), fs::directory_iterator{}); };
  put(dir / "a.txt", "old a");
  write_together([&] {
    put(dir / "a.txt", "new a");
    put(dir / "b.txt", "new b");
    EXPECT_EQ(read_all(dir / "a.txt"), "old a");  // staged, not yet in place
    EXPECT_FALSE(fs::exists(dir / "b.txt"));
  });
  EXPECT_EQ(read_all(dir / "a.txt"), "new a");
  EXPECT_EQ(read_all(dir / "b.txt"), "new b");
  EXPECT_EQ(count(), 2);
  EXPECT_THROW(write_together([&] {
                 put(dir / "a.txt", "newer a");
                 write_atomically(dir / "b.txt", [](std::ostream&) { throw RunError("b failed"); });
               }),
               RunError);
  EXPECT_EQ(read_all(dir / "a.txt"), "new a");  // neither landed
  EXPECT_EQ(count(), 2);                         // no temporaries
  EXPECT_THROW(write_together([&] {
                 write_together([&] { put(dir / "c.txt", "c"); });
                 EXPECT_FALSE(fs::exists(dir / "c.txt"));  // waits for the outer call
                 throw RunError("later failure");
               }),
               RunError);
  EXPECT_FALSE(fs::exists(dir / "c.txt"));
  EXPECT_EQ(count(), 2);
  put(dir / "d.txt", "d");  // outside: written at once
  EXPECT_EQ(read_all(dir / "d.txt"), "d");
}

// The area of the triangles whose winding disagrees with the normals they are shaded with
// (corner_normal). An area, not a count: a triangle that marching cubes folded stays folded when
// it is split in two.
double folded_area(const TriangleMesh& mesh) {
  double folded = 0;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const auto& p = mesh.positions;
    const Vec3 n = (p[t[1]] - p[t[0]]).cross(p[t[2]] - p[t[0]]);
    if (!(n.dot(corner_normal(mesh, t, 0, n) + corner_normal(mesh, t, 1, n) + corner_normal(mesh, t, 2, n)) > 0))
      folded += 0.5 * n.norm();
  }
  return folded;
}

// A ball with a bite taken out (difference of two wyvill points): the rim is the circle where
// the two spheres meet. Crease refinement puts a vertex on that circle in every edge that crossed
// it, so no edge joins the two sheets any more, the rim vertices join up into closed loops (each
// has exactly two rim neighbours), the volume comes nearer the exact one, and the mesh stays
// closed with its Euler characteristic and folds no area that marching cubes had not folded.
TEST(Creases, ABitesRimBecomesALoopOfVerticesOnBothSpheres) {
  const Vec3 c(1.0, -0.4, 0.3);
  const double ra = 2.4 * wyvill_half_q(), rb = 1.6 * wyvill_half_q(), d = c.norm();
  const double lens = kPi * std::pow(ra + rb - d, 2) * (d * d + 2 * d * rb - 3 * rb * rb + 2 * d * ra + 6 * ra * rb - 3 * ra * ra) / (12 * d);
  const double exact_volume = 4.0 / 3 * kPi * ra * ra * ra - lens;
  const Field field(op(NodeKind::difference, {point(Vec3::Zero(), 2.4), point(c, 1.6)}), 0.5);
  for (const int resolution : {32, 64, 96}) {
    TriangleMesh mesh = mesh_of(field, resolution);
    const MeshMeasures before = measure(mesh);
    const std::size_t n0 = mesh.positions.size();
    const double folded_before = folded_area(mesh);
    const CreaseStats stats = refine_creases(field, mesh);
    EXPECT_GT(stats.edges_split, 2 * resolution) << resolution;
    EXPECT_EQ(static_cast<std::size_t>(stats.edges_split), mesh.positions.size() - n0);
    EXPECT_LE(stats.held_back, stats.edges_split / 20) << resolution;
    ASSERT_EQ(mesh.sheet_normals.size(), mesh.positions.size());
    const MeshMeasures after = measure(mesh);
    expect_closed(after);
    EXPECT_EQ(after.euler_characteristic, before.euler_characteristic);
    EXPECT_LT(std::abs(after.volume - exact_volume), 0.7 * std::abs(before.volume - exact_volume)) << resolution;
    EXPECT_LE(folded_area(mesh), folded_before * (1 + 1e-9)) << resolution;
    long long on_rim = 0;
    for (std::size_t v = n0; v < mesh.positions.size(); ++v) {
      const double off = std::max(std::abs(mesh.positions[v].norm() - ra), std::abs((mesh.positions[v] - c).norm() - rb));
      EXPECT_LT(off, 4.8 / resolution) << v;  // a held-back vertex stays within a cell
      if (off >= 1e-6) continue;
      ++on_rim;
      // Its two normals are the spheres' own there: the ball's outward, the bite's inward.
      const std::array<Vec3, 2>& s = mesh.sheet_normals[v];
      const Vec3 ball = mesh.positions[v].normalized(), bite = (c - mesh.positions[v]).normalized();
      EXPECT_LT(std::min((s[0] - ball).norm() + (s[1] - bite).norm(), (s[1] - ball).norm() + (s[0] - bite).norm()), 1e-5);
      EXPECT_NEAR(mesh.normals[v].dot((ball + bite).normalized()), 1, 1e-9);
    }
    EXPECT_GE(on_rim, stats.edges_split - stats.held_back) << resolution;
    std::vector<int> rim_degree(mesh.positions.size(), 0);
    std::set<std::pair<int, int>> seen;
    for (const Eigen::Vector3i& t : mesh.triangles)
      for (int k = 0; k < 3; ++k) {
        const int a = std::min(t[k], t[(k + 1) % 3]), b = std::max(t[k], t[(k + 1) % 3]);
        if (!seen.insert({a, b}).second) continue;
        const bool rim_a = a >= int(n0), rim_b = b >= int(n0);
        if (rim_a && rim_b) {
          ++rim_degree[a], ++rim_degree[b];
        } else if (!rim_a && !rim_b) {
          EXPECT_EQ(field.sheet(mesh.positions[a]), field.sheet(mesh.positions[b])) << a << " " << b;
        }
      }
    for (std::size_t v = n0; v < mesh.positions.size(); ++v) ASSERT_EQ(rim_degree[v], 2) << resolution << " " << v;

    // For files: each rim vertex becomes one per sheet, and every corner keeps the normal it was
    // shaded with, now as its vertex's own; positions are as they were.
    TriangleMesh file = mesh;
    split_creases(file);
    EXPECT_TRUE(file.sheet_normals.empty());
    // (a held-back vertex off the rim may be used by one sheet only, and keep one copy)
    const std::size_t rim = mesh.positions.size() - n0;
    EXPECT_LE(file.positions.size(), mesh.positions.size() + rim);
    EXPECT_GE(file.positions.size(), mesh.positions.size() + rim - static_cast<std::size_t>(stats.held_back));
    ASSERT_EQ(file.triangles.size(), mesh.triangles.size());
    for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3i& t = mesh.triangles[f];
        const auto& p = mesh.positions;
        Vec3 face = (p[t[1]] - p[t[0]]).cross(p[t[2]] - p[t[0]]);
        if (face.dot(mesh.normals[t[0]] + mesh.normals[t[1]] + mesh.normals[t[2]]) < 0) face = -face;
        ASSERT_EQ(file.positions[file.triangles[f][k]], p[t[k]]);
        ASSERT_EQ(file.normals[file.triangles[f][k]], corner_normal(mesh, t, k, face)) << f << " " << k;
      }
    // Cut along the rim's loops, whose edges are as many as their vertices: each gives a boundary
    // edge on either side. A sliver at the rim that takes the other sheet's normal adds a few.
    const long long cut = measure(file).boundary_edges, loop = 2 * static_cast<long long>(rim);
    EXPECT_GE(cut, loop - 2 * stats.held_back);
    EXPECT_LE(cut, loop + loop / 20);
  }
}

// Without one-hot operators there is no crease: the mesh is left as it was.
TEST(Creases, ABlendHasNoCrease) {
  const Field field(op(NodeKind::blend, {point(Vec3::Zero(), 1), point(Vec3(0.8, 0, 0), 1)}), 0.5);
  TriangleMesh mesh = mesh_of(field, 32);
  const TriangleMesh before = mesh;
  EXPECT_EQ(refine_creases(field, mesh).edges_split, 0);
  EXPECT_EQ(mesh.positions.size(), before.positions.size());
  EXPECT_EQ(mesh.triangles.size(), before.triangles.size());
}

// Random trees of unions, intersections, differences and blends over points and segments: crease
// refinement keeps every mesh closed with its Euler characteristic and its volume (within the
// grid's error), finite, and folds no more area than marching cubes had folded.
TEST(Creases, RandomCsgTreesStayClosedAndUnfolded) {
  Rng rng(20261221);
  const NodeKind kinds[] = {NodeKind::union_, NodeKind::intersection, NodeKind::difference, NodeKind::blend};
  const auto leaf = [&] {
    if (rng.pick(2) == 0) return point(rng.vec(0.6), rng(0.8, 1.4));
    const Vec3 a = rng.vec(0.7);
    return primitive(SegmentSkeleton{a, a + rng.vec(0.8), rng(0.5, 0.9), rng(0.5, 0.9)});
  };
  long long split = 0;
  for (int trial = 0; trial < 24; ++trial) {
    Node inner = op(kinds[rng.pick(4)], {leaf(), leaf()});
    const Field field(op(kinds[rng.pick(3)], {inner, leaf()}), 0.5);
    TriangleMesh mesh = mesh_of(field, 40);
    if (mesh.triangles.empty()) continue;
    const MeshMeasures before = measure(mesh);
    const double folded_before = folded_area(mesh);
    const CreaseStats stats = refine_creases(field, mesh);
    split += stats.edges_split;
    const MeshMeasures after = measure(mesh);
    EXPECT_EQ(after.boundary_edges, before.boundary_edges) << trial;
    EXPECT_EQ(after.nonmanifold_edges, before.nonmanifold_edges) << trial;
    EXPECT_EQ(after.euler_characteristic, before.euler_characteristic) << trial;
    EXPECT_NEAR(after.volume, before.volume, 0.02 * std::abs(before.volume) + 1e-3) << trial;
    EXPECT_LE(folded_area(mesh), folded_before * (1 + 1e-9) + 1e-12) << trial;
    for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
      ASSERT_TRUE(mesh.positions[v].allFinite()) << trial;
      ASSERT_NEAR(mesh.normals[v].norm(), 1, 1e-9) << trial;
    }
  }
  EXPECT_GT(split, 1000);  // the trees do have creases
}

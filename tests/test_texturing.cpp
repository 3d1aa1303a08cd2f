// Texturing methods: single, color-blend, transform-blend (paper §5), blending math, ghosting.
// GCC 12 warns falsely (-Wmaybe-uninitialized) inside its AVX-512 intrinsics' headers where
// Eigen's 8-wide reductions are inlined (as in seams.cpp): silenced before any header is read.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "blobtex/blending.hpp"
#include "blobtex/mesh.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/texturing.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

using namespace blobtex;

namespace {

// Two point blobs. Under color-blend each has its own checker and a sphere support about its
// centre; otherwise they share texturing's support and texture, placed in each one's frame.
Scene two_blobs(const std::string& method, const std::string& extra_a = "", const std::string& extra_b = "",
                double separation = 0.9) {
  const bool own = method == "color-blend";
  const std::string sep = std::to_string(separation);
  const std::string own_a = own ? R"(, "texture": "red", "support": {"sphere": {"center": [0, 0, 0], "radius": 0.9}})" : "";
  const std::string own_b =
      own ? R"(, "texture": "blue", "support": {"sphere": {"center": [)" + sep + R"(, 0, 0], "radius": 0.9}})" : "";
  const std::string text = R"({
    "blobtex": 1,
    "textures": {"red": {"checker": {"cells": [8, 4], "colors": ["#ffffff", "#ff0000"]}},
                 "blue": {"checker": {"cells": [8, 4], "colors": ["#ffffff", "#0000ff"]}}},
    "model": {"blend": [
      {"name": "a", "point": {"center": [0, 0, 0], "radius": 1})" + own_a + extra_a + R"(},
      {"name": "b", "point": {"center": [)" + sep + R"(, 0, 0], "radius": 1})" + own_b + extra_b + R"(}]},
    "texturing": {"method": ")" + method + R"(", "integrator": "rk45", "tolerance": 1e-10,
                  "support": {"sphere": {"center": [0, 0, 0], "radius": 0.9}}, "texture": "red"}
  })";
  return parse_scene(text, "inline.json");
}

// Random points projected onto the surface.
std::vector<Vec3> surface_points(const Field& field, int count, unsigned seed, const Vec3& centre = Vec3::Zero(),
                                 double spread = 0.45) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  std::vector<Vec3> out;
  for (int k = 0; k < count; ++k) {
    Vec3 d(g(rng), g(rng), 0.7 * g(rng));
    out.push_back(project_to_surface(field, centre + spread * d.normalized(), 12));
  }
  return out;
}

double uv_distance(const Vec2& a, const Vec2& b) {
  const double du = std::abs(a.x() - b.x());
  return std::hypot(std::min(du, 1 - du), a.y() - b.y());
}

}  // namespace

TEST(Blending, LinearBlendOfOppositeTurnsShrinksAndCollapses) {
  const double deg = M_PI / 180;
  for (double angle : {45.0, 90.0}) {
    Affine a = Affine::Identity(), b = Affine::Identity();
    a.linear() = Eigen::AngleAxisd(angle * deg, Vec3::UnitZ()).toRotationMatrix();
    b.linear() = Eigen::AngleAxisd(-angle * deg, Vec3::UnitZ()).toRotationMatrix();
    const std::vector<Affine> m = {a, b};
    const std::vector<double> alpha = {0.5, 0.5};
    const BlendedTransform linear = blend_transforms(m, alpha, BlendMode::linear);
    const double expected = std::pow(std::cos(angle * deg), 2);
    EXPECT_NEAR(linear.determinant, expected, 1e-12);
    EXPECT_EQ(linear.collapsed, angle == 90.0);
    EXPECT_TRUE(linear.transform.matrix().allFinite());
    if (linear.collapsed) {
      EXPECT_TRUE(linear.transform.isApprox(a, 1e-15));  // the largest α (first on ties)
    }
    const BlendedTransform rigid = blend_transforms(m, alpha, BlendMode::rigid);
    EXPECT_NEAR(rigid.determinant, 1.0, 1e-9);
    EXPECT_LT((rigid.transform.linear() - Mat3::Identity()).norm(), 1e-9);
    EXPECT_FALSE(rigid.collapsed);
  }
}

TEST(Blending, RigidBlendKeepsScaleAndRotatesHalfway) {
  Affine a = Affine::Identity(), b = Affine::Identity();
  a.linear() = 2.0 * Mat3::Identity();
  b.linear() = Eigen::AngleAxisd(M_PI / 2, Vec3::UnitX()).toRotationMatrix() * 2.0;
  b.translation() = Vec3(0, 0, 4);
  const std::vector<Affine> m = {a, b};
  const std::vector<double> alpha = {0.5, 0.5};
  const BlendedTransform r = blend_transforms(m, alpha, BlendMode::rigid);
  EXPECT_NEAR(r.determinant, 8.0, 1e-9);
  const PolarDecomposition p = polar_decompose(r.transform.linear());
  EXPECT_NEAR(Eigen::AngleAxisd(p.rotation).angle(), M_PI / 4, 1e-9);
  EXPECT_LT((p.stretch - 2.0 * Mat3::Identity()).norm(), 1e-9);
  // Antipodal inputs (q and −q are the same turn) blend the same way.
  const PolarDecomposition reflect = polar_decompose(Vec3(1, 1, -1).asDiagonal());
  EXPECT_NEAR(reflect.rotation.determinant(), 1.0, 1e-12);
  EXPECT_LT((reflect.rotation * reflect.stretch - Mat3(Vec3(1, 1, -1).asDiagonal())).norm(), 1e-12);
}

TEST(TransformBlend, IdenticalTransformsEqualSingleWithThatSupport) {
  const std::string t = R"(, "transform": {"translate": [0.2, -0.1, 0.3], "rotate": {"axis": [1, 1, 0], "degrees": 35}})";
  Scene blended = two_blobs("transform-blend", t, t);
  // The same support in world space, moved by that transform.
  Scene single = blended;
  single.texturing.method = Method::single;
  single.texturing.support->transform.fixed = blended.model.children[0].transform.fixed;
  const Field field(blended.model, blended.iso);
  const auto points = surface_points(field, 200, 1, Vec3(0.65, -0.1, 0.3));
  const TexturingResult a = compute_texture_coordinates(blended, field, 0, points);
  const TexturingResult b = compute_texture_coordinates(single, field, 0, points);
  ASSERT_EQ(a.layers.size(), 1u);
  for (std::size_t k = 0; k < points.size(); ++k) EXPECT_LT(uv_distance(a.layers[0].uvs[k], b.layers[0].uvs[k]), 1e-9);
  EXPECT_NEAR(a.blend.det_min, 1.0, 1e-12);
  EXPECT_NEAR(a.blend.det_max, 1.0, 1e-12);
}

TEST(CompositeMethods, WhereOnePrimitiveAloneContributesBothMethodsGiveItsOwnMapping) {
  // Far apart: around blob a, α = (1, 0) and f_b = 0 along every trajectory.
  const std::string move = R"(, "transform": {"rotate": {"axis": [0, 0, 1], "degrees": 30}, "translate": [0.1, 0, 0]})";
  Scene tb = two_blobs("transform-blend", move, "", 4.0);
  Scene cb = two_blobs("color-blend", move, "", 4.0);
  Scene own = cb;
  own.texturing.method = Method::single;
  own.texturing.support->transform.fixed = tb.model.children[0].transform.fixed;  // primitive a's frame
  const Field field(tb.model, tb.iso);
  const auto points = surface_points(field, 120, 2, field.primitive_to_world(0) * Vec3::Zero());
  for (const Vec3& x : points) ASSERT_EQ(field.contributions(x)[0], 1.0);
  const TexturingResult expected = compute_texture_coordinates(own, field, 0, points);
  const TexturingResult t = compute_texture_coordinates(tb, field, 0, points);
  const TexturingResult c = compute_texture_coordinates(cb, field, 0, points);
  ASSERT_EQ(c.layers.size(), 2u);
  for (std::size_t k = 0; k < points.size(); ++k) {
    EXPECT_LT(uv_distance(t.layers[0].uvs[k], expected.layers[0].uvs[k]), 1e-9);
    EXPECT_LT(uv_distance(c.layers[0].uv_at(k), expected.layers[0].uvs[k]), 1e-9);
    EXPECT_EQ(c.layers[0].weight_at(k), 1.0f);
    EXPECT_EQ(c.layers[1].weight_at(k), 0.0f);
  }
  // b weighs nowhere here: its sparse layer holds no point, a's holds every one.
  EXPECT_TRUE(c.layers[1].sparse);
  EXPECT_TRUE(c.layers[1].points.empty());
  EXPECT_EQ(c.layers[0].points.size(), points.size());
  EXPECT_EQ(c.primitive_particles[1], 0);
}

TEST(CompositeMethods, RigidlyMovedPrimitiveKeepsItsLocalTextureCoordinates) {
  // Blob b far from a; move b rigidly between two poses: its vertices' (u,v) in its own frame stay.
  // b is modelled at its local origin and placed by its transform, so its support goes with it.
  const std::string pose1 = R"(, "transform": {"translate": [5, 0, 0]})";
  const std::string pose2 = R"(, "transform": {"translate": [6.5, 2, -0.5], "rotate": {"axis": [0.3, 1, 0.2], "degrees": 70}})";
  for (const char* method : {"color-blend", "transform-blend"}) {
    Scene s1 = two_blobs(method, "", pose1, 0.0), s2 = two_blobs(method, "", pose2, 0.0);
    const Field f1(s1.model, s1.iso), f2(s2.model, s2.iso);
    const Affine m1 = f1.primitive_to_world(1), m2 = f2.primitive_to_world(1);
    const auto points1 = surface_points(f1, 100, 3, m1 * Vec3::Zero());
    std::vector<Vec3> points2;
    for (const Vec3& x : points1) points2.push_back(m2 * (m1.inverse() * x));
    const TexturingResult r1 = compute_texture_coordinates(s1, f1, 0, points1);
    const TexturingResult r2 = compute_texture_coordinates(s2, f2, 0, points2);
    const std::size_t layer = r1.layers.size() == 2 ? 1 : 0;
    EXPECT_EQ(r1.counts.lost + r2.counts.lost, 0);
    for (std::size_t k = 0; k < points1.size(); ++k)
      EXPECT_LT(uv_distance(r1.layers[layer].uv_at(k), r2.layers[layer].uv_at(k)), 1e-6) << method;
  }
}

TEST(CompositeMethods, UnionCreaseUsesEachSidesOwnPrimitive) {
  // b modelled at its origin and placed by its transform, so the common support sits on it.
  Scene s = two_blobs("transform-blend", "", R"(, "transform": {"translate": [0.9, 0, 0], "rotate": {"axis": [0, 0, 1], "degrees": 40}})", 0.0);
  s.model.kind = NodeKind::union_;
  const Field field(s.model, s.iso);
  Scene left = s, right = s;
  left.texturing.method = right.texturing.method = Method::single;
  left.texturing.support->transform.fixed = s.model.children[0].transform.fixed;
  right.texturing.support->transform.fixed = s.model.children[1].transform.fixed;
  const auto points = surface_points(field, 200, 4, Vec3(0.45, 0, 0), 0.5);
  const TexturingResult r = compute_texture_coordinates(s, field, 0, points);
  EXPECT_EQ(r.counts.lost, 0);
  int on_a = 0, on_b = 0;
  for (std::size_t k = 0; k < points.size(); ++k) {
    const auto alpha = field.contributions(points[k]);
    ASSERT_TRUE(alpha[0] == 1.0 || alpha[1] == 1.0);  // one-hot
    const Scene& side = alpha[0] == 1.0 ? left : right;
    (alpha[0] == 1.0 ? on_a : on_b)++;
    const std::vector<Vec3> one = {points[k]};
    const Vec2 expected = compute_texture_coordinates(side, field, 0, one).layers[0].uvs[0];
    EXPECT_LT(uv_distance(r.layers[0].uvs[k], expected), 1e-9);
  }
  EXPECT_GT(on_a, 20);
  EXPECT_GT(on_b, 20);
}

// Color-blend traces primitive i's particle from every vertex of every triangle with a corner where
// α_i > ε, so that (u_i, v_i) can be interpolated wherever it has weight. 70 primitives: the
// traced set is kept as bits, 64 to a word, and primitive 64 onwards lives in the second word.
TEST(CompositeMethods, ColorBlendTracesEveryCornerOfTrianglesWhereAPrimitiveWeighs) {
  std::string prims;
  for (int k = 0; k < 70; ++k) {
    const std::string c = "[" + std::to_string(0.6 * (k % 10)) + ", " + std::to_string(0.6 * (k / 10)) + ", 0]";
    prims += std::string(k ? ", " : "") + R"({"point": {"center": )" + c + R"(, "radius": 0.6}, "texture": "red",
        "support": {"sphere": {"center": )" + c + R"(, "radius": 0.7}}})";
  }
  const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"red": {"checker": {}}}, "model": {"blend": [)" + prims +
                                      R"(]}, "texturing": {"method": "color-blend"}})",
                                  "grid.json");
  const Field field(scene.model, scene.iso);
  PolygonizeSettings ps;
  ps.resolution = 48;
  const TriangleMesh mesh = polygonize(field, ps);
  TexturingOptions o;
  o.triangles = &mesh.triangles;
  const TexturingResult r = compute_texture_coordinates(scene, field, 0, mesh.positions, o);
  ASSERT_EQ(r.layers.size(), 70u);
  ASSERT_EQ(r.primitive_particles.size(), 70u);
  const double eps = scene.texturing.contribution_epsilon;
  long long total = 0;
  for (int i = 0; i < 70; ++i) {
    const UvLayer& l = r.layers[i];
    std::vector<char> traced(mesh.positions.size(), 0);
    for (const auto& t : mesh.triangles)
      if (l.weight_at(t[0]) > eps || l.weight_at(t[1]) > eps || l.weight_at(t[2]) > eps)
        traced[t[0]] = traced[t[1]] = traced[t[2]] = 1;
    // The layer holds the points where it weighs and those it traced, and only those.
    for (std::size_t k = 0; k < mesh.positions.size(); ++k) {
      const bool weighs = field.contributions(mesh.positions[k])[std::size_t(i)] != 0;
      ASSERT_EQ(l.entry(k) >= 0, weighs || traced[k]) << "primitive " << i << " point " << k;
    }
    const long long expected = std::count(traced.begin(), traced.end(), 1);
    EXPECT_EQ(r.primitive_particles[i], expected) << "primitive " << i;
    EXPECT_GT(expected, 0) << i;
    total += expected;
  }
  EXPECT_EQ(r.counts.particles(), total);
}

TEST(Ghosting, ColorBlendGhostsInTheBlendAndTransformBlendDoesNot) {
  Scene cb = two_blobs("color-blend", "", "", 0.9);
  Scene tb = two_blobs("transform-blend", "", "", 0.9);
  const Field field(cb.model, cb.iso);
  PolygonizeSettings ps;
  ps.resolution = 40;
  const TriangleMesh mesh = polygonize(field, ps);
  const auto textures = load_textures(cb);
  TexturingOptions o;
  o.triangles = &mesh.triangles;
  const TexturingResult c = compute_texture_coordinates(cb, field, 0, mesh.positions, o);
  const TexturingResult t = compute_texture_coordinates(tb, field, 0, mesh.positions, o);
  const double g_color = ghosting(mesh, c, textures), g_transform = ghosting(mesh, t, textures);
  EXPECT_GT(g_color, 0.02);
  EXPECT_EQ(g_transform, 0.0);
  EXPECT_EQ(c.counts.lost, 0);
}

TEST(SceneRules, TransformBlendRefusesMismatchedSupports) {
  const std::string own = R"(, "support": {"sphere": {"center": [0, 0, 0], "radius": 1.5}})";
  EXPECT_THROW(two_blobs("transform-blend", own), InputError);
  EXPECT_NO_THROW(two_blobs("transform-blend"));
}

TEST(SingleSupport, FollowingANodeCarriesTheSupportWithIt) {
  const std::string text = R"({"blobtex": 1, "textures": {"c": {"checker": {"cells": 8}}},
    "model": {"blend": [{"name": "body", "point": {"center": [0, 0, 0], "radius": 1},
                         "keys": [{"time": 0}, {"time": 1, "translate": [3, 1, 0], "rotate": {"axis": [0, 0, 1], "degrees": 50}}]}]},
    "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 0.9}}, "texture": "c", "follow": "body"}})";
  const Scene scene = parse_scene(text, "follow.json");
  const Field f0(scene.model, scene.iso, 0), f1(scene.model, scene.iso, 1);
  const auto points0 = surface_points(f0, 80, 9);
  std::vector<Vec3> points1;
  for (const Vec3& x : points0) points1.push_back(f1.primitive_to_world(0) * x);
  const TexturingResult r0 = compute_texture_coordinates(scene, f0, 0, points0);
  const TexturingResult r1 = compute_texture_coordinates(scene, f1, 1, points1);
  for (std::size_t k = 0; k < points0.size(); ++k) EXPECT_LT(uv_distance(r0.layers[0].uvs[k], r1.layers[0].uvs[k]), 1e-6);
  EXPECT_THROW(parse_scene(std::string(text).replace(text.find("\"body\"", 200), 6, "\"nobody\""), "f.json"), InputError);
}

TEST(Baselines, ProjectionAndSolidReadTheSupportFrameDirectly) {
  Scene scene = two_blobs("projection");
  scene.texturing.support->transform.fixed.translate = Vec3(0.1, 0.2, 0);
  const Field field(scene.model, scene.iso);
  const auto points = surface_points(field, 50, 5, Vec3(0.45, 0, 0));
  const TexturingResult proj = compute_texture_coordinates(scene, field, 0, points);
  scene.texturing.method = Method::solid;
  const TexturingResult solid = compute_texture_coordinates(scene, field, 0, points);
  for (std::size_t k = 0; k < points.size(); ++k) {
    const Vec3 d = points[k] - Vec3(0.1, 0.2, 0);
    const Vec2 radial(std::atan2(d.y(), d.x()) / (2 * M_PI) + 0.5, std::acos(d.z() / d.norm()) / M_PI);
    EXPECT_LT(uv_distance(proj.layers[0].uvs[k], radial), 1e-12);
    EXPECT_LT((solid.layers[0].uvs[k] - Vec2(0.5 + 0.5 * d.x() / 0.9, 0.5 + 0.5 * d.y() / 0.9)).norm(), 1e-12);
  }
  EXPECT_FALSE(solid.layers[0].periodic);
  EXPECT_EQ(proj.counts.steps, 0);
}

// The polyline scene's particles used to stall on the creases inside its bends (where the
// nearest piece changes, the gradient jumps): rk45 shrank its steps to ~1e-5 and 128 of them ran
// out of steps. Holding the start's piece (as an operator's choice is held) lets all arrive.
// Under color-blend the particles follow the polyline's own field (trace_field own), which has
// the same creases: they hold the piece through Field::primitive_sample.
TEST(Creases, PolylineParticlesHoldTheirPieceAndAllReachTheSupport) {
  Scene scene = load_scene(std::string(BLOBTEX_SOURCE_DIR) + "/scenes/primitives/polyline.json");
  const Field field(scene.model, scene.iso, 0);
  PolygonizeSettings ps;
  ps.resolution = scene.mesh.resolution;
  const TriangleMesh mesh = polygonize(field, ps);
  for (Method method : {Method::single, Method::color_blend}) {
    SCOPED_TRACE(static_cast<int>(method));
    scene.texturing.method = method;
    const TexturingResult t = compute_texture_coordinates(scene, field, 0, mesh.positions);
    EXPECT_EQ(t.counts.lost, 0);
    EXPECT_EQ(t.counts.particles(), static_cast<long long>(mesh.positions.size()));
    // Each lost particle had taken 120 000 evaluations; arriving ones take about a hundred.
    EXPECT_LT(static_cast<double>(t.counts.field_evaluations) / t.counts.particles(), 300);
  }
}

TEST(Stretch, SliversWhoseJacobianOverflowsCountAsDegenerate) {
  // A right triangle mapped to the unit uv triangle (stretch 1, conformal 1), and a sliver whose
  // uv area (1e-300) passes the degeneracy test while its Jacobian overflows.
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1e10, 0, 1}, {0, 1e10, 1}};
  m.uvs = {{0, 0}, {1, 0}, {0, 1}, {0, 0}, {1, 0}, {1, 2e-300}};
  m.triangles = {{0, 1, 2}, {3, 4, 5}};
  const StretchMeasures s = measure_stretch(m, false, false);
  EXPECT_EQ(s.degenerate, 1);
  EXPECT_NEAR(s.conformal_mean, 1, 1e-12);
  EXPECT_NEAR(s.conformal_max, 1, 1e-12);
  EXPECT_NEAR(s.l2, 1, 1e-12);
  EXPECT_NEAR(s.linf, 1, 1e-12);
}

// Marching cubes' flat cap at a capsule's tip: three vertices of one v, up to rounding (one ulp
// here), so the uv area is ~1e-19, not 0. Its Γ/γ reached 1e17; negligible against its 3D area
// (below StretchMeasures::kNegligibleArea of the mean ratio), it is degenerate and left out.
TEST(Stretch, TrianglesOfNegligibleUvAreaCountAsDegenerate) {
  TriangleMesh m;
  const double v = 0.004064975;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {0, 1, 1}};
  m.uvs = {{0, 0}, {1, 0}, {0, 1}, {0.375, v}, {0.625, v}, {0.875, std::nextafter(v, 1.0)}};
  m.triangles = {{0, 1, 2}, {3, 4, 5}};
  const StretchMeasures s = measure_stretch(m, false, false);
  EXPECT_EQ(s.degenerate, 1);
  EXPECT_EQ(s.flipped, 0);
  EXPECT_NEAR(s.conformal_max, 1, 1e-12);
  EXPECT_NEAR(s.l2, 1, 1e-12);
  EXPECT_NEAR(s.linf, 1, 1e-12);
  // The test is scale-free: the same mesh in other units, and its uvs scaled, agree.
  for (Vec3& p : m.positions) p *= 1e-4;
  for (Vec2& uv : m.uvs) uv *= 1e3;
  const StretchMeasures scaled = measure_stretch(m, false, false);
  EXPECT_EQ(scaled.degenerate, 1);
  EXPECT_NEAR(scaled.l2, 1, 1e-9);
}

// Triangles that fault refinement left across a fault (FaultStats::straddling) are counted apart,
// as seam triangles are: their uvs interpolate over a jump, which no map's stretch should include.
TEST(Stretch, TrianglesLeftAcrossAFaultAreCountedApart) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {0, 1, 1}};
  m.uvs = {{0, 0}, {1, 0}, {0, 1}, {0, 0}, {40, 0}, {0, -1}};  // the second: stretched 40×, folded
  m.triangles = {{0, 1, 2}, {3, 4, 5}};
  const StretchMeasures all = measure_stretch(m, false, false);
  EXPECT_EQ(all.measured, 2);
  EXPECT_EQ(all.flipped, 1);
  EXPECT_NEAR(all.conformal_max, 40, 1e-9);
  const std::vector<int> fault = {1};
  const StretchMeasures s = measure_stretch(m, false, false, false, fault);
  EXPECT_EQ(s.fault, 1);
  EXPECT_EQ(s.measured, 1);
  EXPECT_EQ(s.flipped, 0);
  EXPECT_DOUBLE_EQ(s.flipped_area, 0);
  EXPECT_DOUBLE_EQ(s.area, 0.5);
  EXPECT_NEAR(s.l2, 1, 1e-12);
  EXPECT_NEAR(s.conformal_max, 1, 1e-12);
}

// A fold's share of the area does not depend on how finely it is cut: 1 of 4 equal triangles
// folded is a quarter, as one of the two halves of that quarter would be.
TEST(Stretch, FlippedAreaIsTheFoldedShareOfTheMeasuredArea) {
  TriangleMesh m;
  for (int i = 0; i < 4; ++i) {
    const double z = i;
    const int b = static_cast<int>(m.positions.size());
    m.positions.insert(m.positions.end(), {{0, 0, z}, {1, 0, z}, {0, 1, z}});
    m.uvs.insert(m.uvs.end(), {{0, 0}, {1, 0}, {0, i == 3 ? -1.0 : 1.0}});
    m.triangles.push_back({b, b + 1, b + 2});
  }
  const StretchMeasures s = measure_stretch(m, false, false);
  EXPECT_EQ(s.flipped, 1);
  EXPECT_FALSE(s.mirrored);
  EXPECT_DOUBLE_EQ(s.flipped_area, 0.25);
  EXPECT_DOUBLE_EQ(s.area, 2);
}

// Color-blend: each layer is measured where it dominates (mean α ≥ ½ over a triangle whose
// corners it all holds), with its own uvs. Layer 1 maps its triangle stretched 2× along u:
// Γ = 1, γ = ½ (uv → 3D), so Γ/γ = 2.
TEST(Stretch, EachLayerIsMeasuredWhereItDominates) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {0, 1, 1}};
  m.triangles = {{0, 1, 2}, {3, 4, 5}};
  TexturingResult t;
  UvLayer dense;
  dense.periodic = false;
  dense.uvs = {{0, 0}, {1, 0}, {0, 1}, {0, 0}, {1, 0}, {0, 1}};
  dense.weights = {1, 1, 1, 0.2f, 0.2f, 0.2f};
  UvLayer sparse;
  sparse.periodic = false;
  sparse.sparse = true;
  sparse.points = {2, 3, 4, 5};  // corner 2 of the first triangle too, at weight 0
  sparse.uvs = {{9, 9}, {0, 0}, {2, 0}, {0, 1}};
  sparse.weights = {0, 0.8f, 0.8f, 0.8f};
  t.layers = {dense, sparse};
  const std::vector<StretchMeasures> s = measure_layer_stretch(m, t);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[0].measured, 1);
  EXPECT_NEAR(s[0].conformal_mean, 1, 1e-12);
  EXPECT_EQ(s[1].measured, 1);
  EXPECT_NEAR(s[1].conformal_mean, 2, 1e-12);
  EXPECT_NEAR(s[1].conformal_max, 2, 1e-12);
  EXPECT_DOUBLE_EQ(s[1].area, 0.5);
}

// A scene without texturing whose primitives carry their own supports most likely meant
// color-blend: rendering's refusal asks. Without such supports it does not.
TEST(Texturing, RequireTexturingAsksForColorBlendWhenThePrimitivesCarrySupports) {
  const auto message = [](const std::string& extra) {
    const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}}},
        "model": {"point": {"center": [0, 0, 0], "radius": 1})" + extra + "}}", "own.json");
    try {
      require_texturing(scene);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  const std::string refused = "own.json: /texturing: rendering needs a texturing with a support and a texture";
  EXPECT_EQ(message(R"(, "texture": "c", "support": {"sphere": {"center": [0, 0, 0], "radius": 0.5}})"),
            refused + " (the primitives carry their own supports: did you mean \"texturing\": {\"method\": "
                      "\"color-blend\"}?)");
  EXPECT_EQ(message(""), refused);
}

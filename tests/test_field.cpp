// Field: kernels, primitives, operators, transforms, contributions and keyframes (DESIGN §2).
// GCC 12 warns falsely (-Wmaybe-uninitialized) inside its AVX-512 intrinsics' headers where
// Eigen's 8-wide reductions are inlined (as in seams.cpp): silenced before any header is read.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "model_builders.hpp"
#include "blobtex/field.hpp"
#include "blobtex/scene.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

using namespace blobtex;
using namespace blobtex::test_models;

namespace {

std::vector<Skeleton> all_skeletons() {
  return {PointSkeleton{Vec3(0.1, 0, 0), 1.0},
          SegmentSkeleton{Vec3(-0.5, 0, 0), Vec3(0.6, 0.2, 0), 0.7, 0.7},
          SegmentSkeleton{Vec3(-0.5, 0, 0), Vec3(0.6, 0.2, 0.1), 0.9, 0.4},  // tapered
          PolylineSkeleton{{Vec3(-0.6, 0, 0), Vec3(0, 0.3, 0), Vec3(0.5, 0, 0.2)}, {0.6, 0.8, 0.5}},
          RingSkeleton{Vec3(0, 0, 0), Vec3(0, 0.3, 1).normalized(), 0.6, 0.35}};
}

TransformSpec some_transform() {
  TransformSpec t;
  t.translate = Vec3(0.2, -0.1, 0.3);
  t.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()));
  t.scale = Vec3(1.3, 0.8, 1.1);
  t.pivot = Vec3(0.1, 0.1, 0);
  return t;
}

// Relative agreement of ∇F with central differences at points where F is smooth.
void expect_gradient_matches(const Field& field, const Vec3& x, const std::string& what) {
  const FieldSample s = field.sample(x);
  const double h = 1e-6;
  Vec3 fd;
  for (int k = 0; k < 3; ++k) {
    Vec3 e = Vec3::Zero();
    e[k] = h;
    fd[k] = (field.value(x + e) - field.value(x - e)) / (2 * h);
  }
  EXPECT_NEAR(s.value, field.value(x), 1e-12) << what;
  const double scale = std::max(fd.norm(), 1e-3);
  EXPECT_LT((s.gradient - fd).norm() / scale, 1e-5) << what << " at " << x.transpose() << " grad "
                                                      << s.gradient.transpose() << " fd " << fd.transpose();
}

}  // namespace

TEST(Kernel, ValuesAtKnownPoints) {
  EXPECT_DOUBLE_EQ(kernel_value(Kernel::wyvill, 0), 1);
  EXPECT_DOUBLE_EQ(kernel_value(Kernel::wyvill, 1), 0);
  EXPECT_NEAR(kernel_value(Kernel::wyvill, 0.5), 1 - 4.0 / 9 / 64 + 17.0 / 9 / 16 - 22.0 / 9 / 4, 1e-15);
  EXPECT_DOUBLE_EQ(kernel_value(Kernel::metaball, 0), 1);
  EXPECT_NEAR(kernel_value(Kernel::metaball, 1.0 / 3), 1 - 3.0 / 9, 1e-15);
  EXPECT_NEAR(kernel_value(Kernel::metaball, 1.0 / 3 + 1e-12), 1.5 * (2.0 / 3) * (2.0 / 3), 1e-10);  // continuous
  EXPECT_DOUBLE_EQ(kernel_value(Kernel::metaball, 1), 0);
  EXPECT_NEAR(kernel_value(Kernel::blinn, 0.5, 3), std::exp(-0.75), 1e-15);
  EXPECT_EQ(kernel_value(Kernel::blinn, kernel_reach(Kernel::blinn, 3) * 1.001, 3), 0);
  EXPECT_NEAR(kernel_reach(Kernel::blinn, 3), std::sqrt(std::log(1e6) / 3), 1e-12);
}

TEST(Kernel, DerivativesMatchDifferences) {
  for (Kernel k : {Kernel::wyvill, Kernel::metaball, Kernel::blinn})
    for (double q : {0.05, 0.2, 0.45, 0.7, 0.93}) {
      const double h = 1e-7;
      const double fd = (kernel_value(k, q + h) - kernel_value(k, q - h)) / (2 * h);
      EXPECT_NEAR(kernel_derivative(k, q), fd, 1e-6) << static_cast<int>(k) << " q=" << q;
    }
}

// Thousands of coincident primitives would fill every cell of a primitive index with all of
// them (40 000 × 48³ entries overflowed its int offsets and wrote out of bounds): past a budget
// the field goes without one, with the same values.
TEST(Field, CoincidentPrimitivesBeyondTheIndexBudgetStillEvaluate) {
  std::string blend;
  for (int i = 0; i < 40000; ++i) blend += std::string(i ? "," : "") + R"({"segment": {"a": [0, 0, 0], "b": [0, 0, 0], "radius": 1}})";
  const Scene scene = parse_scene(R"({"blobtex": 1, "model": {"blend": [)" + blend + "]}}", "many.json");
  const Field field(scene.model, 0.5);
  for (const Vec3& p : {Vec3(0, 0, 0), Vec3(0.3, 0.2, -0.1), Vec3(2, 0, 0)}) {
    const double q = p.norm();  // distance / radius
    const double k = q < 1 ? 1 - 4.0 / 9 * std::pow(q, 6) + 17.0 / 9 * std::pow(q, 4) - 22.0 / 9 * q * q : 0;
    EXPECT_NEAR(field.value(p), 40000 * k, 1e-9 * 40000) << p.transpose();
  }
}

TEST(Field, GradientMatchesFiniteDifferencesEverywhere) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.2, 1.2);
  const std::vector<NodeKind> ops = {NodeKind::blend, NodeKind::union_, NodeKind::intersection,
                                     NodeKind::difference, NodeKind::ricci};
  int checked = 0;
  for (Kernel kernel : {Kernel::wyvill, Kernel::metaball, Kernel::blinn})
    for (const Skeleton& sk : all_skeletons())
      for (bool transformed : {false, true})
        for (int o = -1; o < static_cast<int>(ops.size()); ++o) {
          Node a = primitive(sk, kernel);
          if (transformed) a.transform.fixed = some_transform();
          Node model = a;
          if (o >= 0) {
            Node b = primitive(PointSkeleton{Vec3(0.4, 0.3, -0.2), 0.8}, kernel);
            model = op(ops[o], {a, b}, 3.0);
            if (transformed) model.transform.fixed.translate = Vec3(0.05, 0.1, 0);
          }
          const Field field(model, 0.5);
          for (int k = 0; k < 12; ++k) {
            const Vec3 x(u(rng), u(rng), u(rng));
            // Skip points within reach of a non-smooth place: operator switches (max/min ties)
            // and kernel breakpoints make one-sided differences meaningless there.
            const double h = 1e-4;
            bool smooth = true;
            const FieldSample s = field.sample(x);
            for (int d = 0; d < 3 && smooth; ++d) {
              Vec3 e = Vec3::Zero();
              e[d] = h;
              const double second = field.value(x + e) - 2 * field.value(x) + field.value(x - e);
              if (std::abs(second) > 1e-5) smooth = false;
              const FieldSample sp = field.sample(x + e);
              if ((sp.gradient - s.gradient).norm() > 1e-2) smooth = false;
            }
            if (!smooth || s.value == 0) continue;
            expect_gradient_matches(field, x, "kernel " + std::to_string(int(kernel)) + " op " + std::to_string(o));
            ++checked;
          }
        }
  EXPECT_GT(checked, 800);
}

TEST(Field, LonePointIsRadialAndBoundsHoldSupport) {
  Node n = primitive(PointSkeleton{Vec3(1, 2, 3), 2.0});
  const Field field(n, 0.5);
  const Vec3 x(1.5, 2.2, 2.9);
  const double q = (x - Vec3(1, 2, 3)).norm() / 2.0;
  EXPECT_NEAR(field.value(x), kernel_value(Kernel::wyvill, q), 1e-14);
  EXPECT_NEAR(field.sample(x).gradient.normalized().dot(-(x - Vec3(1, 2, 3)).normalized()), 1.0, 1e-12);
  const Aabb b = field.bounds();
  EXPECT_NEAR(b.min.x(), -1, 1e-6);
  EXPECT_NEAR(b.max.z(), 5, 1e-6);
  EXPECT_EQ(field.value(Vec3(3.01, 2, 3)), 0.0);
}

// A `weight` in a primitive's keys: linear between them, held outside, the primitive's own
// where a key gives none (here 2 at t = 2), so a part can fade in from 0.
TEST(Field, KeyedWeightIsInterpolatedAndHeld) {
  const Scene scene = parse_scene(R"({"blobtex": 1, "model": {"point": {"center": [0, 0, 0], "radius": 2},
      "weight": 2, "keys": [{"time": 0, "weight": 0}, {"time": 1, "weight": 0.5}, {"time": 2}]}})", "fade.json");
  const Vec3 x(0.6, 0.8, 0);  // q = 0.5
  const double k = kernel_value(Kernel::wyvill, 0.5);
  for (const auto& [t, w] : std::vector<std::pair<double, double>>{
           {-1, 0}, {0, 0}, {0.5, 0.25}, {1, 0.5}, {1.5, 1.25}, {2, 2}, {9, 2}}) {
    SCOPED_TRACE(t);
    const Field field(scene.model, 0.5, t);
    EXPECT_NEAR(field.value(x), w * k, 1e-14);
    EXPECT_NEAR(field.sample(x).gradient.norm(), w * Field(scene.model, 0.5, 2).sample(x).gradient.norm() / 2, 1e-12);
  }
  // Without a weight in any key the primitive keeps its own, and no keyed weights are made.
  const Scene plain = parse_scene(R"({"blobtex": 1, "model": {"point": {"center": [0, 0, 0], "radius": 2},
      "weight": 2, "keys": [{"time": 0}, {"time": 1, "translate": [1, 0, 0]}]}})", "plain.json");
  EXPECT_TRUE(plain.model.primitive.weight_keys.empty());
  EXPECT_NEAR(Field(plain.model, 0.5, 0).value(x), 2 * k, 1e-14);
}

TEST(Field, ScaledPointIsEllipsoid) {
  Node n = primitive(PointSkeleton{Vec3::Zero(), 1.0});
  n.transform.fixed.scale = Vec3(2, 1, 0.5);
  const Field field(n, 0.5);
  // f(x) = k(|S⁻¹x|): (1,0,0) in world is (0.5,0,0) locally.
  EXPECT_NEAR(field.value(Vec3(1, 0, 0)), kernel_value(Kernel::wyvill, 0.5), 1e-14);
  EXPECT_NEAR(field.value(Vec3(0, 0, 0.25)), kernel_value(Kernel::wyvill, 0.5), 1e-14);
}

TEST(Field, TaperedSegmentRadiusFollowsParameter) {
  Node n = primitive(SegmentSkeleton{Vec3(0, 0, 0), Vec3(2, 0, 0), 1.0, 0.5});
  const Field field(n, 0.5);
  // At t = 0.5 the radius is 0.75; a point 0.3 off the axis has q = 0.4.
  EXPECT_NEAR(field.value(Vec3(1, 0.3, 0)), kernel_value(Kernel::wyvill, 0.4), 1e-14);
}

TEST(Field, OperatorsCombineAsDefined) {
  Node a = primitive(PointSkeleton{Vec3(0, 0, 0), 1.0});
  Node b = primitive(PointSkeleton{Vec3(0.5, 0, 0), 1.0});
  const Vec3 x(0.1, 0.2, 0);
  const double fa = Field(a, 0.5).value(x), fb = Field(b, 0.5).value(x);
  EXPECT_NEAR(Field(op(NodeKind::blend, {a, b}), 0.5).value(x), fa + fb, 1e-15);
  EXPECT_NEAR(Field(op(NodeKind::union_, {a, b}), 0.5).value(x), std::max(fa, fb), 1e-15);
  EXPECT_NEAR(Field(op(NodeKind::intersection, {a, b}), 0.5).value(x), std::min(fa, fb), 1e-15);
  EXPECT_NEAR(Field(op(NodeKind::difference, {a, b}), 0.5).value(x), std::min(fa, 1.0 - fb), 1e-15);
  EXPECT_NEAR(Field(op(NodeKind::ricci, {a, b}, 4), 0.5).value(x), std::pow(std::pow(fa, 4) + std::pow(fb, 4), 0.25), 1e-14);
}

TEST(Contributions, TwoPointBlendMidpointIsHalfHalf) {
  Node model = op(NodeKind::blend, {primitive(PointSkeleton{Vec3(-0.5, 0, 0), 1}), primitive(PointSkeleton{Vec3(0.5, 0, 0), 1})});
  const Field field(model, 0.5);
  const auto alpha = field.contributions(Vec3(0, 0.3, 0));
  EXPECT_NEAR(alpha[0], 0.5, 1e-15);
  EXPECT_NEAR(alpha[1], 0.5, 1e-15);
  const Vec3 x(0.2, 0.1, 0);
  const auto a2 = field.contributions(x);
  const double f0 = field.primitive_sample(0, x).value, f1 = field.primitive_sample(1, x).value;
  EXPECT_NEAR(a2[1], f1 / (f0 + f1), 1e-15);
  EXPECT_NEAR(a2[0] + a2[1], 1, 1e-15);
}

TEST(Contributions, UnionAndIntersectionAreOneHot) {
  Node model = op(NodeKind::union_, {primitive(PointSkeleton{Vec3(-0.5, 0, 0), 1}), primitive(PointSkeleton{Vec3(0.5, 0, 0), 1})});
  auto alpha = Field(model, 0.5).contributions(Vec3(0.3, 0, 0));
  EXPECT_EQ(alpha[0], 0.0);
  EXPECT_EQ(alpha[1], 1.0);
  alpha = Field(model, 0.5).contributions(Vec3(0, 0, 0));  // tie: first child
  EXPECT_EQ(alpha[0], 1.0);
  model.kind = NodeKind::intersection;
  alpha = Field(model, 0.5).contributions(Vec3(0.3, 0, 0));
  EXPECT_EQ(alpha[0], 1.0);
}

TEST(Contributions, DifferenceGoesToTheDecidingChild) {
  Node model = op(NodeKind::difference, {primitive(PointSkeleton{Vec3(0, 0, 0), 1}), primitive(PointSkeleton{Vec3(0.6, 0, 0), 0.5})});
  const Field field(model, 0.5);
  EXPECT_EQ(field.contributions(Vec3(-0.3, 0, 0))[0], 1.0);  // b is 0 there: F = F_a
  EXPECT_EQ(field.contributions(Vec3(0.6, 0, 0))[1], 1.0);   // b strong: F = 2c − F_b
}

TEST(Contributions, NestedTreesMultiplyAndEmptyBlendSplitsEvenly) {
  // blend(p0, blend(p1, p2)) at a point where p0 is zero: p1/p2 halves of the inner share.
  Node inner = op(NodeKind::blend, {primitive(PointSkeleton{Vec3(0, 0, 0), 1}), primitive(PointSkeleton{Vec3(0, 0, 0), 1})});
  Node model = op(NodeKind::blend, {primitive(PointSkeleton{Vec3(0.3, 0, 0), 1}), inner});
  const Field field(model, 0.5);
  const Vec3 x(0.1, 0, 0);
  const double f0 = field.primitive_sample(0, x).value, f1 = field.primitive_sample(1, x).value;
  const auto alpha = field.contributions(x);
  const double inner_share = 2 * f1 / (f0 + 2 * f1);
  EXPECT_NEAR(alpha[0], 1 - inner_share, 1e-15);
  EXPECT_NEAR(alpha[1], inner_share / 2, 1e-15);
  EXPECT_NEAR(alpha[2], inner_share / 2, 1e-15);
  const auto far = field.contributions(Vec3(10, 10, 10));  // every child 0
  EXPECT_NEAR(far[0], 0.5, 1e-15);
  EXPECT_NEAR(far[1], 0.25, 1e-15);
}

// Ricci's sum is taken relative to its largest child, so large exponents neither overflow nor
// give NaN gradients (a weight of 1e6 at n = 100 was inf, found by fuzzing): the field tends to
// the largest child, and its gradient to that child's, with the closed form in between.
TEST(Field, RicciWithLargeExponentsStaysFinite) {
  Node a = primitive(PointSkeleton{Vec3(0, 0, 0), 1.0}), b = primitive(PointSkeleton{Vec3(0.5, 0, 0), 1.0});
  a.primitive.weight = 1e6;
  b.primitive.weight = 2e6;
  const Vec3 x(0.2, 0.1, 0);
  const Field fa(a, 0.5), fb(b, 0.5);
  const FieldSample sa = fa.sample(x), sb = fb.sample(x);
  for (const double n : {100.0, 5000.0}) {
    const Field field(op(NodeKind::ricci, {a, b}, n), 0.5);
    const FieldSample s = field.sample(x);
    ASSERT_TRUE(std::isfinite(s.value) && s.gradient.allFinite()) << n;
    const double big = std::max(sa.value, sb.value), small = std::min(sa.value, sb.value);
    const double r = small / big, expected = big * std::pow(1 + std::pow(r, n), 1 / n);  // (Σ vⁿ)^(1/n), scaled
    EXPECT_NEAR(s.value, expected, 1e-9 * expected) << n;
    const Vec3 grad = std::pow(1 + std::pow(r, n), 1 / n - 1) *
                      (sa.value > sb.value ? Vec3(sa.gradient + std::pow(r, n - 1) * sb.gradient)
                                           : Vec3(sb.gradient + std::pow(r, n - 1) * sa.gradient));
    EXPECT_LT((s.gradient - grad).norm(), 1e-9 * grad.norm()) << n;
    const auto alpha = field.contributions(x);
    EXPECT_TRUE(std::isfinite(alpha[0]) && std::isfinite(alpha[1])) << n;
    EXPECT_NEAR(alpha[0] + alpha[1], 1, 1e-12) << n;
  }
}

TEST(Contributions, RicciIsProportionalToPowers) {
  Node model = op(NodeKind::ricci, {primitive(PointSkeleton{Vec3(-0.3, 0, 0), 1}), primitive(PointSkeleton{Vec3(0.4, 0, 0), 1})}, 3);
  const Field field(model, 0.5);
  const Vec3 x(0.1, 0.1, 0);
  const double f0 = field.primitive_sample(0, x).value, f1 = field.primitive_sample(1, x).value;
  EXPECT_NEAR(field.contributions(x)[0], std::pow(f0, 3) / (std::pow(f0, 3) + std::pow(f1, 3)), 1e-14);
}

TEST(Field, NodeTransformsApplyToSubtreeAndCompose) {
  Node p = primitive(PointSkeleton{Vec3(1, 0, 0), 1});
  p.transform.fixed.translate = Vec3(0, 1, 0);
  Node model = op(NodeKind::blend, {p});
  model.transform.fixed.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitZ()));
  const Field field(model, 0.5);
  // Skeleton at (1,0,0) → translated (1,1,0) → rotated 90° about z → (−1,1,0).
  EXPECT_NEAR(field.value(Vec3(-1, 1, 0)), 1.0, 1e-14);
  const Vec3 centre = field.primitive_to_world(0) * Vec3(1, 0, 0);
  EXPECT_LT((centre - Vec3(-1, 1, 0)).norm(), 1e-14);
}

TEST(Field, GridIndexGivesTheSameBitsAsThePlainSum) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  Node flat = op(NodeKind::blend, {});
  for (int i = 0; i < 40; ++i) flat.children.push_back(primitive(PointSkeleton{Vec3(u(rng), u(rng), u(rng)), 0.35}));
  Node nested = op(NodeKind::blend, {flat});  // not flat: evaluated through the tree, no index
  const Field fast(flat, 0.5), plain(nested, 0.5);
  for (int k = 0; k < 2000; ++k) {
    const Vec3 x(1.3 * u(rng), 1.3 * u(rng), 1.3 * u(rng));
    ASSERT_EQ(fast.value(x), plain.value(x));
    const FieldSample a = fast.sample(x), b = plain.sample(x);
    ASSERT_EQ(a.value, b.value);
    ASSERT_LT((a.gradient - b.gradient).norm(), 1e-12);
  }
}

TEST(Field, ProjectionLandsOnTheSurface) {
  Node n = primitive(SegmentSkeleton{Vec3(-1, 0, 0), Vec3(1, 0, 0), 1.0, 1.0});
  const Field field(n, 0.5);
  const Vec3 p = project_to_surface(field, Vec3(0.3, 0.5, 0.2), 6);
  const FieldSample s = field.sample(p);
  EXPECT_LT(std::abs(s.value - 0.5) / s.gradient.norm(), 1e-9);
}

TEST(Keyframes, KeyTimesReproduceKeysAndSlerpHalfway) {
  AnimatedTransform t;
  Keyframe k0, k1;
  k0.time = 0;
  k1.time = 2;
  k0.transform.translate = Vec3(0, 0, 0);
  k1.transform.translate = Vec3(2, 4, 0);
  k1.transform.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitZ()));
  k1.transform.scale = Vec3(3, 3, 3);
  t.keys = {k0, k1};
  EXPECT_TRUE(t.at(0).isApprox(k0.transform.to_affine(), 1e-14));
  EXPECT_TRUE(t.at(2).isApprox(k1.transform.to_affine(), 1e-14));
  EXPECT_TRUE(t.at(-5).isApprox(k0.transform.to_affine(), 1e-14));  // held outside the range
  EXPECT_TRUE(t.at(9).isApprox(k1.transform.to_affine(), 1e-14));
  const TransformSpec mid = t.spec_at(1);
  EXPECT_NEAR(Eigen::AngleAxisd(mid.rotation).angle(), M_PI / 4, 1e-12);
  EXPECT_LT((mid.translate - Vec3(1, 2, 0)).norm(), 1e-14);
  EXPECT_LT((mid.scale - Vec3(2, 2, 2)).norm(), 1e-14);
  // A NaN time (an animation span that overflowed, before the scene refused it) holds the first
  // key; it once read one past the keys (found by fuzzing, under ASan).
  EXPECT_TRUE(t.at(std::nan("")).isApprox(k0.transform.to_affine(), 1e-14));
}

TEST(Keyframes, SlerpTakesTheShorterArc) {
  AnimatedTransform t;
  Keyframe k0, k1;
  k0.time = 0;
  k1.time = 1;
  k0.transform.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.1, Vec3::UnitZ()));
  // The same small turn written with the opposite sign: halfway must stay near 0.1 rad, not swing round.
  Eigen::Quaterniond q(Eigen::AngleAxisd(0.3, Vec3::UnitZ()));
  k1.transform.rotation = Eigen::Quaterniond(-q.w(), -q.x(), -q.y(), -q.z());
  t.keys = {k0, k1};
  EXPECT_NEAR(Eigen::AngleAxisd(t.spec_at(0.5).rotation).angle(), 0.2, 1e-12);
}

TEST(Transform, PivotIsFixedByRotationAndScale) {
  TransformSpec s;
  s.pivot = Vec3(1, 2, 3);
  s.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Vec3(0, 1, 1).normalized()));
  s.scale = Vec3(2, 3, 4);
  s.translate = Vec3(0.5, 0, 0);
  EXPECT_LT((s.to_affine() * s.pivot - (s.pivot + s.translate)).norm(), 1e-14);
}

TEST(Field, HeldCreaseChoicesFollowTheStartSide) {
  Node model = op(NodeKind::union_, {primitive(PointSkeleton{Vec3(-0.4, 0, 0), 1}), primitive(PointSkeleton{Vec3(0.4, 0, 0), 1})});
  const Field field(model, 0.5);
  const Vec3 left(-0.3, 0.2, 0), right(0.35, 0.1, 0);
  const auto held = field.crease_choices(left);
  ASSERT_FALSE(held.empty());
  // At the start point the held field is the field; across the crease it is still the left child's.
  EXPECT_EQ(field.sample(left, held).value, field.sample(left).value);
  EXPECT_NEAR(field.sample(right, held).value, field.primitive_sample(0, right).value, 1e-15);
  EXPECT_LT(field.sample(right, held).value, field.sample(right).value);
  EXPECT_TRUE(Field(op(NodeKind::blend, {primitive(PointSkeleton{Vec3::Zero(), 1})}), 0.5).crease_choices(left).empty());
}

// A walk down nested one-hot operators (sheet, crease_choices) keeps each subtree's value for the
// call (found by fuzzing: evaluating each operator's children afresh made it quadratic in the depth,
// and renders of one primitive under 256 unions took half a minute; the cost is measured by
// bench_field's sheet/nested). At the depth limit the kept values decide as the field does: the
// small points off the surface add nothing at x, so every operator takes the chain (child 0), and
// next to a small point the difference takes it (child 1) and the sheet changes.
TEST(Field, SheetsOfDeeplyNestedOperatorsDecideAsTheFieldDoes) {
  Node model = primitive(PointSkeleton{Vec3::Zero(), 1});
  for (int level = 1; level < SceneLimits::max_depth; ++level)
    model = op(level % 2 ? NodeKind::union_ : NodeKind::difference, {model, primitive(PointSkeleton{Vec3(0.1 * level, 2, 0), 0.5})});
  const Field field(model, 0.5);
  const Vec3 x(0.45, 0.1, 0), y(0.1, 0.45, 0);
  const std::vector<int> choices = field.crease_choices(x);
  int one_hot = 0;
  for (int c : choices) {
    EXPECT_LE(c, 0);
    one_hot += c == 0;
  }
  EXPECT_EQ(one_hot, SceneLimits::max_depth - 1);
  EXPECT_EQ(field.sheet(x), field.sheet(y));
  // The top operator (level max_depth − 1, odd: a union) sits over a difference whose small point
  // is at (0.1·(max_depth − 2), 2, 0): inside the chain's reach there the difference decides by it.
  Node bitten = op(NodeKind::difference, {primitive(PointSkeleton{Vec3::Zero(), 1}), primitive(PointSkeleton{Vec3(0.45, 0, 0), 0.3})});
  for (int level = 2; level < SceneLimits::max_depth; ++level)
    bitten = op(NodeKind::union_, {bitten, primitive(PointSkeleton{Vec3(0.1 * level, 2, 0), 0.5})});
  const Field deep(bitten, 0.5);
  const Vec3 bite(0.42, 0.05, 0), away(-0.45, 0, 0);
  EXPECT_NE(deep.sheet(bite), deep.sheet(away));
  EXPECT_EQ(deep.crease_choices(bite).size(), deep.crease_choices(away).size());
}

TEST(Field, APolylineHoldsTheNearestPieceOfTheStart) {
  // An elbow: piece 0 along x to the corner, piece 1 up y. Inside the bend the nearest piece
  // changes across the bisector x = y (a crease of the gradient); a held start stays on its piece.
  for (Kernel kernel : {Kernel::wyvill, Kernel::metaball}) {
    SCOPED_TRACE(static_cast<int>(kernel));
    const Vec3 a(-1, 0, 0), corner(0, 0, 0), b(0, 1, 0);
    const Field elbow(primitive(PolylineSkeleton{{a, corner, b}, {0.8, 0.8, 0.8}}, kernel), 0.5);
    const Field first(primitive(SegmentSkeleton{a, corner, 0.8, 0.8}, kernel), 0.5);
    const Field second(primitive(SegmentSkeleton{corner, b, 0.8, 0.8}, kernel), 0.5);
    const Vec3 start(-0.30, 0.20, 0.1), across(-0.20, 0.30, 0.1);  // nearest: piece 0, then piece 1
    const auto held = elbow.crease_choices(start);
    ASSERT_EQ(held.size(), 1u);
    EXPECT_EQ(held[0], 0);
    EXPECT_EQ(elbow.crease_choices(across)[0], 1);
    EXPECT_EQ(elbow.sample(start, held).value, elbow.sample(start).value);
    const FieldSample h = elbow.sample(across, held), one = first.sample(across), free = elbow.sample(across);
    EXPECT_NEAR(h.value, one.value, 1e-15);
    EXPECT_LT((h.gradient - one.gradient).norm(), 1e-14);
    EXPECT_NEAR(free.value, second.sample(across).value, 1e-15);
    EXPECT_GT((h.gradient - free.gradient).norm(), 0.1);  // the crease's jump is what is held off
    // The same hold for a particle of the primitive's own field.
    EXPECT_EQ(elbow.primitive_piece(0, start), 0);
    EXPECT_EQ(elbow.primitive_sample(0, across, 0).value, h.value);
    EXPECT_EQ(elbow.primitive_sample(0, across, -1).value, elbow.primitive_sample(0, across).value);
  }
  EXPECT_EQ(Field(primitive(SegmentSkeleton{}), 0.5).primitive_piece(0, Vec3::Zero()), -1);
}

TEST(Field, AHeldPolylineInAFlatBlendMatchesTheTreeWalk) {
  // A flat blend takes its own loop over nearby primitives; the same blend nested one level
  // deeper goes through the tree. Both hold the polyline's piece alike.
  const Node elbow = primitive(PolylineSkeleton{{Vec3(-1, 0, 0), Vec3::Zero(), Vec3(0, 1, 0)}, {0.8, 0.8, 0.8}});
  const Node blob = primitive(PointSkeleton{Vec3(0.6, 0.6, 0.2), 0.7});
  const Field flat(op(NodeKind::blend, {elbow, blob}), 0.5);
  const Field tree(op(NodeKind::blend, {op(NodeKind::blend, {elbow}), blob}), 0.5);
  const Vec3 start(-0.30, 0.20, 0.1), across(-0.20, 0.30, 0.1);
  const auto held_flat = flat.crease_choices(start), held_tree = tree.crease_choices(start);
  ASSERT_FALSE(held_flat.empty());
  ASSERT_FALSE(held_tree.empty());
  const FieldSample a = flat.sample(across, held_flat), b = tree.sample(across, held_tree);
  EXPECT_NEAR(a.value, b.value, 1e-15);
  EXPECT_LT((a.gradient - b.gradient).norm(), 1e-14);
  EXPECT_GT(std::abs(a.value - flat.sample(across).value), 1e-3);  // the hold changes the value here
}

// Support surfaces: frames, implicit values, closest/centre points and (u,v) against DESIGN §2.
#include "blobtex/support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

using namespace blobtex;

namespace {

constexpr double pi = std::numbers::pi;

Vec3 random_unit(std::mt19937& rng) {
  std::normal_distribution<double> n;
  Vec3 d;
  do d = Vec3(n(rng), n(rng), n(rng));
  while (d.norm() < 1e-3);
  return d.normalized();
}

void expect_near(const Vec3& a, const Vec3& b, double tol) {
  EXPECT_LT((a - b).norm(), tol) << "a = " << a.transpose() << ", b = " << b.transpose();
}

void expect_rotation_taking_z_to(const Mat3& r, const Vec3& axis) {
  EXPECT_LT((r.transpose() * r - Mat3::Identity()).norm(), 1e-12);
  EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
  expect_near(r.col(2), axis.normalized(), 1e-12);
}

// A rotation + translation + uniform scale.
Affine similarity(double scale) {
  Affine m = Affine::Identity();
  m.translate(Vec3(0.4, -2.5, 3.0));
  m.rotate(Eigen::AngleAxisd(1.1, Vec3(1, 2, -0.5).normalized()));
  m.scale(scale);
  return m;
}

}  // namespace

TEST(Sphere, UvMatchesSphericalCoordinates) {
  std::mt19937 rng(7);
  const SphereShape shape{Vec3(0.5, -1.0, 2.0), 1.7};
  const SupportSurface t(shape);
  for (int k = 0; k < 200; ++k) {
    const Vec3 d = random_unit(rng);
    const Vec2 uv = t.uv(shape.center + shape.radius * d);
    EXPECT_NEAR(uv.x(), std::atan2(d.y(), d.x()) / (2 * pi) + 0.5, 1e-12);
    EXPECT_NEAR(uv.y(), std::acos(d.z()) / pi, 1e-12);
  }
  // Poles and a point on the +x meridian: v = 0 at +z, 1 at −z, u = 0.5 at +x.
  EXPECT_NEAR(t.uv(shape.center + Vec3(0, 0, 1.7)).y(), 0.0, 1e-12);
  EXPECT_NEAR(t.uv(shape.center - Vec3(0, 0, 1.7)).y(), 1.0, 1e-12);
  EXPECT_NEAR(t.uv(shape.center + Vec3(1.7, 0, 0)).x(), 0.5, 1e-12);
  EXPECT_NEAR(t.uv(shape.center + Vec3(0, 1.7, 0)).x(), 0.75, 1e-12);
}

TEST(Sphere, ImplicitIsSignedDistance) {
  std::mt19937 rng(8);
  const SphereShape shape{Vec3(-1, 2, 0.25), 2.0};
  const SupportSurface t(shape);
  for (int k = 0; k < 100; ++k) {
    const Vec3 d = random_unit(rng);
    for (double dist : {0.1, 1.0, 1.999, 2.0, 2.5, 7.0}) {
      const Vec3 x = shape.center + dist * d;
      EXPECT_NEAR(t.implicit(x), dist - 2.0, 1e-12);
      if (dist < 2.0) { EXPECT_TRUE(t.inside(x)); }
      if (dist > 2.0) { EXPECT_FALSE(t.inside(x)); }
    }
  }
  EXPECT_NEAR(t.implicit(shape.center), -2.0, 1e-15);
}

TEST(Sphere, ClosestAndCenterPoints) {
  std::mt19937 rng(9);
  const SphereShape shape{Vec3(3, 0, -1), 0.8};
  const SupportSurface t(shape);
  for (int k = 0; k < 100; ++k) {
    const Vec3 d = random_unit(rng);
    for (double dist : {0.05, 0.8, 3.0}) {
      const Vec3 c = t.closest_point(shape.center + dist * d);
      EXPECT_NEAR((c - shape.center).norm(), 0.8, 1e-12);
      expect_near((c - shape.center) / 0.8, d, 1e-12);  // on the ray from the centre
      EXPECT_NEAR(t.implicit(c), 0.0, 1e-12);
    }
    expect_near(t.center_point(shape.center + 2 * d), shape.center, 1e-15);
  }
  // Degenerate: the centre itself maps to the +z pole, and its uv is finite.
  expect_near(t.closest_point(shape.center), shape.center + Vec3(0, 0, 0.8), 1e-15);
  const Vec2 uv = t.uv(shape.center);
  EXPECT_DOUBLE_EQ(uv.x(), 0.5);
  EXPECT_DOUBLE_EQ(uv.y(), 0.0);
  EXPECT_DOUBLE_EQ(t.size(), 0.8);
}

// Under a placement, implicit and uv are those of the unplaced shape at the mapped-back point
// (shape units); the world signed distance is scale × implicit.
TEST(Sphere, PlacementMovesEverything) {
  std::mt19937 rng(10);
  const double s = 2.5;
  const SphereShape shape{Vec3(0.3, 0.2, -0.1), 1.2};
  const Affine m = similarity(s);
  const SupportSurface placed(shape, m), plain(shape);
  EXPECT_NEAR(placed.placement_scale(), s, 1e-12);
  EXPECT_NEAR(placed.size(), s * 1.2, 1e-12);
  std::uniform_real_distribution<double> dist(0.1, 3.0);
  for (int k = 0; k < 100; ++k) {
    const Vec3 p = shape.center + dist(rng) * random_unit(rng);
    const Vec3 x = m * p;
    EXPECT_NEAR(placed.implicit(x), plain.implicit(p), 1e-12);
    EXPECT_NEAR(placed.implicit(x), (p - shape.center).norm() - 1.2, 1e-12);
    EXPECT_NEAR(s * placed.implicit(x), (x - m * shape.center).norm() - s * 1.2, 1e-11);
    const Vec2 a = placed.uv(x), b = plain.uv(p);
    EXPECT_NEAR(a.x(), b.x(), 1e-12);
    EXPECT_NEAR(a.y(), b.y(), 1e-12);
    expect_near(placed.closest_point(x), m * plain.closest_point(p), 1e-11);
    expect_near(placed.center_point(x), m * shape.center, 1e-12);
    expect_near(placed.to_canonical(x), p - shape.center, 1e-12);
    expect_near(placed.from_canonical(p - shape.center), x, 1e-12);
  }
}

TEST(Frame, ShortestArcRotations) {
  // +x: a quarter turn about +y, so the frame's x is −z.
  const Mat3 rx = frame_for_axis(Vec3(1, 0, 0));
  expect_rotation_taking_z_to(rx, Vec3(1, 0, 0));
  expect_near(rx.col(0), Vec3(0, 0, -1), 1e-15);
  expect_near(rx.col(1), Vec3(0, 1, 0), 1e-15);
  // +y: a quarter turn about −x.
  const Mat3 ry = frame_for_axis(Vec3(0, 3, 0));  // not unit on purpose
  expect_rotation_taking_z_to(ry, Vec3(0, 1, 0));
  expect_near(ry.col(0), Vec3(1, 0, 0), 1e-15);
  EXPECT_EQ(frame_for_axis(Vec3(0, 0, 2)), Mat3::Identity());
  // −z, exactly and nearly: a half-turn about x.
  const Mat3 half = Vec3(1, -1, -1).asDiagonal();
  EXPECT_EQ(frame_for_axis(Vec3(0, 0, -1)), half);
  EXPECT_EQ(frame_for_axis(Vec3(1e-14, -2e-14, -1)), half);
  // Close to −z but beyond the snap: still an exact rotation onto the axis.
  expect_rotation_taking_z_to(frame_for_axis(Vec3(1e-7, 0, -1)), Vec3(1e-7, 0, -1));
  expect_rotation_taking_z_to(frame_for_axis(Vec3(0, 1e-11, -1)), Vec3(0, 1e-11, -1));
  std::mt19937 rng(11);
  for (int k = 0; k < 200; ++k) {
    const Vec3 a = random_unit(rng);
    const Mat3 r = frame_for_axis(a);
    expect_rotation_taking_z_to(r, a);
    // Shortest arc: the rotation axis is perpendicular to both z and a, so z × a is fixed.
    const Vec3 v = Vec3::UnitZ().cross(a);
    if (v.norm() > 1e-6) expect_near(r * v, v, 1e-12);
  }
  EXPECT_EQ(frame_for_axis(Vec3::Zero()), Mat3::Identity());
}

TEST(Cylinder, AlongXUvAndDistances) {
  const Vec3 c(1, 2, 3);
  const CylinderShape shape{c, Vec3(1, 0, 0), 0.5, 4.0};
  const SupportSurface t(shape);
  // Frame columns for axis +x: x' = −z, y' = +y, z' = +x.
  const Vec3 ex(0, 0, -1), ey(0, 1, 0), ez(1, 0, 0);
  for (double theta : {-3.0, -1.5, -0.2, 0.0, 0.7, 2.0, 3.1}) {
    for (double z : {-2.0, -0.5, 0.0, 1.25, 2.0}) {
      const Vec3 p = c + 0.5 * std::cos(theta) * ex + 0.5 * std::sin(theta) * ey + z * ez;
      const Vec2 uv = t.uv(p);
      EXPECT_NEAR(uv.x(), theta / (2 * pi) + 0.5, 1e-12);
      EXPECT_NEAR(uv.y(), z / 4.0 + 0.5, 1e-12);
      EXPECT_NEAR(t.implicit(p), 0.0, 1e-12);
      // Off the surface along the radial direction: implicit = radial distance − r.
      const Vec3 radial = std::cos(theta) * ex + std::sin(theta) * ey;
      EXPECT_NEAR(t.implicit(c + z * ez + 1.3 * radial), 0.8, 1e-12);
      EXPECT_NEAR(t.implicit(c + z * ez + 0.1 * radial), -0.4, 1e-12);
      expect_near(t.closest_point(c + z * ez + 1.3 * radial), p, 1e-12);
      expect_near(t.center_point(c + z * ez + 1.3 * radial), c + z * ez, 1e-12);
    }
  }
  // Infinite for crossing tests: far along the axis is still inside.
  EXPECT_NEAR(t.implicit(c + Vec3(100, 0.1, 0)), -0.4, 1e-12);
  // On the axis the closest point is the frame's +x side.
  expect_near(t.closest_point(c + Vec3(0.7, 0, 0)), c + Vec3(0.7, 0, 0) + 0.5 * ex, 1e-12);
  EXPECT_DOUBLE_EQ(t.size(), 0.5);
}

TEST(Cylinder, AlongMinusZ) {
  const CylinderShape shape{Vec3::Zero(), Vec3(0, 0, -1), 2.0, 1.0};
  const SupportSurface t(shape);
  // Frame diag(1,−1,−1): the angle runs clockwise seen from +z, and v grows downwards.
  EXPECT_NEAR(t.uv(Vec3(2, 0, 0)).x(), 0.5, 1e-12);
  EXPECT_NEAR(t.uv(Vec3(0, -2, 0)).x(), 0.75, 1e-12);
  EXPECT_NEAR(t.uv(Vec3(0, 2, 0)).x(), 0.25, 1e-12);
  EXPECT_NEAR(t.uv(Vec3(2, 0, -0.25)).y(), 0.75, 1e-12);
  EXPECT_NEAR(t.uv(Vec3(2, 0, 0.5)).y(), 0.0, 1e-12);
  expect_near(t.center_point(Vec3(5, -3, 0.3)), Vec3(0, 0, 0.3), 1e-15);
}

TEST(Cylinder, ArbitraryAxisAndPlacement) {
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> uni(-1, 1);
  for (int k = 0; k < 50; ++k) {
    const Vec3 a = random_unit(rng), c(uni(rng), uni(rng), uni(rng));
    const CylinderShape shape{c, a, 0.9, 2.0};
    const Affine m = similarity(0.5);
    const SupportSurface plain(shape), placed(shape, m);
    const Mat3 r = frame_for_axis(a);
    const double theta = pi * uni(rng), z = uni(rng);
    const Vec3 p = c + r * Vec3(0.9 * std::cos(theta), 0.9 * std::sin(theta), z);
    for (const Vec2& uv : {plain.uv(p), placed.uv(m * p)}) {
      EXPECT_NEAR(uv.x(), theta / (2 * pi) + 0.5, 1e-12);
      EXPECT_NEAR(uv.y(), z / 2.0 + 0.5, 1e-12);
    }
    // Nearest axis point of an arbitrary point, in world and placed.
    const Vec3 x = c + Vec3(uni(rng), uni(rng), uni(rng)) * 3;
    const Vec3 foot = c + (x - c).dot(a) * a;
    expect_near(plain.center_point(x), foot, 1e-12);
    expect_near(placed.center_point(m * x), m * foot, 1e-12);
    EXPECT_NEAR(plain.implicit(x), (x - foot).norm() - 0.9, 1e-12);
    EXPECT_NEAR(placed.implicit(m * x), (x - foot).norm() - 0.9, 1e-12);
    EXPECT_NEAR(placed.size(), 0.45, 1e-12);
  }
}

TEST(Plane, UvImplicitAndFrame) {
  const Vec3 p0(1, -1, 2);
  const PlaneShape shape{p0, Vec3(0, 0, 1), std::nullopt, Vec2(2, 3)};
  const SupportSurface t(shape);
  for (double a : {-1.5, 0.0, 0.5, 4.0})
    for (double b : {-2.0, 0.25, 3.0}) {
      const Vec2 uv = t.uv(p0 + Vec3(a, b, 0));
      EXPECT_NEAR(uv.x(), a / 2, 1e-12);
      EXPECT_NEAR(uv.y(), b / 3, 1e-12);
      for (double h : {-5.0, -0.1, 0.0, 0.3}) {
        const Vec3 x = p0 + Vec3(a, b, h);
        EXPECT_NEAR(t.implicit(x), h, 1e-12);
        expect_near(t.closest_point(x), p0 + Vec3(a, b, 0), 1e-12);
        // The "centre" lies behind both x and the plane, straight down the normal.
        const Vec3 m = t.center_point(x);
        expect_near((x - m).normalized(), Vec3(0, 0, 1), 1e-12);
        EXPECT_LT(t.implicit(m), std::min(h, 0.0));
      }
    }
  EXPECT_DOUBLE_EQ(t.size(), 3.0);
}

TEST(Plane, UAxisHonoured) {
  const Vec3 p0(0.5, 0.5, 0.5), n = Vec3(1, 1, 0).normalized();
  // u_axis not quite in the plane: its in-plane projection is used.
  const Vec3 u_axis(-1, 1, 0.0);
  const PlaneShape shape{p0, n, Vec3(u_axis + 0.3 * n), Vec2(0.5, 0.25)};
  const SupportSurface t(shape);
  const Vec3 ex = u_axis.normalized(), ey = n.cross(ex);  // (0, 0, 1)
  expect_near(ey, Vec3(0, 0, 1), 1e-15);
  for (double a : {-1.0, 0.2})
    for (double b : {-0.3, 0.7})
      for (double h : {-0.4, 0.0, 1.1}) {
        const Vec3 x = p0 + a * ex + b * ey + h * n;
        EXPECT_NEAR(t.implicit(x), h, 1e-12);
        if (h == 0) {
          const Vec2 uv = t.uv(x);
          EXPECT_NEAR(uv.x(), a / 0.5, 1e-12);
          EXPECT_NEAR(uv.y(), b / 0.25, 1e-12);
        }
      }
  // Without u_axis the frame's x is used: for normal (1,1,0)/√2 the shortest-arc frame.
  const SupportSurface d(PlaneShape{p0, n, std::nullopt, Vec2(1, 1)});
  const Mat3 r = frame_for_axis(n);
  const Vec2 uv = d.uv(p0 + 0.3 * r.col(0) - 0.2 * r.col(1));
  EXPECT_NEAR(uv.x(), 0.3, 1e-12);
  EXPECT_NEAR(uv.y(), -0.2, 1e-12);
  // A u_axis along the normal has no in-plane part: the frame's x is kept.
  const SupportSurface e(PlaneShape{p0, n, Vec3(2 * n), Vec2(1, 1)});
  EXPECT_NEAR(e.uv(p0 + r.col(0)).x(), 1.0, 1e-12);
}

TEST(Plane, Placed) {
  const Affine m = similarity(3.0);
  const PlaneShape shape{Vec3(0, 0, 1), Vec3(0, 0, -1), Vec3(1, 0, 0), Vec2(1, 2)};
  const SupportSurface placed(shape, m), plain(shape);
  for (const Vec3& p : {Vec3(0.2, 0.3, 1.0), Vec3(-1, 2, 0.5), Vec3(3, -1, 4)}) {
    EXPECT_NEAR(placed.implicit(m * p), 1.0 - p.z(), 1e-12);  // normal −z: inside is above
    const Vec2 a = placed.uv(m * p), b = plain.uv(p);
    EXPECT_NEAR(a.x(), b.x(), 1e-12);
    EXPECT_NEAR(a.y(), b.y(), 1e-12);
    // u along +x, y = z × x = (0,0,−1) × (1,0,0) = (0,−1,0).
    EXPECT_NEAR(b.x(), p.x(), 1e-12);
    EXPECT_NEAR(b.y(), -p.y() / 2, 1e-12);
    const Vec3 world_normal = (m.linear() * Vec3(0, 0, -1)).normalized();
    expect_near((m * p - placed.center_point(m * p)).normalized(), world_normal, 1e-12);
  }
  EXPECT_NEAR(placed.size(), 6.0, 1e-12);
}

// SupportSurface::line_crossing (the tracer's stride lookahead): analytic cases of each kind,
// then random lines through placed shapes, sheared too: g_T is 0 at the crossing, keeps its
// sign before it, and a line that never crosses keeps its sign along its first 20 units.
TEST(Support, LineCrossingIsTheFirstSignChange) {
  const SupportSurface ball(SphereShape{Vec3::Zero(), 1}), tube(CylinderShape{}), floor(PlaneShape{});
  constexpr double none = std::numeric_limits<double>::infinity();
  EXPECT_NEAR(ball.line_crossing(Vec3(3, 0, 0), Vec3(-1, 0, 0)), 2.0, 1e-15);
  EXPECT_NEAR(ball.line_crossing(Vec3(3, 0, 0), Vec3(-2, 0, 0)), 1.0, 1e-15);  // t, not distance
  EXPECT_NEAR(ball.line_crossing(Vec3::Zero(), Vec3(0, 1, 0)), 1.0, 1e-15);    // from inside: out
  EXPECT_EQ(ball.line_crossing(Vec3(3, 2, 0), Vec3(-1, 0, 0)), none);          // passes by
  EXPECT_EQ(ball.line_crossing(Vec3(3, 0, 0), Vec3(1, 0, 0)), none);           // moves away
  EXPECT_EQ(tube.line_crossing(Vec3(0.5, 0, 0), Vec3(0, 0, 1)), none);         // along the axis
  EXPECT_NEAR(tube.line_crossing(Vec3(2, 0, 5), Vec3(-1, 0, 0.3)), 1.0, 1e-15);
  EXPECT_NEAR(floor.line_crossing(Vec3(0, 0, 2), Vec3(1, 0, -0.5)), 4.0, 1e-15);
  EXPECT_EQ(floor.line_crossing(Vec3(0, 0, 2), Vec3(1, 0, 0)), none);

  std::mt19937 rng(31);
  std::uniform_real_distribution<double> uni(-1, 1);
  Affine shear = similarity(0.7);
  shear.linear() *= Mat3{{1, 0.3, 0}, {0, 1.2, 0}, {0.1, 0, 0.9}};
  int crossed = 0, missed = 0;
  for (const Affine& m : {Affine(Affine::Identity()), similarity(2.0), shear})
    for (const SupportShape& shape :
         {SupportShape(SphereShape{Vec3(0.2, 0, -0.1), 1.3}), SupportShape(CylinderShape{Vec3::Zero(), Vec3(1, 1, 0).normalized(), 0.8, 2}),
          SupportShape(PlaneShape{Vec3(0, 0.5, 0), Vec3(0, 0, 1), std::nullopt, Vec2(1, 1)}),
          SupportShape(TorusShape{Vec3(0.1, 0, 0.2), Vec3(1, 0, 1).normalized(), 1.5, 0.6}),
          SupportShape(CapsuleShape{Vec3(-0.8, 0.3, 0), Vec3(0.9, -0.2, 0.6), 0.7})})
      for (int k = 0; k < 200; ++k) {
        const SupportSurface t(shape, m);
        const Vec3 x = m * Vec3(3 * uni(rng), 3 * uni(rng), 3 * uni(rng)), d = random_unit(rng) * (0.5 + uni(rng) + 1);
        const double at = t.line_crossing(x, d), g0 = t.implicit(x);
        const double end = at == none ? 20 / d.norm() : at;
        for (int j = 1; j < 200; ++j)  // no crossing before
          ASSERT_GT(g0 * t.implicit(x + (end * j / 200) * d), 0) << "line " << k << " at " << end * j / 200;
        if (at == none) {
          ++missed;
          continue;
        }
        ++crossed;
        ASSERT_GT(at, 0);
        EXPECT_NEAR(t.implicit(x + at * d), 0, 1e-9) << "line " << k;
        EXPECT_LT(g0 * t.implicit(x + (at * (1 + 1e-6) + 1e-6) * d), 0) << "line " << k << ": no sign change";
      }
  EXPECT_GT(crossed, 500);
  EXPECT_GT(missed, 200);
}

// implicit() at many points (the batch tracer's step ends) against one point at a time: the
// same bits for every kind of shape, placed or not, at a count that is no multiple of a vector.
TEST(Support, ImplicitAtManyPointsHasTheOnePointBits) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> uni(-3, 3);
  constexpr std::size_t n = 67;
  std::vector<double> x(n), y(n), z(n), g(n);
  for (std::size_t k = 0; k < n; ++k) x[k] = uni(rng), y[k] = uni(rng), z[k] = uni(rng);
  x[0] = y[0] = z[0] = 0;  // the sphere's centre, the cylinder's axis: square roots of 0
  int shapes = 0;
  for (const Affine& m : {Affine(Affine::Identity()), similarity(1.7)})
    for (const SupportShape& shape :
         {SupportShape(SphereShape{Vec3::Zero(), 1.3}), SupportShape(CylinderShape{Vec3::Zero(), Vec3(1, 1, 0).normalized(), 0.8, 2}),
          SupportShape(PlaneShape{Vec3(0, 0.5, 0), Vec3(0, 0, 1), std::nullopt, Vec2(1, 1)}),
          SupportShape(TorusShape{Vec3(0.1, 0, 0.2), Vec3(1, 0, 1).normalized(), 1.5, 0.6}),
          SupportShape(CapsuleShape{Vec3(-0.8, 0.3, 0), Vec3(0.9, -0.2, 0.6), 0.7})}) {
      const SupportSurface t(shape, m);
      std::fill(g.begin(), g.end(), std::numeric_limits<double>::quiet_NaN());
      t.implicit(PointArrays{x.data(), y.data(), z.data(), n}, g.data());
      for (std::size_t k = 0; k < n; ++k) {
        const double one = t.implicit(Vec3(x[k], y[k], z[k]));
        ASSERT_EQ(std::memcmp(&g[k], &one, sizeof(double)), 0) << "shape " << shapes << ", point " << k << ": " << g[k] << " vs " << one;
      }
      ++shapes;
    }
  EXPECT_EQ(shapes, 10);
}

// The torus (not in DESIGN §2; support.hpp): u around the axis, v around the tube, 0.5 on the
// outer equator; g_T the exact signed distance, ρ the distance from the axis.
TEST(Torus, UvMatchesTheAnglesAndImplicitIsSignedDistance) {
  const double R = 2, r = 0.5;
  const SupportSurface t(TorusShape{Vec3::Zero(), Vec3::UnitZ(), R, r});
  // (angle around the axis φ, around the tube θ, distance from the core circle d)
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> angle(-pi + 1e-9, pi - 1e-9), dist(0.01, 1.9);
  for (int k = 0; k < 500; ++k) {
    const double phi = angle(rng), theta = angle(rng), d = dist(rng);
    const double rho = R + d * std::cos(theta);
    const Vec3 x(rho * std::cos(phi), rho * std::sin(phi), d * std::sin(theta));
    EXPECT_NEAR(t.implicit(x), d - r, 1e-12) << k;
    const Vec2 uv = t.uv(x);
    EXPECT_NEAR(uv.x(), phi / (2 * pi) + 0.5, 1e-12) << k;
    EXPECT_NEAR(uv.y(), theta / (2 * pi) + 0.5, 1e-12) << k;
  }
  expect_near(Vec3(t.uv(Vec3(R + r, 0, 0)).x(), t.uv(Vec3(R + r, 0, 0)).y(), 0), Vec3(0.5, 0.5, 0), 1e-15);
  EXPECT_NEAR(t.uv(Vec3(R, 0, r)).y(), 0.75, 1e-15);   // the top of the tube
  EXPECT_NEAR(t.uv(Vec3(R, 0, -r)).y(), 0.25, 1e-15);  // its bottom
  EXPECT_NEAR(t.uv(Vec3(0, R, 0)).x(), 0.75, 1e-15);
  EXPECT_NEAR(t.implicit(Vec3::Zero()), R - r, 1e-15);  // the centre: R from the core circle
  EXPECT_NEAR(t.implicit(Vec3(R, 0, 0)), -r, 1e-15);    // the core circle
  EXPECT_NEAR(t.size(), R + r, 1e-15);
}

// closest_point lies on T, |g_T| away, along the line from the core circle; centre_point is the
// nearest core-circle point; their degenerate cases (axis, core circle) as documented.
TEST(Torus, ClosestAndCenterPoints) {
  const double R = 1.5, r = 0.4;
  const SupportSurface t(TorusShape{Vec3::Zero(), Vec3::UnitZ(), R, r});
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> uni(-2.5, 2.5);
  for (int k = 0; k < 300; ++k) {
    const Vec3 x(uni(rng), uni(rng), 0.5 * uni(rng));
    const Vec3 c = t.closest_point(x), m = t.center_point(x);
    EXPECT_NEAR(t.implicit(c), 0, 1e-12) << k;
    EXPECT_NEAR((x - c).norm(), std::abs(t.implicit(x)), 1e-12) << k;
    EXPECT_NEAR(std::hypot(m.x(), m.y()), R, 1e-12) << k;
    EXPECT_NEAR(m.z(), 0, 1e-15) << k;
    EXPECT_NEAR(Vec2(m.x(), m.y()).normalized().dot(Vec2(x.x(), x.y()).normalized()), 1, 1e-12) << k;
    EXPECT_NEAR((c - m).normalized().dot((x - m).normalized()), 1, 1e-9) << k;  // one line
  }
  // On the axis: the +x side, towards the point from the core circle's +x point.
  expect_near(t.closest_point(Vec3(0, 0, 1)), Vec3(R, 0, 0) + r * Vec3(-R, 0, 1).normalized(), 1e-15);
  expect_near(t.closest_point(Vec3::Zero()), Vec3(R - r, 0, 0), 1e-15);
  expect_near(t.closest_point(Vec3(0, R, 0)), Vec3(0, R + r, 0), 1e-15);  // on the core: outside
  expect_near(t.center_point(Vec3(0, 0, 3)), Vec3(R, 0, 0), 1e-15);
}

// A torus along another axis, placed by a similarity: the shape's values at the mapped points.
TEST(Torus, PlacedAlongAnAxis) {
  const TorusShape shape{Vec3(1, 0, 0), Vec3(0, 1, 0), 1, 0.25};
  const Affine m = similarity(3.0);
  const SupportSurface local(shape), placed(shape, m);
  const Mat3 frame = frame_for_axis(Vec3(0, 1, 0));
  const Vec3 on = Vec3(1, 0, 0) + frame * Vec3(1.25, 0, 0);  // the outer equator, +x of the frame
  EXPECT_NEAR(local.implicit(on), 0, 1e-15);
  EXPECT_NEAR(local.uv(on).y(), 0.5, 1e-15);
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> uni(-2, 2);
  for (int k = 0; k < 100; ++k) {
    const Vec3 x(uni(rng), uni(rng), uni(rng));
    const Vec3 world = m * x;
    EXPECT_NEAR(placed.implicit(world), local.implicit(x), 1e-12);
    EXPECT_NEAR((placed.uv(world) - local.uv(x)).norm(), 0, 1e-12);
    expect_near(placed.closest_point(world), m * local.closest_point(x), 1e-11);
    expect_near(placed.center_point(world), m * local.center_point(x), 1e-11);
  }
  EXPECT_NEAR(placed.size(), 3.75, 1e-12);
}

// Analytic crossings of the torus: through the tube, across the hole, from inside, missing it.
TEST(Torus, LineCrossings) {
  const SupportSurface t(TorusShape{Vec3::Zero(), Vec3::UnitZ(), 2, 0.5});
  constexpr double none = std::numeric_limits<double>::infinity();
  EXPECT_NEAR(t.line_crossing(Vec3(5, 0, 0), Vec3(-1, 0, 0)), 2.5, 1e-11);        // the outer equator
  EXPECT_NEAR(t.line_crossing(Vec3(0, 0, 0), Vec3(1, 0, 0)), 1.5, 1e-11);         // from the hole
  EXPECT_NEAR(t.line_crossing(Vec3(2, 0, 0), Vec3(0, 0, 1)), 0.5, 1e-11);         // from the core, up
  EXPECT_NEAR(t.line_crossing(Vec3(2, 0, 3), Vec3(0, 0, -2)), 1.25, 1e-11);       // t, not distance
  EXPECT_NEAR(t.line_crossing(Vec3(2.4, 0, 0), Vec3(-1, 0, 0)), 0.9, 1e-11);      // inside: out
  EXPECT_EQ(t.line_crossing(Vec3(0, 0, 3), Vec3(0, 0, -1)), none);                // down the axis
  EXPECT_EQ(t.line_crossing(Vec3(5, 0, 0.6), Vec3(-1, 0, 0)), none);              // over the top
  EXPECT_EQ(t.line_crossing(Vec3(5, 0, 0), Vec3(1, 0, 0)), none);                 // away
  EXPECT_EQ(t.line_crossing(Vec3(5, 0, 0), Vec3(0, 0, 0)), none);
  // Tangent to the top (z = 0.5 over the core) from outside: it touches without crossing.
  EXPECT_EQ(t.line_crossing(Vec3(5, 0, 0.5), Vec3(-1, 0, 0)), none);
  // Just below it, the line cuts the tube twice on each side of the hole: the first is at
  // x = 2 + √(0.5² − 0.499²), where ρ − R = √(r² − z²).
  EXPECT_NEAR(t.line_crossing(Vec3(5, 0, 0.499), Vec3(-1, 0, 0)), 3 - std::sqrt(0.25 - 0.499 * 0.499), 1e-12);
  // From the far side of the hole's first tube: out of it, then across the hole to the next.
  EXPECT_NEAR(t.line_crossing(Vec3(1.6, 0, 0), Vec3(-1, 0, 0)), 0.1, 1e-12);
  EXPECT_NEAR(t.line_crossing(Vec3(1.4, 0, 0), Vec3(-1, 0, 0)), 1.4 + 1.5, 1e-12);
}

// The capsule (not in DESIGN §2; support.hpp): u around the axis as the cylinder's, v the arc
// length along a meridian from the tip beyond a (0) to the tip beyond b (1); g_T the exact
// signed distance from the segment less the radius.
TEST(Capsule, UvIsTheMeridiansArcLengthAndImplicitIsSignedDistance) {
  const double h = 1.5, r = 0.5, length = pi * r + 2 * h;  // a half length h, the meridian's length
  const SupportSurface t(CapsuleShape{Vec3(0, 0, -h), Vec3(0, 0, h), r});
  std::mt19937 rng(6);
  std::uniform_real_distribution<double> angle(-pi + 1e-9, pi - 1e-9), dist(0.01, 2), along(-1, 1), polar(0, pi / 2);
  for (int k = 0; k < 600; ++k) {
    const double phi = angle(rng), d = dist(rng);
    const Vec3 around(std::cos(phi), std::sin(phi), 0);
    Vec3 x;
    double s;  // the arc length of x's projection onto T, from the tip beyond a
    switch (k % 3) {
      case 0: {  // beside the side
        const double z = h * along(rng);
        x = d * around + Vec3(0, 0, z);
        s = 0.5 * pi * r + h + z;
        break;
      }
      case 1: {  // beyond a, at angle θ from the −z axis
        const double theta = polar(rng);
        x = Vec3(0, 0, -h) + d * (std::sin(theta) * around - std::cos(theta) * Vec3::UnitZ());
        s = r * theta;
        break;
      }
      default: {  // beyond b
        const double theta = polar(rng);
        x = Vec3(0, 0, h) + d * (std::sin(theta) * around + std::cos(theta) * Vec3::UnitZ());
        s = length - r * theta;
      }
    }
    EXPECT_NEAR(t.implicit(x), d - r, 1e-12) << k;
    const Vec2 uv = t.uv(x);
    EXPECT_NEAR(uv.x(), phi / (2 * pi) + 0.5, 1e-12) << k;
    EXPECT_NEAR(uv.y(), s / length, 1e-12) << k;
    // The closest point lies on T, |g_T| away, on the line from the segment's nearest point,
    // which is the centre point; the closest point has the uv of x.
    const Vec3 c = t.closest_point(x), m = t.center_point(x);
    EXPECT_NEAR(t.implicit(c), 0, 1e-12) << k;
    EXPECT_NEAR((x - c).norm(), std::abs(d - r), 1e-12) << k;
    EXPECT_NEAR(m.x(), 0, 1e-15);
    EXPECT_NEAR(m.y(), 0, 1e-15);
    EXPECT_NEAR(m.z(), std::clamp(x.z(), -h, h), 1e-15) << k;
    EXPECT_NEAR((t.uv(c) - uv).norm(), 0, 1e-12) << k;
  }
  EXPECT_NEAR(t.uv(Vec3(0, 0, -h - r)).y(), 0, 1e-15);  // the poles
  EXPECT_NEAR(t.uv(Vec3(0, 0, h + r)).y(), 1, 1e-15);
  EXPECT_NEAR(t.uv(Vec3(r, 0, -h)).y(), 0.5 * pi * r / length, 1e-15);  // where cap meets side
  EXPECT_NEAR(t.uv(Vec3(0, -r, 0)).x(), 0.25, 1e-15);
  EXPECT_NEAR(t.implicit(Vec3(0, 0, 0.3)), -r, 1e-15);  // on the segment
  expect_near(t.closest_point(Vec3(0, 0, 0.3)), Vec3(r, 0, 0.3), 1e-15);  // its +x side
  EXPECT_NEAR(t.size(), h + r, 1e-15);
}

// A capsule from a to b along another direction, placed by a similarity: the shape's values at
// the mapped points; its axis runs from a to b (v grows towards b).
TEST(Capsule, PlacedFromAToB) {
  const CapsuleShape shape{Vec3(1, 0, 0), Vec3(1, 2, 0), 0.25};
  const SupportSurface local(shape), placed(shape, similarity(3.0));
  EXPECT_NEAR(local.uv(Vec3(1, -0.25, 0)).y(), 0, 1e-15);  // the tip beyond a
  EXPECT_NEAR(local.uv(Vec3(1, 2.25, 0)).y(), 1, 1e-15);   // beyond b
  EXPECT_NEAR(local.uv(Vec3(1.25, 1, 0)).y(), 0.5, 1e-15);  // the middle of the side
  EXPECT_NEAR(local.implicit(Vec3(1, 1, 0.25)), 0, 1e-15);
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> uni(-2, 3);
  for (int k = 0; k < 100; ++k) {
    const Vec3 x(uni(rng), uni(rng), uni(rng)), world = similarity(3.0) * x;
    EXPECT_NEAR(placed.implicit(world), local.implicit(x), 1e-12);
    EXPECT_NEAR((placed.uv(world) - local.uv(x)).norm(), 0, 1e-12);
    expect_near(placed.closest_point(world), similarity(3.0) * local.closest_point(x), 1e-11);
    expect_near(placed.center_point(world), similarity(3.0) * local.center_point(x), 1e-11);
  }
  EXPECT_NEAR(placed.size(), 3 * 1.25, 1e-12);
}

// Analytic crossings of the capsule: into the side, into a cap, along the axis, from inside,
// passing by the side and by a cap.
TEST(Capsule, LineCrossings) {
  const SupportSurface t(CapsuleShape{Vec3(0, 0, -1), Vec3(0, 0, 1), 0.5});
  constexpr double none = std::numeric_limits<double>::infinity();
  EXPECT_NEAR(t.line_crossing(Vec3(3, 0, 0.2), Vec3(-1, 0, 0)), 2.5, 1e-15);       // the side
  EXPECT_NEAR(t.line_crossing(Vec3(0, 0, 4), Vec3(0, 0, -2)), 1.25, 1e-15);        // down the axis onto b's tip
  EXPECT_NEAR(t.line_crossing(Vec3(0, 0, 0), Vec3(0, 0, 1)), 1.5, 1e-15);          // inside: out through the tip
  EXPECT_NEAR(t.line_crossing(Vec3(0, 0, 0.9), Vec3(1, 0, 0)), 0.5, 1e-15);        // inside: out of the side
  // Into b's cap off the axis: |(x, 0, 1 + 3 − t) − (0, 0, 1)| = 0.5 with x = 0.3.
  EXPECT_NEAR(t.line_crossing(Vec3(0.3, 0, 4), Vec3(0, 0, -1)), 3 - 0.4, 1e-12);
  EXPECT_EQ(t.line_crossing(Vec3(0.6, 0, 4), Vec3(0, 0, -1)), none);               // beside it all
  EXPECT_EQ(t.line_crossing(Vec3(3, 0, 1.6), Vec3(-1, 0, 0)), none);               // over b's tip
  EXPECT_EQ(t.line_crossing(Vec3(3, 0, 0), Vec3(1, 0, 0)), none);                  // away
  // Diagonally in through a's cap: from (1, 0, −2) towards the axis at 45° down-left, the
  // line x = 1 − s, z = −2 + s meets |(x, z + 1)| = 0.5 at s = 1 − 0.5/√2 (…on the cap's sphere).
  EXPECT_NEAR(t.line_crossing(Vec3(1, 0, -2), Vec3(-1, 0, 1)), 1 - 0.5 / std::sqrt(2), 1e-12);
}

// Particle tracer: motion models, integrators, crossing, coasting and lost particles (paper §3).
#include "blobtex/particles.hpp"
#include "particles/particle.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

using namespace blobtex;

namespace {

Node point_blob(const Vec3& c, double radius) {
  Node n;
  n.primitive.skeleton = PointSkeleton{c, radius};
  return n;
}

// Radius at which the Wyvill kernel equals c.
double wyvill_iso_radius(double c) {
  double lo = 0, hi = 1;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (kernel_value(Kernel::wyvill, mid) > c ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

std::vector<Vec3> directions(int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  std::vector<Vec3> out;
  while (static_cast<int>(out.size()) < count) {
    Vec3 d(g(rng), g(rng), g(rng));
    d.normalize();
    if (std::abs(d.z()) < 0.95) out.push_back(d);  // away from the poles
  }
  return out;
}

Vec2 spherical_uv(const Vec3& d) {
  return {std::atan2(d.y(), d.x()) / (2 * M_PI) + 0.5, std::acos(std::clamp(d.z(), -1.0, 1.0)) / M_PI};
}

TraceSettings settings_for(MotionModel m, Integrator i) {
  TraceSettings s;
  s.motion = m;
  s.integrator = i;
  s.step = 0.01;
  s.max_step = 0.05;
  s.error_tolerance = 1e-9;
  s.crossing_tolerance = 1e-9;
  s.viscosity = 1;
  s.max_steps = 100000;
  s.max_length = 20;
  return s;
}

double wrap_distance(double a, double b) {
  const double d = std::abs(a - b);
  return std::min(d, 1 - d);
}

}  // namespace

TEST(Tracer, LonePointMapsToSphericalCoordinatesForEveryModelAndIntegrator) {
  const Vec3 c(0.2, -0.1, 0.3);
  Node blob = point_blob(c, 1.0);
  const Field field(blob, 0.5);
  const double r0 = wyvill_iso_radius(0.5);
  const SupportSurface support(SphereShape{c, 0.8});
  for (MotionModel m : {MotionModel::kinematic, MotionModel::dynamic, MotionModel::electric})
    for (Integrator i : {Integrator::euler, Integrator::rk4, Integrator::rk45}) {
      const ParticleTracer tracer({&field, -1, {}}, support, settings_for(m, i));
      for (const Vec3& d : directions(40, 11)) {
        const TraceResult r = tracer.trace(c + r0 * d);
        ASSERT_EQ(r.outcome, Outcome::reached) << int(m) << " " << int(i);
        const Vec2 expected = spherical_uv(d);
        EXPECT_LT(wrap_distance(r.uv.x(), expected.x()), 1e-6) << int(m) << " " << int(i);
        EXPECT_NEAR(r.uv.y(), expected.y(), 1e-6) << int(m) << " " << int(i);
        EXPECT_NEAR((r.hit - c).norm(), 0.8, 1e-8);
      }
    }
}

TEST(Tracer, SegmentWithCoaxialCylinderMapsToAngleAndHeightOutwardAndInward) {
  Node blob;
  blob.primitive.skeleton = SegmentSkeleton{Vec3(0, 0, -1.5), Vec3(0, 0, 1.5), 1.0, 1.0};
  const Field field(blob, 0.5);
  const double r0 = wyvill_iso_radius(0.5);
  const double height = 2.0;
  for (double support_radius : {0.8, 0.25}) {  // outside the surface (outward flow), inside it (inward)
    const SupportSurface support(CylinderShape{Vec3::Zero(), Vec3::UnitZ(), support_radius, height});
    for (MotionModel m : {MotionModel::kinematic, MotionModel::dynamic, MotionModel::electric}) {
      const ParticleTracer tracer({&field, -1, {}}, support, settings_for(m, Integrator::rk45));
      std::mt19937 rng(5);
      std::uniform_real_distribution<double> angle(-M_PI, M_PI), z(-0.9, 0.9);
      for (int k = 0; k < 30; ++k) {
        const double a = angle(rng), h = z(rng);
        const TraceResult r = tracer.trace(Vec3(r0 * std::cos(a), r0 * std::sin(a), h));
        ASSERT_EQ(r.outcome, Outcome::reached);
        EXPECT_LT(wrap_distance(r.uv.x(), a / (2 * M_PI) + 0.5), 1e-5);
        EXPECT_NEAR(r.uv.y(), h / height + 0.5, 1e-5);
      }
    }
  }
}

namespace {

// Closed-form field line of the scaled point blob: x_k(τ) = x_k(0)·exp(τ/s_k²); returns where it
// meets the sphere |x| = radius.
Vec3 ellipsoid_hit(const Vec3& x0, const Vec3& s, double radius) {
  auto at = [&](double tau) {
    return Vec3(x0.x() * std::exp(tau / (s.x() * s.x())), x0.y() * std::exp(tau / (s.y() * s.y())),
                x0.z() * std::exp(tau / (s.z() * s.z())));
  };
  double lo = 0, hi = 10;
  for (int i = 0; i < 300; ++i) {
    const double mid = 0.5 * (lo + hi);
    (at(mid).norm() < radius ? lo : hi) = mid;
  }
  return at(0.5 * (lo + hi));
}

struct EllipsoidCase {
  Node blob;
  Vec3 scale{1.2, 1.0, 0.8};
  double support_radius = 0.7;  // encloses the surface, stays inside the kernel's reach
  std::vector<Vec3> starts;
  EllipsoidCase() {
    blob = point_blob(Vec3::Zero(), 1.0);
    blob.transform.fixed.scale = scale;
    const double q0 = wyvill_iso_radius(0.5);
    for (const Vec3& d : directions(12, 3)) starts.push_back(q0 * Vec3(scale.array() * d.array()));
  }
  double max_error(const Field& field, const TraceSettings& s) const {
    const SupportSurface support(SphereShape{Vec3::Zero(), support_radius});
    const ParticleTracer tracer({&field, -1, {}}, support, s);
    double worst = 0;
    for (const Vec3& x0 : starts) {
      const TraceResult r = tracer.trace(x0);
      EXPECT_EQ(r.outcome, Outcome::reached);
      worst = std::max(worst, (r.hit - ellipsoid_hit(x0, scale, support_radius)).norm());
    }
    return worst;
  }
};

}  // namespace

TEST(Tracer, ScaledBlobFollowsTheClosedFormFieldLine) {
  EllipsoidCase e;
  const Field field(e.blob, 0.5);
  TraceSettings s = settings_for(MotionModel::kinematic, Integrator::rk45);
  s.error_tolerance = 1e-10;
  s.crossing_tolerance = 1e-12;
  EXPECT_LT(e.max_error(field, s), 1e-5);
}

TEST(Tracer, Rk4ErrorFallsSixteenfoldAndEulerTwofoldWhenTheStepHalves) {
  EllipsoidCase e;
  const Field field(e.blob, 0.5);
  TraceSettings s = settings_for(MotionModel::kinematic, Integrator::rk4);
  s.crossing_tolerance = 1e-13;
  s.step = 0.04;
  const double rk4_coarse = e.max_error(field, s);
  s.step = 0.02;
  const double rk4_fine = e.max_error(field, s);
  EXPECT_GT(rk4_coarse / rk4_fine, 11.0) << rk4_coarse << " " << rk4_fine;
  EXPECT_LT(rk4_coarse / rk4_fine, 22.0) << rk4_coarse << " " << rk4_fine;
  s.integrator = Integrator::euler;
  s.step = 0.004;
  const double euler_coarse = e.max_error(field, s);
  s.step = 0.002;
  const double euler_fine = e.max_error(field, s);
  EXPECT_GT(euler_coarse / euler_fine, 1.7) << euler_coarse << " " << euler_fine;
  EXPECT_LT(euler_coarse / euler_fine, 2.4) << euler_coarse << " " << euler_fine;
}

TEST(Tracer, Rk45MeetsItsTolerance) {
  EllipsoidCase e;
  const Field field(e.blob, 0.5);
  for (double tol : {1e-6, 1e-8}) {
    TraceSettings s = settings_for(MotionModel::kinematic, Integrator::rk45);
    s.error_tolerance = tol;
    s.crossing_tolerance = 1e-13;
    // Global error stays within a small multiple of the per-step tolerance over the ~10–40 steps.
    EXPECT_LT(e.max_error(field, s), 10 * tol) << tol;
  }
}

TEST(Tracer, ParticlesCoastBeyondTheKernelReachAndStillArrive) {
  const Vec3 c(0, 0, 0);
  Node blob = point_blob(c, 1.0);
  const Field field(blob, 0.5);
  const double r0 = wyvill_iso_radius(0.5);
  const SupportSurface support(SphereShape{c, 2.5});  // the field is 0 beyond radius 1
  for (Integrator i : {Integrator::euler, Integrator::rk4, Integrator::rk45}) {
    const ParticleTracer tracer({&field, -1, {}}, support, settings_for(MotionModel::kinematic, i));
    TraceCounts counts;
    for (const Vec3& d : directions(20, 2)) {
      const TraceResult r = tracer.trace(c + r0 * d);
      counts.add(r);
      const Vec2 expected = spherical_uv(d);
      EXPECT_LT(wrap_distance(r.uv.x(), expected.x()), 1e-6);
      EXPECT_NEAR(r.uv.y(), expected.y(), 1e-6);
    }
    EXPECT_EQ(counts.coasted, 20);
    EXPECT_EQ(counts.lost, 0);
  }
}

// Beyond the kernel's reach the field is flat, and particles stride to T on their line with no
// field evaluations: a support 4× as far costs the same evaluations and still maps radially.
// (Euler steps on: one evaluation a step is cheaper than a stride's segment test.)
TEST(Tracer, FlatSpaceCostsNoFieldEvaluations) {
  const Vec3 c(0.1, -0.2, 0.3);
  Node blob = point_blob(c, 1.0);
  const Field field(blob, 0.5);
  const double r0 = wyvill_iso_radius(0.5);
  const SupportSurface near_support(SphereShape{c, 2.5}), far_support(SphereShape{c, 10});
  for (MotionModel m : {MotionModel::kinematic, MotionModel::dynamic})
    for (Integrator i : {Integrator::rk4, Integrator::rk45}) {
      const TraceSettings s = settings_for(m, i);
      const ParticleTracer near_tracer({&field, -1, {}}, near_support, s), far_tracer({&field, -1, {}}, far_support, s);
      for (const Vec3& d : directions(8, 5)) {
        const TraceResult a = near_tracer.trace(c + r0 * d), b = far_tracer.trace(c + r0 * d);
        EXPECT_EQ(a.field_evaluations, b.field_evaluations);
        EXPECT_LT(b.field_evaluations, 2000);  // stepping 9 flat units at max_step 0.05 would take 180 steps
        EXPECT_LT((b.hit - (c + 10 * d)).norm(), 1e-6);
        const Vec2 expected = spherical_uv(d);
        EXPECT_LT(wrap_distance(b.uv.x(), expected.x()), 1e-7);
        EXPECT_NEAR(b.uv.y(), expected.y(), 1e-7);
        EXPECT_EQ(b.outcome, Outcome::coasted);
      }
    }
}

// A support thinner than a step is not stepped over: a particle that strides out through flat
// space at steps of up to 0.5 meets a torus tube of radius 0.02 across its line where it
// enters it, for every integrator; so does one that takes integration steps in a field, and
// a path that only passes beside the tube is still lost.
TEST(Tracer, AThinSupportIsNotSteppedOver) {
  const Vec3 c(0, 0, 0);
  Node blob = point_blob(c, 1.0);
  const Field field(blob, 0.5);
  const double r0 = wyvill_iso_radius(0.5);
  const SupportSurface tube(TorusShape{Vec3(4, 0, 0), Vec3::UnitZ(), 1, 0.02});  // across +x at 2.98 … 3.02
  for (Integrator i : {Integrator::euler, Integrator::rk4, Integrator::rk45}) {
    TraceSettings s = settings_for(MotionModel::kinematic, i);
    s.max_step = 0.5;
    s.direction = Direction::outward;
    const ParticleTracer tracer({&field, -1, {}}, tube, s);
    const TraceResult r = tracer.trace(Vec3(r0, 0, 0));
    EXPECT_NE(r.outcome, Outcome::lost) << int(i);
    EXPECT_LT((r.hit - Vec3(2.98, 0, 0)).norm(), 1e-6) << int(i) << ": " << r.hit.transpose();
    const TraceResult beside = tracer.trace(Vec3(0, r0, 0));  // out along +y: the tube is not there
    EXPECT_EQ(beside.outcome, Outcome::lost) << int(i);
  }
  // Inside the blob's reach: a tube across the line at 0.6, steps of up to 0.5 in the field.
  const SupportSurface inner(TorusShape{Vec3(1.6, 0, 0), Vec3::UnitZ(), 1, 0.005});
  TraceSettings s = settings_for(MotionModel::kinematic, Integrator::rk45);
  s.max_step = 0.5;
  s.step = 0.5;
  s.error_tolerance = 1e-3;
  s.direction = Direction::outward;
  const TraceResult r = ParticleTracer({&field, -1, {}}, inner, s).trace(Vec3(r0, 0, 0));
  EXPECT_NE(r.outcome, Outcome::lost);  // (coasted: a long step's last stages lie beyond the reach)
  EXPECT_LT((r.hit - Vec3(0.595, 0, 0)).norm(), 1e-6) << r.hit.transpose();
}

// Stage 0 of a step sits where the particle is. Its sample is not taken again where the
// particle already has it: at the start, after a rejected rk45 step, on every step of a
// fixed-step integrator's crossing bisection, and at the end of an accepted rk45 step, whose last
// stage was evaluated there (Dormand–Prince's first-same-as-last). rk45 finds the crossing on its
// continuous extension, with no evaluations at all. Inside the blob's reach (no flat strides),
// with every rk45 step accepted, a step then costs exactly 6 evaluations (7 without the reuse)
// and the crossing's trials none.
TEST(Tracer, StepsReuseTheSampleWhereTheParticleAlreadyIs) {
  const Vec3 c(0.2, -0.1, 0.3);
  Node blob = point_blob(c, 1.0);
  const Field field(blob, 0.5);
  const double r0 = wyvill_iso_radius(0.5);
  ASSERT_NEAR(r0, 0.5, 1e-12);
  const SupportSurface support(SphereShape{c, 0.8});
  for (MotionModel m : {MotionModel::kinematic, MotionModel::dynamic, MotionModel::electric}) {
    TraceSettings loose = settings_for(m, Integrator::rk45);
    loose.error_tolerance = 1;  // every step accepted
    loose.record_path = true;
    const ParticleTracer rk45({&field, -1, {}}, support, loose);
    TraceSettings redo = loose;  // DESIGN §2's bisection: each halving re-integrates, at 6 evaluations
    redo.crossing = Crossing::reintegrate;
    const ParticleTracer rk45_redo({&field, -1, {}}, support, redo);
    TraceSettings coarse = settings_for(m, Integrator::euler);
    coarse.step = coarse.max_step = 0.07;  // a few steps, then a bisection of the last one
    const ParticleTracer euler({&field, -1, {}}, support, coarse);
    for (const Vec3& d : directions(8, 3)) {
      const TraceResult a = rk45.trace(c + r0 * d);
      ASSERT_EQ(a.outcome, Outcome::reached);
      const int integration_steps = static_cast<int>(a.path.size()) - 1;  // the path: start, steps, hit
      EXPECT_GT(integration_steps, 2);
      EXPECT_EQ(a.field_evaluations, 6 * integration_steps) << int(m);
      // The crossing on the continuous extension: a few Illinois trials, not ~25 halvings.
      EXPECT_GE(a.steps - integration_steps, 1) << int(m);
      EXPECT_LE(a.steps - integration_steps, 8) << int(m);
      EXPECT_LT(std::abs((a.hit - c).norm() - 0.8), 1e-9);
      const TraceResult r = rk45_redo.trace(c + r0 * d);
      ASSERT_EQ(r.outcome, Outcome::reached);
      EXPECT_EQ(r.path.size(), a.path.size());
      EXPECT_GT(r.steps, integration_steps + 15) << int(m);  // ~25 halvings of the last step to 1e-9
      EXPECT_EQ(r.field_evaluations, 6 * r.steps) << int(m);
      EXPECT_LT((r.hit - a.hit).norm(), 1e-6) << int(m);  // both within the tolerances of the true crossing
      // Euler: one evaluation per integration step but the first (the start's sample), none
      // per bisection step.
      const TraceResult b = euler.trace(c + r0 * d);
      ASSERT_EQ(b.outcome, Outcome::reached);
      if (m != MotionModel::dynamic) {  // unit speed: 5 steps of 0.07 to cross r = 0.8 from r0 = 0.5
        EXPECT_EQ(b.field_evaluations, 4) << int(m);
      }
      EXPECT_GT(b.steps, b.field_evaluations + 20) << int(m);  // ~26 bisection steps to 1e-9
    }
  }
}

// The continuous extension of an rk45 step on x' = ω × x (a rotation; exact solution known): exact
// at the ends, slope h·k at both, and fourth order in between (halving h divides the midpoint
// error by about 2⁵).
TEST(Tracer, Rk45ContinuousExtensionIsFourthOrder) {
  const Vec3 omega(0.3, -0.5, 0.8), x0(1.0, 0.4, -0.2);
  const auto exact = [&](double t) { return Vec3(Eigen::AngleAxisd(t * omega.norm(), omega.normalized()) * x0); };
  const auto midpoint_error = [&](double h) {
    detail::State k[7];
    for (int i = 0; i < 7; ++i) {
      Vec3 x = x0;
      for (int j = 0; j < i; ++j) x += h * detail::kA[i][j] * k[j].head<3>();
      k[i].setZero();
      k[i].head<3>() = omega.cross(x);
    }
    Vec3 x1 = x0;
    for (int j = 0; j < 6; ++j) x1 += h * detail::kA[6][j] * k[j].head<3>();
    const detail::DenseStep dense = detail::dense_step(x0, x1, h, k);
    EXPECT_EQ((dense.at(0) - x0).norm(), 0.0);
    EXPECT_LT((dense.at(1) - x1).norm(), 1e-15);
    const double e = 1e-7;  // slopes at the ends, by one-sided differences
    EXPECT_LT(((dense.at(e) - dense.at(0)) / e - h * k[0].head<3>()).norm(), 1e-6 * h);
    EXPECT_LT(((dense.at(1) - dense.at(1 - e)) / e - h * k[6].head<3>()).norm(), 1e-6 * h);
    return (dense.at(0.5) - exact(0.5 * h)).norm();
  };
  const double coarse = midpoint_error(0.4), fine = midpoint_error(0.2);
  EXPECT_GT(coarse, 1e-9);  // not exact: a real interpolant
  std::printf("continuous extension midpoint error: h = 0.4 %.3g, h = 0.2 %.3g, ratio %.1f\n", coarse, fine, coarse / fine);
  EXPECT_GT(coarse / fine, 20.0);
  EXPECT_LT(coarse / fine, 45.0);
}

TEST(Tracer, UnreachableSupportLosesParticlesAndGivesTheClosestPoint) {
  Node blob = point_blob(Vec3::Zero(), 1.0);
  const Field field(blob, 0.5);
  const double r0 = wyvill_iso_radius(0.5);
  const SupportSurface support(SphereShape{Vec3(0, 0, 10), 0.5});  // encloses nothing of the object
  TraceSettings s = settings_for(MotionModel::kinematic, Integrator::rk4);
  s.max_steps = 3000;
  const ParticleTracer tracer({&field, -1, {}}, support, s);
  TraceCounts counts;
  for (const Vec3& d : directions(10, 4)) {
    const Vec3 x0 = r0 * d;
    const TraceResult r = tracer.trace(x0);
    counts.add(r);
    ASSERT_EQ(r.outcome, Outcome::lost);
    const Vec3 expected = Vec3(0, 0, 10) + 0.5 * (x0 - Vec3(0, 0, 10)).normalized();
    EXPECT_LT((r.hit - expected).norm(), 1e-12);
    EXPECT_TRUE(r.uv.allFinite());
  }
  EXPECT_EQ(counts.lost, 10);
}

// A void of flat space enclosed by supports: 12 blobs on an icosahedron's vertices, whose
// supports (radius 2.4 at distance 3) close around F = 0 at the centre. A particle from the
// inner surface flows outward into the void and coasts from wall to wall; it can never reach T.
// The confinement check loses it after 2 048 path points (it ran to max_steps before, 20 000);
// particles from the outer surface still arrive, and a batch gives the same bits.
TEST(Tracer, AParticleInAVoidOfFlatSpaceIsLostLongBeforeMaxSteps) {
  Node shell;
  shell.kind = NodeKind::blend;
  const double p = (1 + std::sqrt(5.0)) / 2;
  for (int a : {-1, 1})
    for (int b : {-1, 1})
      for (const Vec3& v : {Vec3(0, a, b * p), Vec3(a, b * p, 0), Vec3(b * p, 0, a)})
        shell.children.push_back(point_blob(3 * v.normalized(), 2.4));
  const double iso = 0.1;
  const Field field(shell, iso);
  ASSERT_EQ(field.sample(Vec3::Zero()).gradient.norm(), 0.0);
  const SupportSurface support(SphereShape{Vec3::Zero(), 8});
  TraceSettings s = settings_for(MotionModel::kinematic, Integrator::rk45);
  s.max_steps = 20000;
  s.max_length = 1e6;  // only the step limit or the confinement check can end it
  const ParticleTracer tracer({&field, -1, {}}, support, s);
  // Where F crosses iso along d, between radii lo (F < iso) and hi, or the reverse.
  const auto crossing = [&](const Vec3& d, double lo, double hi) {
    const bool rising = field.value(lo * d) < iso;
    for (int i = 0; i < 100; ++i) {
      const double mid = 0.5 * (lo + hi);
      ((field.value(mid * d) < iso) == rising ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi) * d;
  };
  std::vector<Vec3> inner;
  for (const Vec3& d : directions(4, 11)) {
    const Vec3 x0 = crossing(d, 0, 3);
    inner.push_back(x0);
    const TraceResult r = tracer.trace(x0);
    EXPECT_EQ(r.outcome, Outcome::lost);
    EXPECT_LT(r.steps, 8000);
    EXPECT_GT(r.length, 20.0);  // it did travel: lost to confinement, not to a stall
    EXPECT_LT((r.hit - 8 * x0.normalized()).norm(), 1e-12);  // T's closest point to the start
    const TraceResult outer = tracer.trace(crossing(d, 3, 8));
    EXPECT_NE(outer.outcome, Outcome::lost);
    EXPECT_NEAR(outer.hit.norm(), 8, 1e-6);
  }
  std::vector<TraceResult> batch(inner.size());
  tracer.trace(inner, batch);
  for (std::size_t k = 0; k < inner.size(); ++k) {
    const TraceResult one = tracer.trace(inner[k]);
    EXPECT_EQ(batch[k].outcome, one.outcome);
    EXPECT_EQ(batch[k].steps, one.steps);
    EXPECT_EQ(batch[k].length, one.length);
  }
}

// A particle that coasts out of one blob into another's support meets the unit force's jump at
// the support's edge; rk45 retries the step there with the linear estimate of a jump's error
// rather than by factors of 0.2 (187 evaluations for this particle before, 97 now), and the
// particle is turned away from the second blob and still reaches T.
TEST(Tracer, EnteringASupportFromFlatSpaceTakesFewRetries) {
  Node pair;
  pair.kind = NodeKind::blend;
  pair.children.push_back(point_blob(Vec3::Zero(), 1.0));
  pair.children.push_back(point_blob(Vec3(2.5, 0.8, 0), 1.0));
  const Field field(pair, 0.5);
  const SupportSurface support(SphereShape{Vec3::Zero(), 6});
  const TraceSettings s = settings_for(MotionModel::kinematic, Integrator::rk45);
  const ParticleTracer tracer({&field, -1, {}}, support, s);
  const Vec3 x0(wyvill_iso_radius(0.5), 0, 0);  // its line along +x meets the second support at (1.9, 0, 0)
  const TraceResult r = tracer.trace(x0);
  EXPECT_EQ(r.outcome, Outcome::coasted);
  EXPECT_LT(r.field_evaluations, 130);
  EXPECT_NEAR(r.hit.norm(), 6, 1e-6);
  EXPECT_LT(r.hit.y(), -3.0);  // turned away from the blob at y = 0.8 (straight on it would hit (6, 0, 0))
  std::vector<TraceResult> batch(1);
  tracer.trace(std::span(&x0, 1), batch);
  EXPECT_EQ(batch[0].hit, r.hit);
  EXPECT_EQ(batch[0].field_evaluations, r.field_evaluations);
}

TEST(Tracer, RecordedPathStartsAtTheStartAndEndsAtTheHit) {
  Node blob = point_blob(Vec3::Zero(), 1.0);
  const Field field(blob, 0.5);
  const SupportSurface support(SphereShape{Vec3::Zero(), 0.9});
  TraceSettings s = settings_for(MotionModel::dynamic, Integrator::rk4);
  s.record_path = true;
  const Vec3 x0(wyvill_iso_radius(0.5), 0, 0);
  const TraceResult r = ParticleTracer({&field, -1, {}}, support, s).trace(x0);
  ASSERT_GE(r.path.size(), 3u);
  EXPECT_EQ(r.path.front(), x0);
  EXPECT_EQ(r.path.back(), r.hit);
  double length = 0;
  for (std::size_t k = 1; k < r.path.size(); ++k) length += (r.path[k] - r.path[k - 1]).norm();
  EXPECT_NEAR(length, r.length, 1e-9);
}

TEST(Tracer, ForcedDirectionOverridesTheSideRule) {
  Node blob = point_blob(Vec3::Zero(), 1.0);
  const Field field(blob, 0.5);
  const SupportSurface support(SphereShape{Vec3::Zero(), 0.3});  // inside the surface: auto flows inward
  TraceSettings s = settings_for(MotionModel::kinematic, Integrator::rk45);
  s.max_length = 3;
  const Vec3 x0(wyvill_iso_radius(0.5), 0, 0);
  EXPECT_EQ(ParticleTracer({&field, -1, {}}, support, s).trace(x0).outcome, Outcome::reached);
  s.direction = Direction::outward;  // away from T: never gets there
  EXPECT_EQ(ParticleTracer({&field, -1, {}}, support, s).trace(x0).outcome, Outcome::lost);
}

// KinematicLanes (the batch tracer's kinematic rk45 arithmetic) against Dormand–Prince 5(4)
// written out here from its tableau. Each lane has a linear gradient field ∇F = M x + c of its
// own; its step's end and error agree within 1e-13, its step factor is 0.9 (tol/error)^0.2
// clamped to [0.2, 5]; a particle gets the same bits in any slot; a lane whose ∇F vanishes
// coasts on its last direction, all seven stages flat.
TEST(Tracer, KinematicLanesTakeDormandPrinceSteps) {
  const double a[7][6] = {{},
                          {0.2},
                          {3 / 40.0, 9 / 40.0},
                          {44 / 45.0, -56 / 15.0, 32 / 9.0},
                          {19372 / 6561.0, -25360 / 2187.0, 64448 / 6561.0, -212 / 729.0},
                          {9017 / 3168.0, -355 / 33.0, 46732 / 5247.0, 49 / 176.0, -5103 / 18656.0},
                          {35 / 384.0, 0, 500 / 1113.0, 125 / 192.0, -2187 / 6784.0, 11 / 84.0}};
  const double b4[7] = {5179 / 57600.0, 0, 7571 / 16695.0, 393 / 640.0, -92097 / 339200.0, 187 / 2100.0, 1 / 40.0};
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1, 1);
  const auto vec = [&] { return Vec3(u(rng), u(rng), u(rng)); };
  struct Lane {
    detail::LaneStart start;
    Mat3 m;
    Vec3 c;
    Vec3 gradient(const Vec3& x) const { return m * x + c; }
  };
  // One whole block and part of a second: the last block has unused lanes.
  constexpr std::size_t w = detail::kLanes;
  std::vector<Lane> lanes(w + 3);
  for (Lane& l : lanes) {
    l.m = Mat3::Identity() + 0.6 * Mat3::Random();
    l.c = vec();
    l.start.x = vec();
    l.start.h = 0.05 + 0.2 * std::abs(u(rng));
    l.start.s = u(rng) < 0 ? -1 : 1;
    l.start.vanishing = 1e-9;
    l.start.last_direction = vec().normalized();
    l.start.g0 = l.gradient(l.start.x);
    l.start.last_error = u(rng) < -0.5 ? 0.0 : 1e-6 * std::abs(u(rng));  // none yet, or one within tol
  }
  lanes[3].m.setZero(), lanes[3].c.setZero(), lanes[3].start.g0.setZero();  // flat
  lanes[w + 1] = lanes[0];  // the same particle in another block
  constexpr double tol = 1e-6;

  detail::KinematicLanes kl;
  kl.reset(lanes.size());
  for (std::size_t m = 0; m < lanes.size(); ++m) kl.load(m, lanes[m].start);
  kl.start_forces();
  // Arrays with room for two blocks (the lanes store whole vectors of kLanes).
  std::vector<double> x(2 * w), y(2 * w), z(2 * w), v(2 * w), gx(2 * w), gy(2 * w), gz(2 * w);
  for (int i = 1; i < 7; ++i) {
    kl.stage_points(i, {x.data(), y.data(), z.data()});
    for (std::size_t m = 0; m < lanes.size(); ++m) {
      const Vec3 g = lanes[m].gradient(Vec3(x[m], y[m], z[m]));
      gx[m] = g.x(), gy[m] = g.y(), gz[m] = g.z();
    }
    kl.stage_forces(i, {v.data(), gx.data(), gy.data(), gz.data()});
  }
  kl.finish(tol);

  for (std::size_t m = 0; m < lanes.size(); ++m) {
    const Lane& l = lanes[m];
    const double h = l.start.h;
    Vec3 k[7];
    int flat = 0;
    for (int i = 0; i < 7; ++i) {
      Vec3 x = l.start.x;
      for (int j = 0; j < i; ++j) x += h * a[i][j] * k[j];
      const Vec3 g = i == 0 ? l.start.g0 : l.gradient(x);
      if (g.norm() > l.start.vanishing) k[i] = l.start.s * g.normalized();
      else k[i] = l.start.last_direction, ++flat;
    }
    // The error as the weighted sum of the stages (x5 − x4 would lose ~8 digits to cancellation).
    Vec3 x5 = l.start.x, difference = Vec3::Zero();
    for (int i = 0; i < 7; ++i) {
      const double b5 = i < 6 ? a[6][i] : 0;
      x5 += h * b5 * k[i];
      difference += h * (b5 - b4[i]) * k[i];
    }
    const double error = difference.norm();
    const detail::LaneStep step = kl.step(m);
    EXPECT_LT((step.end - x5).norm(), 1e-13) << "lane " << m;
    // The error's weights sum to 0 and its terms cancel to ~1e-5 of their size: 1e-10 relative.
    EXPECT_NEAR(step.error, error, 1e-9 * error + 1e-17) << "lane " << m;
    // Rejected: 0.9 (tol/e)^0.2. Accepted: PI control, 0.9 (tol/e)^0.17 (max(last, 1e-4 tol)/tol)^0.04.
    const double last = std::max(l.start.last_error, 1e-4 * tol) / tol;
    const double factor = step.error > tol ? std::clamp(0.9 * std::pow(tol / step.error, 0.2), 0.2, 5.0)
                          : step.error > 0 ? std::clamp(0.9 * std::pow(tol / step.error, 0.17) * std::pow(last, 0.04), 0.2, 5.0)
                                           : 5.0;
    EXPECT_NEAR(step.factor, factor, 1e-14) << "lane " << m << ", error " << step.error;
    EXPECT_EQ(step.flat_stages, flat) << "lane " << m;
    // How far and which way: Vec3::norm() and normalized() of end − x, to the bit.
    const Vec3 moved = step.end - l.start.x, way = moved.normalized();
    EXPECT_EQ(step.moved, moved.norm()) << "lane " << m;
    EXPECT_EQ(std::memcmp(step.direction.data(), way.data(), sizeof(Vec3)), 0) << "lane " << m;
    for (int i = 0; i < 7; ++i) EXPECT_LT((kl.force(m, i) - k[i]).norm(), 1e-13) << "lane " << m << " stage " << i;
  }
  EXPECT_EQ(kl.step(3).flat_stages, 7);
  const detail::LaneStep first = kl.step(0), again = kl.step(w + 1);
  EXPECT_EQ(std::memcmp(first.end.data(), again.end.data(), sizeof(Vec3)), 0);
  EXPECT_EQ(first.error, again.error);
  EXPECT_EQ(first.factor, again.factor);
  // The factor spans its clamp: some steps shrink, some grow.
  int shrink = 0, grow = 0;
  for (std::size_t m = 0; m < lanes.size(); ++m) shrink += kl.step(m).factor < 1, grow += kl.step(m).factor > 1;
  EXPECT_GT(shrink, 0);
  EXPECT_GT(grow, 0);
  // The factor's two rules: at a tolerance that the steps straddle, rejected steps take
  // 0.9 (tol/e)^0.2, accepted ones PI control, 0.9 (tol/e)^0.17 (max(last, 1e-4 tol)/tol)^0.04.
  std::vector<double> errors;
  for (std::size_t m = 0; m < lanes.size(); ++m) errors.push_back(kl.step(m).error);
  std::sort(errors.begin(), errors.end());
  const double mid_tol = errors[errors.size() / 2];
  kl.finish(mid_tol);
  int rejected = 0, after_one = 0;
  for (std::size_t m = 0; m < lanes.size(); ++m) {
    const detail::LaneStep step = kl.step(m);
    const double last = std::max(lanes[m].start.last_error, 1e-4 * mid_tol) / mid_tol;
    const double factor = step.error > mid_tol ? 0.9 * std::pow(mid_tol / step.error, 0.2)
                                               : 0.9 * std::pow(mid_tol / step.error, 0.17) * std::pow(last, 0.04);
    EXPECT_NEAR(step.factor, std::clamp(factor, 0.2, 5.0), 1e-14) << "lane " << m;
    rejected += step.error > mid_tol, after_one += step.error <= mid_tol && lanes[m].start.last_error > 0;
  }
  EXPECT_GT(rejected, 0);
  EXPECT_GT(after_one, 0);
}

// DynamicLanes (the batch tracer's dynamic rk45 arithmetic) against Dormand–Prince 5(4) from
// its tableau, with the dynamic force (v, s∇F − c v) of a linear gradient field per lane: the
// step's end (position and velocity) and error agree within 1e-13, the factor is step_factors',
// a lane whose ∇F vanishes coasts (v frozen, its last direction as dx/dt) in all seven stages,
// and the same particle has the same bits in another block.
TEST(Tracer, DynamicLanesTakeDormandPrinceSteps) {
  using State6 = detail::DynamicLanes::State6;
  std::mt19937 rng(29);
  std::uniform_real_distribution<double> u(-1, 1);
  const auto vec = [&] { return Vec3(u(rng), u(rng), u(rng)); };
  constexpr double viscosity = 2.0, tol = 1e-6;
  struct Lane {
    State6 y;
    double h, s, last_error;
    Vec3 last;
    Mat3 m;
    Vec3 c;
    Vec3 gradient(const Vec3& x) const { return m * x + c; }
  };
  constexpr std::size_t w = detail::kLanes;
  std::vector<Lane> lanes(w + 3);
  const auto force = [&](const Lane& l, const State6& y, int& flat) {
    const Vec3 g = l.gradient(y.head<3>());
    State6 dy;
    if (g.norm() > 1e-9) {
      dy << y.tail<3>(), l.s * g - viscosity * y.tail<3>();
    } else {
      dy << l.last, Vec3::Zero();
      ++flat;
    }
    return dy;
  };
  for (Lane& l : lanes) {
    l.m = Mat3::Identity() + 0.6 * Mat3::Random(), l.c = vec();
    l.y << vec(), 0.5 * vec();
    l.h = 0.02 + 0.1 * std::abs(u(rng)), l.s = u(rng) < 0 ? -1 : 1, l.last = vec().normalized();
    l.last_error = u(rng) < -0.5 ? 0.0 : 1e-6 * std::abs(u(rng));
  }
  lanes[3].m.setZero(), lanes[3].c.setZero();  // flat
  lanes[w + 1] = lanes[0];
  detail::DynamicLanes dl;
  dl.reset(lanes.size());
  for (std::size_t m = 0; m < lanes.size(); ++m) {
    const Lane& l = lanes[m];
    dl.load(m, l.y, l.h, l.last_error, l.s, 1e-9, l.last);
  }
  std::vector<double> x(2 * w), y(2 * w), z(2 * w), v(2 * w), gx(2 * w), gy(2 * w), gz(2 * w);
  for (std::size_t m = 0; m < lanes.size(); ++m) {  // stage 0, at y
    const Vec3 g = lanes[m].gradient(lanes[m].y.head<3>());
    gx[m] = g.x(), gy[m] = g.y(), gz[m] = g.z();
  }
  dl.stage_forces(0, {v.data(), gx.data(), gy.data(), gz.data()}, viscosity);
  for (int i = 1; i < 7; ++i) {
    dl.stage_points(i, {x.data(), y.data(), z.data()});
    for (std::size_t m = 0; m < lanes.size(); ++m) {
      const Vec3 g = lanes[m].gradient(Vec3(x[m], y[m], z[m]));
      gx[m] = g.x(), gy[m] = g.y(), gz[m] = g.z();
    }
    dl.stage_forces(i, {v.data(), gx.data(), gy.data(), gz.data()}, viscosity);
  }
  std::vector<double> ex(2 * w), ey(2 * w), ez(2 * w);
  dl.finish(tol, {ex.data(), ey.data(), ez.data()});
  const double b4[7] = {5179 / 57600.0, 0, 7571 / 16695.0, 393 / 640.0, -92097 / 339200.0, 187 / 2100.0, 1 / 40.0};
  for (std::size_t m = 0; m < lanes.size(); ++m) {
    const Lane& l = lanes[m];
    State6 k[7];
    int flat = 0;
    for (int i = 0; i < 7; ++i) {
      State6 s = l.y;
      for (int j = 0; j < i; ++j) s += l.h * detail::kA[i][j] * k[j];
      k[i] = force(l, s, flat);
    }
    State6 y5 = l.y, y4 = l.y;
    for (int i = 0; i < 7; ++i) y5 += l.h * detail::kB5[i] * k[i], y4 += l.h * b4[i] * k[i];
    const double error = (y5 - y4).norm();
    EXPECT_LT((dl.end(m) - y5).norm(), 1e-13) << "lane " << m;
    EXPECT_EQ(Vec3(ex[m], ey[m], ez[m]), dl.end(m).head<3>()) << "lane " << m;
    const Vec3 moved = dl.end(m).head<3>() - l.y.head<3>(), way = moved.normalized();
    EXPECT_EQ(dl.moved(m), moved.norm()) << "lane " << m;
    EXPECT_EQ(std::memcmp(dl.direction(m).data(), way.data(), sizeof(Vec3)), 0) << "lane " << m;
    // y5 − y4 cancels to ~1e-8 of the state: its rounding, not the error's size, bounds the gap.
    EXPECT_NEAR(dl.error(m), error, 1e-14) << "lane " << m;
    EXPECT_EQ(dl.factor(m), detail::step_factors(detail::Lanes::Constant(dl.error(m)),
                                                 detail::Lanes::Constant(l.last_error), tol)[0]) << "lane " << m;
    EXPECT_EQ(dl.flat_stages(m), flat) << "lane " << m;
    for (int i = 0; i < 7; ++i) EXPECT_LT((dl.force(m, i) - k[i]).norm(), 1e-13) << "lane " << m << " stage " << i;
  }
  EXPECT_EQ(dl.flat_stages(3), 7);
  EXPECT_EQ(dl.end(3).tail<3>(), lanes[3].y.tail<3>());  // coasting keeps the velocity
  const State6 a = dl.end(0), b = dl.end(w + 1);
  EXPECT_EQ(std::memcmp(a.data(), b.data(), sizeof(State6)), 0);
  EXPECT_EQ(dl.error(0), dl.error(w + 1));
}

// The lanes' electric force (KinematicLanes::electric_forces) against paper §3.2's mix written
// out: k₀ = clamp(F, 0, 1), (k₀ s∇F/|∇F| + (1 − k₀) a)/|…| with a the unit attraction towards
// the centre point; k₀ = 0 far out (attraction alone), a flat ∇F where F > 0 (its last
// direction, counted flat), and a stage point on the centre (attraction undefined).
TEST(Tracer, ElectricLanesMixTheForceAndTheAttraction) {
  std::mt19937 rng(41);
  std::uniform_real_distribution<double> u(-1, 1);
  const auto vec = [&] { return Vec3(u(rng), u(rng), u(rng)); };
  constexpr std::size_t n = detail::kLanes + 2;
  detail::KinematicLanes kl;
  kl.reset(n);
  std::vector<Vec3> last(n), centre(n), g(n);
  std::vector<double> sign(n), s(n);
  std::vector<double> x(2 * detail::kLanes), y(x), z(x), v(x), gx(x), gy(x), gz(x), cx(x), cy(x), cz(x);
  for (std::size_t m = 0; m < n; ++m) {
    last[m] = vec().normalized(), sign[m] = u(rng) < 0 ? -1 : 1, s[m] = u(rng) < 0 ? -1 : 1;
    kl.load_electric(m, vec(), 0.1, 0, s[m], 1e-9, last[m], sign[m]);
  }
  kl.stage_points(1, {x.data(), y.data(), z.data()});
  for (std::size_t m = 0; m < n; ++m) {
    g[m] = vec(), centre[m] = vec();
    v[m] = 1.4 * u(rng);  // below 0, within [0, 1] and above 1
  }
  v[1] = -0.3;                                      // k₀ = 0: the attraction alone
  g[2].setZero(), v[2] = 0.5;                       // flat where F > 0
  centre[3] = Vec3(x[3], y[3], z[3]), v[3] = 0.25;  // on the centre: no attraction
  for (std::size_t m = 0; m < n; ++m) {
    gx[m] = g[m].x(), gy[m] = g[m].y(), gz[m] = g[m].z();
    cx[m] = centre[m].x(), cy[m] = centre[m].y(), cz[m] = centre[m].z();
  }
  kl.electric_forces(1, {v.data(), gx.data(), gy.data(), gz.data()}, {cx.data(), cy.data(), cz.data()});
  kl.finish(1e-6);
  for (std::size_t m = 0; m < n; ++m) {
    const Vec3 p(x[m], y[m], z[m]);
    const double k0 = std::clamp(v[m], 0.0, 1.0);
    const Vec3 unit = g[m].norm() > 1e-9 ? Vec3(s[m] * g[m].normalized()) : last[m];
    const Vec3 d = p - centre[m];
    const Vec3 toward = d.norm() > 0 ? Vec3(sign[m] * d.normalized()) : last[m];
    const Vec3 mix = k0 * (k0 > 0 ? unit : Vec3::Zero()) + (1 - k0) * toward;
    const Vec3 expected = mix.norm() > 0 ? mix.normalized() : last[m];
    EXPECT_LT((kl.force(m, 1) - expected).norm(), 1e-15) << "lane " << m;
  }
  EXPECT_LT((kl.force(1, 1) - sign[1] * (Vec3(x[1], y[1], z[1]) - centre[1]).normalized()).norm(), 1e-15);
  EXPECT_EQ(kl.step(2).flat_stages, 1);  // only the flat ∇F where F > 0
  EXPECT_EQ(kl.step(1).flat_stages, 0);
  EXPECT_EQ(kl.step(3).flat_stages, 0);
}

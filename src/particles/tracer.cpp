// Integration of particle trajectories (paper §3.1–3.2, DESIGN §2 "Motion models", "Integrators").
#include "blobtex/particles.hpp"

#include <algorithm>
#include <cmath>

namespace blobtex {

namespace {

// Position and velocity; kinematic and electric particles use only the position.
using State = Eigen::Matrix<double, 6, 1>;

Vec3 position(const State& y) { return y.head<3>(); }

// The right-hand side of one motion model, with the sign and orientation fixed at the start.
struct Motion {
  const DrivingField& field;
  const SupportSurface& support;
  const TraceSettings& settings;
  double s = 1;                 // +1: inward (+∇F), −1: outward (−∇F)
  double attract_sign = 1;      // orientation of a(x) on the start side of T
  double vanishing = 0;         // |∇F| below this counts as zero
  mutable Vec3 last_direction = Vec3::UnitX();
  mutable bool coasted = false;
  mutable int evaluations = 0;
  mutable int flat_stages = 0;  // stages of the current step where the field was flat

  // Unit force direction s∇F/|∇F|, or the last direction where the gradient vanishes.
  Vec3 n(const FieldSample& f) const {
    const double g = f.gradient.norm();
    if (!(g > vanishing)) {
      coasted = true;
      ++flat_stages;
      return last_direction;
    }
    return (s / g) * f.gradient;
  }

  Vec3 attraction(const Vec3& x) const {
    const Vec3 d = x - support.center_point(x);
    const double len = d.norm();
    return len > 0 ? Vec3(attract_sign * d / len) : last_direction;
  }

  State operator()(const State& y) const {
    const Vec3 x = position(y);
    const FieldSample f = field.sample(x);
    ++evaluations;
    State dy = State::Zero();
    switch (settings.motion) {
      case MotionModel::kinematic: dy.head<3>() = n(f); break;
      case MotionModel::electric: {
        const double k0 = std::clamp(f.value, 0.0, 1.0);
        const Vec3 mix = k0 * (k0 > 0 ? n(f) : Vec3::Zero()) + (1 - k0) * attraction(x);
        const double len = mix.norm();
        dy.head<3>() = len > 0 ? Vec3(mix / len) : last_direction;
        break;
      }
      case MotionModel::dynamic: {
        if (!(f.gradient.norm() > vanishing)) {
          // No force here: coast on in a straight line at unit speed, velocity frozen.
          coasted = true;
          ++flat_stages;
          dy.head<3>() = last_direction;
          break;
        }
        dy.head<3>() = y.tail<3>();
        dy.tail<3>() = s * f.gradient - settings.viscosity * y.tail<3>();
        break;
      }
    }
    return dy;
  }
};

// Butcher tableau of Dormand–Prince 5(4).
constexpr double kA[7][6] = {{0, 0, 0, 0, 0, 0},
                             {1.0 / 5, 0, 0, 0, 0, 0},
                             {3.0 / 40, 9.0 / 40, 0, 0, 0, 0},
                             {44.0 / 45, -56.0 / 15, 32.0 / 9, 0, 0, 0},
                             {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729, 0, 0},
                             {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656, 0},
                             {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
constexpr double kB5[7] = {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84, 0};
constexpr double kB4[7] = {5179.0 / 57600, 0, 7571.0 / 16695, 393.0 / 640, -92097.0 / 339200, 187.0 / 2100, 1.0 / 40};

// One step of size h; for rk45 `error` receives the embedded error estimate.
State step(const Motion& f, Integrator integrator, const State& y, double h, double* error) {
  switch (integrator) {
    case Integrator::euler: return y + h * f(y);
    case Integrator::rk4: {
      const State k1 = f(y);
      const State k2 = f(y + 0.5 * h * k1);
      const State k3 = f(y + 0.5 * h * k2);
      const State k4 = f(y + h * k3);
      return y + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4);
    }
    case Integrator::rk45: {
      State k[7];
      for (int i = 0; i < 7; ++i) {
        State yi = y;
        for (int j = 0; j < i; ++j) yi += h * kA[i][j] * k[j];
        k[i] = f(yi);
      }
      State y5 = y, y4 = y;
      for (int i = 0; i < 7; ++i) {
        y5 += h * kB5[i] * k[i];
        y4 += h * kB4[i] * k[i];
      }
      if (error) *error = (y5 - y4).norm();
      return y5;
    }
  }
  return y;
}

}  // namespace

TraceSettings resolve_trace_settings(const TexturingSettings& t, double scene_size) {
  TraceSettings s;
  const double size = scene_size > 0 ? scene_size : 1.0;
  s.motion = t.motion;
  s.viscosity = t.viscosity;
  s.direction = t.direction;
  s.integrator = t.integrator;
  s.step = t.step;
  s.max_step = std::max(t.step, 0.02 * size);
  s.error_tolerance = t.tolerance * size;
  s.crossing_tolerance = t.tolerance * size;
  s.max_steps = t.max_steps;
  s.max_length = t.max_length ? *t.max_length : 10 * size;
  return s;
}

ParticleTracer::ParticleTracer(DrivingField field, const SupportSurface& support, const TraceSettings& settings)
    : field_(field), support_(&support), settings_(settings) {}

TraceResult ParticleTracer::trace(const Vec3& start) const {
  const SupportSurface& T = *support_;
  TraceResult result;
  auto finish_lost = [&] {
    result.outcome = Outcome::lost;
    result.hit = T.closest_point(start);
    result.uv = T.uv(result.hit);
    if (settings_.record_path) result.path.push_back(result.hit);
    return result;
  };
  if (settings_.record_path) result.path.push_back(start);

  const double g0 = T.implicit(start);
  if (std::abs(g0) <= settings_.crossing_tolerance) {
    result.hit = start;
    result.uv = T.uv(start);
    return result;
  }
  const bool inside = g0 < 0;
  Motion motion{field_, T, settings_};
  motion.s = settings_.direction == Direction::outward  ? -1.0
             : settings_.direction == Direction::inward ? 1.0
             : (inside ? -1.0 : 1.0);
  motion.attract_sign = inside ? 1.0 : -1.0;
  const FieldSample f0 = field_.sample(start);
  motion.vanishing = 1e-9 * f0.gradient.norm();
  motion.last_direction = f0.gradient.norm() > 0 ? Vec3(motion.s * f0.gradient.normalized()) : motion.attraction(start);

  State y = State::Zero();
  y.head<3>() = start;
  double h = settings_.step;
  const bool adaptive = settings_.integrator == Integrator::rk45;
  const double side = inside ? -1.0 : 1.0;  // sign of g_T before the crossing

  // Stall detection: a particle caught where the force cancels (a skeleton, the axis of a ring)
  // goes back and forth without getting anywhere; it is lost, and waiting for max_steps would
  // only burn time. Checked over windows of accepted steps: net displacement against path.
  constexpr int kWindow = 64;
  int window_steps = 0;
  Vec3 window_start = start;
  double window_length = 0;

  while (result.steps < settings_.max_steps && result.length <= settings_.max_length) {
    double error = 0;
    motion.flat_stages = 0;
    const double h_used = h;
    State next = step(motion, settings_.integrator, y, h, adaptive ? &error : nullptr);
    ++result.steps;
    if (adaptive) {
      const double tol = settings_.error_tolerance;
      const double factor = error > 0 ? std::clamp(0.9 * std::pow(tol / error, 0.2), 0.2, 5.0) : 5.0;
      if (error > tol && h > 1e-12) {  // reject and retry smaller
        h *= factor;
        continue;
      }
      h = std::min(h * factor, settings_.max_step);
    } else {
      // Fixed-step integrators still stride through flat space, where the path is a straight line.
      const int stages = settings_.integrator == Integrator::rk4 ? 4 : 1;
      h = motion.flat_stages == stages ? std::min(2 * h, settings_.max_step) : settings_.step;
    }
    const Vec3 moved = position(next) - position(y);
    if (!next.allFinite()) return finish_lost();
    const double g = T.implicit(position(next));
    if (side * g <= 0) {
      // Crossed T during this step: bisect its length, re-integrating from the step's start.
      double lo = 0, hi = h_used;
      State best = next;
      double best_g = g;
      for (int it = 0; it < 100 && std::abs(best_g) > settings_.crossing_tolerance; ++it) {
        const double mid = 0.5 * (lo + hi);
        const State trial = step(motion, settings_.integrator, y, mid, nullptr);
        ++result.steps;
        const double gt = T.implicit(position(trial));
        if (side * gt > 0) lo = mid; else { hi = mid; best = trial; best_g = gt; }
        if (std::abs(gt) <= settings_.crossing_tolerance) { best = trial; best_g = gt; break; }
      }
      result.length += (position(best) - position(y)).norm();
      result.hit = position(best);
      result.uv = T.uv(result.hit);
      result.outcome = motion.coasted ? Outcome::coasted : Outcome::reached;
      result.field_evaluations = motion.evaluations;
      if (settings_.record_path) result.path.push_back(result.hit);
      return result;
    }
    result.length += moved.norm();
    if (moved.norm() > 0) motion.last_direction = moved.normalized();
    y = next;
    window_length += moved.norm();
    if (++window_steps == kWindow) {
      if (window_length > 0 && (position(y) - window_start).norm() < 0.01 * window_length) {
        result.field_evaluations = motion.evaluations;
        return finish_lost();
      }
      window_steps = 0;
      window_start = position(y);
      window_length = 0;
    }
    if (settings_.record_path) result.path.push_back(position(y));
  }
  result.field_evaluations = motion.evaluations;
  return finish_lost();
}

void TraceCounts::add(const TraceResult& r) {
  (r.outcome == Outcome::reached ? reached : r.outcome == Outcome::coasted ? coasted : lost) += 1;
  steps += r.steps;
  field_evaluations += r.field_evaluations;
}

void TraceCounts::add(const TraceCounts& c) {
  reached += c.reached;
  coasted += c.coasted;
  lost += c.lost;
  steps += c.steps;
  field_evaluations += c.field_evaluations;
}

}  // namespace blobtex

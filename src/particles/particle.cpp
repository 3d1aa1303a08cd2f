// One particle's trajectory (paper §3.1–3.2, DESIGN §2 "Motion models", "Integrators"), one
// Runge–Kutta stage at a time. The expressions are those of the former one-call integrator,
// in the same order, so the results kept their bits.
#include "particle.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace blobtex::detail {

namespace {

[[gnu::always_inline]] inline Vec3 position(const State& y) { return y.head<3>(); }

// The continuous extension's weights (dopri5's d_i; d_2 = 0).
constexpr double kD[7] = {-12715105075.0 / 11282082432.0, 0, 87487479700.0 / 32700410799.0,
                          -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0,
                          -1453857185.0 / 822651844.0,  69997945.0 / 29380423.0};

// Stall detection: a particle caught where the force cancels (a skeleton, the axis of a ring)
// goes back and forth without getting anywhere; it is lost, and waiting for max_steps would
// only burn time. Checked over windows of accepted steps: net displacement against path.
constexpr int kWindow = 64;

// Confinement: a particle in a void of flat space (F = 0 in a pocket that the primitives'
// supports enclose: the inside of a dense blend, or a polyline's held piece beside the others)
// coasts in straight lines and is turned back at every wall, so it neither stalls nor ever
// reaches T; it ran to max_steps (20 000) and was lost there, which took 58% of the steps on
// bench_polylines_64 and 2 229 particles on bench_blobs_256. Over 2 048 path points such a
// particle moved at most 0.3% of the path it took; particles that reached T, at least 10%
// (both scenes and bench_blobs_64, bench_segments_64). 1% is the threshold.
constexpr double kConfined = 0.01;

// A stride's flat-space query reaches at most this many largest steps ahead (see stride()).
constexpr double kLookahead = 32;

}  // namespace

DenseStep dense_step(const Vec3& x0, const Vec3& x1, double h, const State* k) {
  DenseStep d;
  const Vec3 moved = x1 - x0, start_slope = h * k[0].head<3>() - moved;
  d.r[0] = x0;
  d.r[1] = moved;
  d.r[2] = start_slope;
  d.r[3] = moved - h * k[6].head<3>() - start_slope;
  Vec3 sum = Vec3::Zero();
  for (int i = 0; i < 7; ++i) sum += kD[i] * k[i].head<3>();
  d.r[4] = h * sum;
  return d;
}

bool Particle::begin(const TraceJob& job, const TraceSettings& settings) {
  job_ = job;
  settings_ = &settings;
  const SupportSurface& T = *job.support;
  if (job.record_path) result_.path.push_back(job.start);
  const double g0 = T.implicit(job.start);
  if (std::abs(g0) <= settings.crossing_tolerance) {
    result_.hit = job.start;
    result_.uv = T.uv(job.start);
    mode_ = Mode::done;
    return false;
  }
  const bool inside = g0 < 0;
  g_y_ = g0;
  s_ = settings.direction == Direction::outward  ? -1.0
       : settings.direction == Direction::inward ? 1.0
       : (inside ? -1.0 : 1.0);
  attract_sign_ = inside ? 1.0 : -1.0;
  side_ = inside ? -1.0 : 1.0;
  mode_ = Mode::integrate;
  return true;
}

void Particle::start_field(const FieldSample& f0) {
  vanishing_ = 1e-9 * f0.gradient.norm();
  last_direction_ = f0.gradient.norm() > 0 ? Vec3(s_ * f0.gradient.normalized()) : attraction(job_.start);
  y_ = State::Zero();
  y_.head<3>() = job_.start;
  at_y_ = {job_.start, f0};  // the first step's stage 0
  h_ = settings_->step;
  window_start_ = job_.start;
  marks_[0] = job_.start;  // mark 0, at path length 0
  mark_lengths_[0] = 0;
  marks_taken_ = 1;
  plan_step();
}

int Particle::stages() const {
  switch (settings_->integrator) {
    case Integrator::euler: return 1;
    case Integrator::rk4: return 4;
    case Integrator::rk45: return 7;
  }
  return 1;
}

Vec3 Particle::unit_force(const FieldSample& f) {
  const double g = f.gradient.norm();
  if (!(g > vanishing_)) {
    coasted_ = true;
    ++flat_stages_;
    return last_direction_;
  }
  return (s_ / g) * f.gradient;
}

Vec3 Particle::attraction(const Vec3& x) const {
  const Vec3 d = x - job_.support->center_point(x);
  const double len = d.norm();
  return len > 0 ? Vec3(attract_sign_ * d / len) : last_direction_;
}

// dy is written in place, with Eigen's packet stores: a returned State copied into k_[i], or
// scalar stores read back as packets by stage_point, stall on store forwarding. The sample is
// read component by component for the same reason (Field::samples writes it so).
void Particle::derivative(const State& y, const FieldSample& f, State& dy) {
  ++evaluations_;
  force(y, f, dy);
}

void Particle::force(const State& y, const FieldSample& f, State& dy) {
  const Vec3 gradient(f.gradient.x(), f.gradient.y(), f.gradient.z());
  switch (settings_->motion) {
    case MotionModel::kinematic: {  // unit_force(f), spelled out as KinematicLanes has it
      const double g = std::sqrt(gradient.x() * gradient.x() + gradient.y() * gradient.y() + gradient.z() * gradient.z());
      if (!(g > vanishing_)) {
        coasted_ = true;
        ++flat_stages_;
        dy.head<3>() = last_direction_;
      } else {
        dy.head<3>() = (s_ / g) * gradient;
      }
      dy.tail<3>().setZero();
      return;
    }
    case MotionModel::electric: {
      const double k0 = std::clamp(f.value, 0.0, 1.0);
      const Vec3 mix = k0 * (k0 > 0 ? unit_force(f) : Vec3::Zero()) + (1 - k0) * attraction(position(y));
      const double len = mix.norm();
      dy.head<3>() = len > 0 ? Vec3(mix / len) : last_direction_;
      dy.tail<3>().setZero();
      return;
    }
    case MotionModel::dynamic: {
      if (!(gradient.norm() > vanishing_)) {
        // No force here: coast on in a straight line at unit speed, velocity frozen.
        coasted_ = true;
        ++flat_stages_;
        dy.head<3>() = last_direction_;
        dy.tail<3>().setZero();
        return;
      }
      const Vec3 velocity = y.tail<3>();
      dy.tail<3>() = s_ * gradient - settings_->viscosity * velocity;
      dy.head<3>() = velocity;
      return;
    }
  }
  dy.setZero();
}

// Bit for bit: a sample is a function of the point's bits, and ±0 are different points here.
[[gnu::always_inline]] inline bool same_point(const Vec3& a, const Vec3& b) {
  return std::memcmp(a.data(), b.data(), 3 * sizeof(double)) == 0;
}

const Particle::KnownSample* Particle::known_at(const Vec3& x) const {
  if (same_point(at_last_stage_.point, x)) return &at_last_stage_;
  if (same_point(at_y_.point, x)) return &at_y_;
  return nullptr;
}

[[gnu::flatten]] bool Particle::stage_point(int i, Vec3& out) {
  if (i == 0) {  // stage 0 of every integrator is y_ itself
    stage_y_ = y_;
    out = position(y_);
    const KnownSample* known = known_at(out);
    if (!known) return true;
    if (known != &at_y_) at_y_ = *known;
    force(stage_y_, at_y_.sample, k_[0]);
    return false;
  }
  const double h = h_step_;
  switch (settings_->integrator) {
    case Integrator::euler: stage_y_ = y_; break;
    case Integrator::rk4: stage_y_ = i == 3 ? State(y_ + h * k_[2]) : State(y_ + 0.5 * h * k_[i - 1]); break;
    case Integrator::rk45:
      // Kinematic and electric particles keep a zero velocity: only the position is integrated
      // (the same arithmetic per component, so the same bits as the 6-component sums).
      if (settings_->motion == MotionModel::dynamic) {
        stage_y_ = y_;
        for (int j = 0; j < i; ++j) stage_y_ += h * kA[i][j] * k_[j];
      } else {
        Vec3 x = position(y_);
        for (int j = 0; j < i; ++j)
          if (kA[i][j] != 0) x += h * kA[i][j] * k_[j].head<3>();  // as KinematicLanes sums them
        stage_y_.head<3>() = x;
        out = x;
        return true;
      }
      break;
  }
  out = position(stage_y_);
  return true;
}

bool Particle::lane_stage_point(Vec3& out) {
  out = position(y_);
  const KnownSample* known = known_at(out);
  if (!known) return true;
  if (known != &at_y_) at_y_ = *known;
  return false;
}

void Particle::lane_stage_sample(const FieldSample& f) {
  ++evaluations_;
  at_y_ = {position(y_), f};
}

[[gnu::flatten]] void Particle::stage_sample(int i, const FieldSample& f) {
  derivative(stage_y_, f, k_[i]);
  if (i == 0) at_y_ = {position(stage_y_), f};
  else if (i == 6) at_last_stage_ = {position(stage_y_), f};  // rk45's last stage: the step's end
}

[[gnu::flatten]] void Particle::stage_points(std::span<Particle* const> ps, int i, std::span<Vec3> out) {
  for (std::size_t m = 0; m < ps.size(); ++m) ps[m]->stage_point(i, out[m]);
}

[[gnu::flatten]] void Particle::stage_samples(std::span<Particle* const> ps, int i, std::span<const FieldSample> f) {
  for (std::size_t m = 0; m < ps.size(); ++m) ps[m]->stage_sample(i, f[m]);
}

// The state at the end of the current step (and rk45's embedded error estimate).
[[gnu::flatten]] State Particle::combine(bool want_error, double* error) const {
  const double h = h_step_;
  switch (settings_->integrator) {
    case Integrator::euler: return y_ + h * k_[0];
    case Integrator::rk4: return y_ + (h / 6) * (k_[0] + 2 * k_[1] + 2 * k_[2] + k_[3]);
    case Integrator::rk45: {
      if (settings_->motion != MotionModel::dynamic) return combine_position(want_error, error);
      State y5 = y_, y4 = y_;
      for (int i = 0; i < 7; ++i) {
        y5 += h * kB5[i] * k_[i];
        y4 += h * kB4[i] * k_[i];
      }
      if (want_error) *error = (y5 - y4).norm();
      return y5;
    }
  }
  return y_;
}

// combine() for rk45 when the velocity stays zero: the position's sums alone, each term as
// KinematicLanes takes it (so the batch's lanes give these bits). x5 is the stage-6 point (its
// weights are the stage matrix's last row); the error is the weighted sum of the stages, whose
// weights sum to 0, rather than x5 − x4, which loses digits to cancellation.
State Particle::combine_position(bool want_error, double* error) const {
  const double h = h_step_;
  Vec3 x5 = position(y_);
  for (int i = 0; i < 7; ++i)
    if (kB5[i] != 0) x5 += h * kB5[i] * k_[i].head<3>();
  if (want_error) {
    Vec3 e = h * error_weight(0) * k_[0].head<3>();
    for (int i = 2; i < 7; ++i) e += h * error_weight(i) * k_[i].head<3>();
    *error = std::sqrt(e.x() * e.x() + e.y() * e.y() + e.z() * e.z());
  }
  State out = State::Zero();
  out.head<3>() = x5;
  return out;
}

void Particle::end_step() {
  if (mode_ == Mode::bisect) return end_bisection_step(combine(false, nullptr));
  if (mode_ != Mode::integrate) return;
  if (settings_->integrator != Integrator::rk45) return end_integration_step(combine(false, nullptr), 0, 1);
  double error = 0;
  const State next = combine(true, &error);
  end_integration_step(next, error, step_factor(error));
}

// Far from the clamp's bounds the clamp decides, exactly as in step_factors, and the powers
// need not be taken: a ratio tol/error above 2.2e5 gives at least 0.9 · 2.2e5^0.17 · 10^−0.16
// > 5, and one below 1.4e-4 (a rejected step) at most 0.9 · (1.4e-4)^0.2 < 0.2. Otherwise the
// lanes' function, so that a particle alone has the bits it has in a batch (every motion model
// runs in lanes there). For one particle scalar pows would be cheaper: electric rk45 traced
// alone was 4–6% slower with an 8-wide exp and log (measured at four lanes).
double Particle::step_factor(double error) const {
  const double tol = settings_->error_tolerance, ratio = tol / error;
  if (ratio > 2.2e5) return 5.0;
  if (ratio < 1.4e-4) return 0.2;
  return step_factors(Lanes::Constant(error), Lanes::Constant(last_error_), tol)[0];
}

void Particle::load_lane(KinematicLanes& lanes, std::size_t lane) const {
  const Vec3 x(y_[0], y_[1], y_[2]);
  lanes.load(lane, x, h_step_, at_y_.sample.gradient, last_error_, s_, vanishing_, last_direction_);
}

void Particle::load_electric_lane(KinematicLanes& lanes, std::size_t lane, const SampleArrays& samples,
                                  const StagePoints& centers) const {
  const Vec3 x(y_[0], y_[1], y_[2]);
  lanes.load_electric(lane, x, h_step_, last_error_, s_, vanishing_, last_direction_, attract_sign_);
  const FieldSample& f = at_y_.sample;
  samples.value[lane] = f.value;
  samples.gx[lane] = f.gradient.x(), samples.gy[lane] = f.gradient.y(), samples.gz[lane] = f.gradient.z();
  const Vec3 c = job_.support->center_point(x);
  centers.x[lane] = c.x(), centers.y[lane] = c.y(), centers.z[lane] = c.z();
}

void Particle::end_lane_step(const KinematicLanes& lanes, std::size_t lane, const SampleArrays& got,
                             const double* g_end) {
  // The step by value, its address not taken: a LaneStep in memory was written lane by lane
  // and read back in 16-byte moves, which stalled on store forwarding (perf: 4% of a batch).
  const LaneStep step = lanes.step(lane);
  lane_ = {&lanes, lane, g_end};
  evaluations_ += 6;
  if (step.flat_stages > 0) coasted_ = true;
  flat_stages_ += step.flat_stages;
  at_last_stage_.point = step.end;  // the sample straight from the arrays, not a FieldSample copy (as above)
  at_last_stage_.sample.value = got.value[lane];
  at_last_stage_.sample.gradient = Vec3(got.gx[lane], got.gy[lane], got.gz[lane]);
  State next = State::Zero();
  next.head<3>() = step.end;
  if (mode_ == Mode::integrate) end_integration_step(next, step.error, step.factor);
  else if (mode_ == Mode::bisect) end_bisection_step(next);
  lane_ = {};
}

void Particle::load_dynamic_lane(DynamicLanes& lanes, std::size_t lane, const SampleArrays& samples) const {
  lanes.load(lane, y_, h_step_, last_error_, s_, vanishing_, last_direction_);
  const FieldSample& f = at_y_.sample;
  samples.value[lane] = f.value;
  samples.gx[lane] = f.gradient.x(), samples.gy[lane] = f.gradient.y(), samples.gz[lane] = f.gradient.z();
}

void Particle::end_dynamic_lane_step(const DynamicLanes& lanes, std::size_t lane, const SampleArrays& got,
                                     const double* g_end) {
  lane_ = {};
  lane_.dynamic = &lanes;
  lane_.index = lane;
  lane_.g_end = g_end;
  evaluations_ += 6;
  const int flat = lanes.flat_stages(lane);
  if (flat > 0) coasted_ = true;
  flat_stages_ += flat;
  at_last_stage_.point = lanes.stage_six_point(lane);
  at_last_stage_.sample.value = got.value[lane];
  at_last_stage_.sample.gradient = Vec3(got.gx[lane], got.gy[lane], got.gz[lane]);
  const State next = lanes.end(lane);
  if (mode_ == Mode::integrate) {
    end_integration_step(next, lanes.error(lane), lanes.factor(lane));
  } else if (mode_ == Mode::bisect) {
    end_bisection_step(next);
  }
  lane_ = {};
}

// A rejected rk45 step's next length over this one. A step from flat space into a support meets
// the unit force's jump at the support's edge (the coasting direction outside, s∇F/|∇F|
// inside), and its error falls only linearly with h, not as h⁵: the usual factor, at least 0.2
// a retry, took ~8 retries of 6 evaluations there (58% of all steps on bench_blobs_64). The
// linear estimate gets there in one or two. Steps out of a support keep the usual factor: their
// jump is small (the coasting direction is the last one taken inside), and the finer steps the
// linear estimate takes there moved 394 of the demo's 18 128 hits on T by more than 10⁻³ (up
// to 0.39, on a sphere of radius 3.2): where a particle leaves depends on how finely its steps
// follow the field's last, faint tail.
double Particle::retry_factor(double error, double factor) const {
  const bool into_support = flat_stages_ > 0 && flat_stages_ < stages() && !(at_y_.sample.gradient.norm() > vanishing_);
  return into_support ? std::clamp(0.9 * settings_->error_tolerance / error, 1e-6, 0.2) : factor;
}

double Particle::end_implicit(const State& end) const {
  return lane_.g_end ? *lane_.g_end : job_.support->implicit(position(end));
}

void Particle::end_integration_step(const State& next, double error, double factor) {
  const TraceSettings& s = *settings_;
  const bool adaptive = s.integrator == Integrator::rk45;
  ++result_.steps;
  if (adaptive) {
    // Reject and retry smaller, down to a floor that shrinks with the scene (a fixed 1e-12 let
    // a scene 1e-13 across take steps wider than itself and lose its particles).
    if (error > s.error_tolerance && h_ > std::min(1e-12, 1e-5 * s.error_tolerance)) {
      h_ *= retry_factor(error, factor);
      retried_ = true;
      plan_step();
      return;
    }
    // A smooth step that follows rejections does not grow (dopri5's rule): the rejected length
    // has just shown where the error turns. A step that still has flat stages may grow: its
    // rejections were the unit force's jump at a support's edge (retry_factor), now behind it;
    // holding it back too took 8% more evaluations on bench_polylines_64.
    if (retried_ && flat_stages_ == 0) factor = std::min(factor, 1.0);
    retried_ = false;
    last_error_ = error;
    h_ = std::min(h_ * factor, s.max_step);
  } else {
    // Fixed-step integrators still stride through flat space, where the path is a straight line.
    h_ = flat_stages_ == stages() ? std::min(2 * h_, s.max_step) : s.step;
  }
  const Vec3 moved = position(next) - position(y_);
  if (!next.allFinite()) {  // lost; the scalar tracer reported no evaluation count here
    finish_lost();
    return;
  }
  const double g = end_implicit(next);
  // The lanes took these, in a vector.
  const double moved_length = lane_.lanes     ? lane_.lanes->moved(lane_.index)
                              : lane_.dynamic ? lane_.dynamic->moved(lane_.index)
                                              : moved.norm();
  if (side_ * g > 0 && passes_through_support(position(next), g, moved_length)) {  // through T and out: retry shorter
    h_ = 0.5 * h_used_;
    plan_step();
    return;
  }
  if (side_ * g <= 0) {
    // Crossed T during this step. rk45 finds the crossing on its continuous extension, with no
    // field evaluations; otherwise the step's length is bisected, re-integrating from its start
    // (which took 60–77% of rk45's evaluations on the paper's figures).
    if (adaptive && s.crossing == Crossing::continuous) return cross_dense(next, g);
    lo_ = 0, hi_ = h_used_;
    best_ = next;
    best_g_ = g;
    iteration_ = 0;
    continue_bisection();
    return;
  }
  result_.length += moved_length;
  if (moved_length > 0)
    last_direction_ = lane_.lanes     ? lane_.lanes->direction(lane_.index)
                      : lane_.dynamic ? lane_.dynamic->direction(lane_.index)
                                      : moved.normalized();
  y_ = next;
  g_y_ = g;
  window_length_ += moved_length;
  if (++window_steps_ == kWindow) {
    if (window_length_ > 0 && (position(y_) - window_start_).norm() < 0.01 * window_length_) {
      result_.field_evaluations = evaluations_;
      finish_lost();
      return;
    }
    window_steps_ = 0;
    window_start_ = position(y_);
    window_length_ = 0;
  }
  if (confined()) return;
  if (job_.record_path) result_.path.push_back(position(y_));
  // Euler takes one evaluation a step, less than a stride's segment test costs (bench_blobs_64:
  // 125 k → 60 k particles/s with strides), so only the multi-stage integrators stride.
  if (flat_stages_ == stages() && stages() > 1 && s.motion != MotionModel::electric) return stride();
  plan_step();
}

// Flat space (paper §3.2: no force): a kinematic or coasting dynamic particle (rk4, rk45) whose
// whole last step was flat moves on in a straight line along last_direction_, at unit speed, until its
// path meets a primitive's support. Its steps there are taken on the line itself, as the
// integrator would take them (same step growth, same crossing bisection), with no field
// evaluations; a step that would enter a support stops at its edge, and the integrator takes
// over from there.
void Particle::stride() {
  const TraceSettings& s = *settings_;
  const Vec3 d = last_direction_;
  const bool adaptive = s.integrator == Integrator::rk45;
  const DrivingField& f = job_.field;
  // How far the line is flat is asked once, up to a step past T (where the stride will end) or
  // kLookahead largest steps, rather than step by step: each query walks the field's index.
  double flat_ahead = 0;  // known flat along d from y_
  while (result_.steps < s.max_steps && result_.length <= s.max_length) {  // else plan_step ends it
    const Vec3 from = position(y_);
    if (flat_ahead < h_) {
      const double reach =
          std::max(h_, std::min(job_.support->line_crossing(from, d), kLookahead * s.max_step) + s.max_step);
      flat_ahead = reach * f.field->flat_until(from, from + reach * d, f.primitive, f.choices);
    }
    const double t = std::min(1.0, flat_ahead / h_);
    if (!(t > 0)) break;
    const double h = t * h_;
    flat_ahead -= h;
    const Vec3 to = from + h * d;
    ++result_.steps;
    const double g = job_.support->implicit(to);
    if (side_ * g > 0 && passes_through_support(to, g, (to - from).norm())) {  // through a thin T and out: stop where it enters
      // On the chord, as passes_through_support found it: asked along the unit d instead, far
      // from a small T, rounding could miss it (infinity) and put the hit at infinity.
      const double at = h * job_.support->line_crossing(from, to - from);
      return bisect_line(d, at, job_.support->implicit(from + at * d));
    }
    if (side_ * g <= 0) return bisect_line(d, h, g);
    result_.length += h;
    y_.head<3>() = to;
    g_y_ = g;
    if (confined()) return;
    if (job_.record_path) result_.path.push_back(to);
    if (t < 1) break;  // at a support's edge
    h_ = std::min(h_ * (adaptive ? 5.0 : 2.0), s.max_step);  // the integrators' growth where all is flat
  }
  window_steps_ = 0;  // the stall window starts again where integration resumes
  window_start_ = position(y_);
  window_length_ = 0;
  plan_step();
}

// g_T is 1-Lipschitz in T's units: the chord can reach T only if it is at least as long as the
// world distances of its ends from T together. Only then is the exact line test asked (most
// steps are far from T, or short beside it).
bool Particle::passes_through_support(const Vec3& to, double g_to, double chord) const {
  const SupportSurface& T = *job_.support;
  const Vec3 from = position(y_);
  if (chord < T.smallest_scale() * (std::abs(g_y_) + std::abs(g_to))) return false;
  return T.line_crossing(from, to - from) <= 1;
}

// The crossing of T on the line y + t·d, t in (0, h].
void Particle::bisect_line(const Vec3& d, double h, double g_end) {
  best_ = y_;
  best_.head<3>() += h * d;
  bisect_crossing([&](double t) { return Vec3(position(y_) + t * d); }, h, g_end);
}

// The crossing of T within the accepted rk45 step y_ → next, on the step's continuous extension.
void Particle::cross_dense(const State& next, double g_end) {
  if (lane_.lanes)  // the stages were taken in the lanes
    for (int i = 0; i < 7; ++i) k_[i].head<3>() = lane_.lanes->force(lane_.index, i);
  if (lane_.dynamic)
    for (int i = 0; i < 7; ++i) k_[i] = lane_.dynamic->force(lane_.index, i);
  const DenseStep dense = dense_step(position(y_), position(next), h_step_, k_);
  best_ = next;
  bisect_crossing([&](double theta) { return dense.at(theta); }, 1.0, g_end);
}

// Finds the crossing of T on a path point_at(t), t in [0, hi], that starts at y_ (g_y_, on
// side_ of T) and ends across it (g_end there, best_ its state), until |g_T| is within the
// crossing tolerance. Illinois (regula falsi that halves the value of an end kept twice): g_T
// is smooth along the path, so it needs 1–5 trials where halving the bracket took ~25. With
// crossing "reintegrate" the bracket is halved, as DESIGN §2 does (and as this did before).
template <class PointAt>
void Particle::bisect_crossing(PointAt&& point_at, double hi, double g_end) {
  const TraceSettings& s = *settings_;
  double lo = 0, f_lo = side_ * g_y_, f_hi = side_ * g_end;  // f_lo > 0 ≥ f_hi
  int kept = 0;  // +1: lo moved last time, −1: hi did
  const bool illinois = s.crossing == Crossing::continuous;
  best_g_ = g_end;
  for (int iteration = 0; iteration < 100 && std::abs(best_g_) > s.crossing_tolerance; ++iteration) {
    double t = 0.5 * (lo + hi);
    if (illinois) {
      const double secant = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
      if (secant > lo && secant < hi) t = secant;  // (not so at a bracket worn down to rounding)
    }
    const Vec3 trial = point_at(t);
    ++result_.steps;
    const double gt = job_.support->implicit(trial);
    if (side_ * gt > 0 && std::abs(gt) > s.crossing_tolerance) {
      if (kept == 1) f_hi *= 0.5;
      lo = t, f_lo = side_ * gt, kept = 1;
      continue;
    }
    // Across T, or within tolerance on the near side: taken (and then the loop ends).
    if (kept == -1) f_lo *= 0.5;
    hi = t, f_hi = side_ * gt, kept = -1;
    best_.head<3>() = trial;
    best_g_ = gt;
  }
  finish_crossing();
}

// After each path point (an accepted step or a stride's step): every kMarkEvery of them, the
// particle's displacement since the mark kMarks marks back against the path length since.
bool Particle::confined() {
  if (++since_mark_ < kMarkEvery) return false;
  since_mark_ = 0;
  const int slot = marks_taken_ % kMarks;
  const Vec3 here = position(y_);
  if (marks_taken_ >= kMarks) {
    const double path = result_.length - mark_lengths_[slot];
    if (path > 0 && (here - marks_[slot]).norm() < kConfined * path) {
      result_.field_evaluations = evaluations_;
      finish_lost();
      return true;
    }
  }
  marks_[slot] = here;
  mark_lengths_[slot] = result_.length;
  ++marks_taken_;
  return false;
}

// The next integration step, or lost when out of steps or length.
void Particle::plan_step() {
  if (!(result_.steps < settings_->max_steps && result_.length <= settings_->max_length)) {
    result_.field_evaluations = evaluations_;
    finish_lost();
    return;
  }
  flat_stages_ = 0;
  h_used_ = h_;
  h_step_ = h_;
  mode_ = Mode::integrate;
}

void Particle::continue_bisection() {
  if (iteration_ < 100 && std::abs(best_g_) > settings_->crossing_tolerance) {
    h_step_ = 0.5 * (lo_ + hi_);
    mode_ = Mode::bisect;
    return;
  }
  finish_crossing();
}

void Particle::end_bisection_step(const State& trial) {
  ++result_.steps;
  const double gt = end_implicit(trial);
  const double mid = h_step_;
  if (side_ * gt > 0) lo_ = mid; else { hi_ = mid; best_ = trial; best_g_ = gt; }
  if (std::abs(gt) <= settings_->crossing_tolerance) {
    best_ = trial;
    best_g_ = gt;
    finish_crossing();
    return;
  }
  ++iteration_;
  continue_bisection();
}

void Particle::finish_crossing() {
  result_.length += (position(best_) - position(y_)).norm();
  result_.hit = position(best_);
  result_.uv = job_.support->uv(result_.hit);
  result_.outcome = coasted_ ? Outcome::coasted : Outcome::reached;
  result_.field_evaluations = evaluations_;
  if (job_.record_path) result_.path.push_back(result_.hit);
  mode_ = Mode::done;
}

void Particle::finish_lost() {
  const SupportSurface& T = *job_.support;
  result_.outcome = Outcome::lost;
  result_.hit = T.closest_point(job_.start);
  result_.uv = T.uv(result_.hit);
  if (job_.record_path) result_.path.push_back(result_.hit);
  mode_ = Mode::done;
}

}  // namespace blobtex::detail

// Lockstep batches of particles: each round every live particle takes one step (its own h and
// mode, see particle.hpp), and each Runge–Kutta stage's points of all live particles go through
// one batched field call. Every decision stays the particle's own, so the bits are the scalar
// tracer's whatever the batch.
#include "blobtex/particles.hpp"

#include "particle.hpp"

#include <algorithm>
#include <vector>

namespace blobtex {

namespace {

using detail::Particle;

// F_c as it is has a batched form with the same bits (Field::samples). An own primitive's f_i
// and F_c with held crease choices have none, and evaluate point by point: choices exist only
// in trees with one-hot operators, which Field::samples itself evaluates point by point.
bool batchable(const DrivingField& f) { return f.primitive < 0 && f.choices.empty(); }

// At most this many particles are in flight: as one finishes, the next job starts. A batch
// whose finished particles were not replaced spent most rounds with a few stragglers (18.7
// points a field call on average on bench_blobs_64, against 64), and each round's fixed costs
// fell on them.
constexpr std::size_t kInFlight = 64;
static_assert(kInFlight % detail::kLanes == 0, "the lanes store whole vectors of kLanes");

// Fewer points than this are sampled one by one (Field::sample, the same bits as a batch).
constexpr std::size_t kFewest = 2;

// The particles of one batch and the buffers of their stage samples.
class Lockstep {
 public:
  Lockstep(std::span<const TraceJob> jobs, const TraceSettings& settings)
      : jobs_(jobs), settings_(settings), particles_(jobs.size()), points_(std::min(jobs.size(), kInFlight)),
        samples_(points_.size()),
        lanes_(settings.integrator == Integrator::rk45 && settings.motion != MotionModel::dynamic),
        dynamic_lanes_(settings.integrator == Integrator::rk45 && settings.motion == MotionModel::dynamic) {
    for (const TraceJob& job : jobs)
      if (!common_ && batchable(job.field)) common_ = job.field.field;
    all_common_ = std::all_of(jobs.begin(), jobs.end(), [&](const TraceJob& job) {
      return batchable(job.field) && job.field.field == common_;
    });
    if (!jobs.empty() && std::all_of(jobs.begin(), jobs.end(), [&](const TraceJob& job) { return job.support == jobs[0].support; }))
      common_support_ = jobs[0].support;
  }

  void run() {
    while (start(), !live_.empty()) lanes_ ? lane_round() : dynamic_lanes_ ? dynamic_round() : round();
  }

  void results(std::span<TraceResult> out) {
    for (std::size_t k = 0; k < particles_.size(); ++k) out[k] = std::move(particles_[k].result());
  }

 private:
  // Starts the next jobs while fewer than kInFlight particles are live; ∇F at their starts
  // orients each one's force. They join the live ones at the end, in job order.
  void start() {
    fresh_.clear();
    while (live_.size() + fresh_.size() < kInFlight && next_ < jobs_.size()) {
      const std::size_t k = next_++;
      if (particles_[k].begin(jobs_[k], settings_)) fresh_.push_back(&particles_[k]);
    }
    if (fresh_.empty()) return;
    for (std::size_t m = 0; m < fresh_.size(); ++m) points_[m] = fresh_[m]->start();
    sample(fresh_);
    for (std::size_t m = 0; m < fresh_.size(); ++m) fresh_[m]->start_field(samples_[m]);
    for (Particle* p : fresh_)
      if (p->live()) live_.push_back(p);
  }

  // One step of every live particle, stage by stage. Two passes a stage: each is a chain of
  // dependent latencies per particle (a square root and a division; Runge–Kutta sums), and
  // independent particles overlap within a pass.
  void round() {
    const int stages = live_.front()->stages();  // one integrator for the batch
    sample_stage_zero();
    for (int i = 1; i < stages; ++i) {
      Particle::stage_points(live_, i, points_);
      sample(live_);
      Particle::stage_samples(live_, i, samples_);
    }
    for (Particle* p : live_) p->end_step();
    drop_finished();
  }

  // round() for kinematic and electric rk45 particles: the forces and stages of all of them in
  // KinematicLanes.
  void lane_round() {
    const bool electric = settings_.motion == MotionModel::electric;
    lane_stage_zero();
    lane_.reset(live_.size());
    const detail::StagePoints at{lane_x_.data(), lane_y_.data(), lane_z_.data()};
    const SampleArrays got{lane_v_.data(), lane_gx_.data(), lane_gy_.data(), lane_gz_.data()};
    const detail::StagePoints centers{center_x_.data(), center_y_.data(), center_z_.data()};
    if (electric) {
      for (std::size_t m = 0; m < live_.size(); ++m) live_[m]->load_electric_lane(lane_, m, got, centers);
      lane_.electric_forces(0, got, centers);
    } else {
      for (std::size_t m = 0; m < live_.size(); ++m) live_[m]->load_lane(lane_, m);
      lane_.start_forces();
    }
    for (int i = 1; i < 7; ++i) {
      lane_.stage_points(i, at);
      sample_arrays(at, got);
      if (!electric) {
        lane_.stage_forces(i, got);
        continue;
      }
      for (std::size_t m = 0; m < live_.size(); ++m) {
        const Vec3 c = live_[m]->support().center_point(Vec3(at.x[m], at.y[m], at.z[m]));
        center_x_[m] = c.x(), center_y_[m] = c.y(), center_z_[m] = c.z();
      }
      lane_.electric_forces(i, got, centers);
    }
    lane_.finish(settings_.error_tolerance);
    // Stage 6's points are the steps' ends: g_T there for all at once, when they share one T.
    const std::size_t n = live_.size();
    if (common_support_) common_support_->implicit(PointArrays{at.x, at.y, at.z, n}, lane_g_.data());
    for (std::size_t m = 0; m < n; ++m) live_[m]->end_lane_step(lane_, m, got, common_support_ ? &lane_g_[m] : nullptr);
    drop_finished();
  }

  // round() for dynamic rk45 particles: the stages and the steps' ends in DynamicLanes.
  void dynamic_round() {
    lane_stage_zero();
    dynamic_.reset(live_.size());
    const detail::StagePoints at{lane_x_.data(), lane_y_.data(), lane_z_.data()};
    const SampleArrays got{lane_v_.data(), lane_gx_.data(), lane_gy_.data(), lane_gz_.data()};
    for (std::size_t m = 0; m < live_.size(); ++m) live_[m]->load_dynamic_lane(dynamic_, m, got);
    dynamic_.stage_forces(0, got, settings_.viscosity);
    for (int i = 1; i < 7; ++i) {
      dynamic_.stage_points(i, at);
      sample_arrays(at, got);
      dynamic_.stage_forces(i, got, settings_.viscosity);
    }
    // The steps' ends (not stage 6's points here: y5 sums all seven stages) and g_T there.
    const detail::StagePoints ends{center_x_.data(), center_y_.data(), center_z_.data()};
    dynamic_.finish(settings_.error_tolerance, ends);
    const std::size_t n = live_.size();
    if (common_support_) common_support_->implicit(PointArrays{ends.x, ends.y, ends.z, n}, lane_g_.data());
    for (std::size_t m = 0; m < n; ++m) live_[m]->end_dynamic_lane_step(dynamic_, m, got, common_support_ ? &lane_g_[m] : nullptr);
    drop_finished();
  }

  // sample() for the lanes' stage points, which are arrays: the common field takes them as
  // they are (no transposes); the other cases go through sample().
  void sample_arrays(const detail::StagePoints& at, const SampleArrays& got) {
    const std::size_t n = live_.size();
    if (all_common_ && n >= kFewest) return common_->samples(PointArrays{at.x, at.y, at.z, n}, got);
    for (std::size_t m = 0; m < n; ++m) points_[m] = Vec3(at.x[m], at.y[m], at.z[m]);
    sample(live_);
    for (std::size_t m = 0; m < n; ++m) {
      const FieldSample& f = samples_[m];
      got.value[m] = f.value, got.gx[m] = f.gradient.x(), got.gy[m] = f.gradient.y(), got.gz[m] = f.gradient.z();
    }
  }

  // sample_stage_zero() for the lanes, which take stage 0's forces themselves.
  void lane_stage_zero() {
    first_.clear();
    for (Particle* p : live_)
      if (p->lane_stage_point(points_[first_.size()])) first_.push_back(p);
    if (first_.empty()) return;
    sample(first_);
    for (std::size_t m = 0; m < first_.size(); ++m) first_[m]->lane_stage_sample(samples_[m]);
  }

  // Stage 0: only the particles that do not have the sample at y_ already.
  void sample_stage_zero() {
    first_.clear();
    for (Particle* p : live_)
      if (p->stage_point(0, points_[first_.size()])) first_.push_back(p);
    if (first_.empty()) return;
    sample(first_);
    Particle::stage_samples(first_, 0, samples_);
  }

  // samples_[m] = the driving field of particle who[m] at points_[m], m < who.size(). The
  // buffers keep the batch's size: resizing them each stage cost a memset of the samples.
  void sample(const std::vector<Particle*>& who) {
    const std::size_t n = who.size();
    if (n < kFewest) {  // a batched call's set-up (its chunk's box, the gather) costs more here
      for (std::size_t m = 0; m < n; ++m) samples_[m] = who[m]->field().sample(points_[m]);
      return;
    }
    const std::span<const Vec3> points(points_.data(), n);
    const std::span<FieldSample> samples(samples_.data(), n);
    if (all_common_) return common_->samples(points, samples);  // the usual case: one field for all
    sub_points_.clear();
    sub_slots_.clear();
    for (std::size_t m = 0; m < n; ++m) {
      const DrivingField& f = who[m]->field();
      if (batchable(f) && f.field == common_) {
        sub_points_.push_back(points_[m]);
        sub_slots_.push_back(static_cast<int>(m));
      } else {
        samples_[m] = f.sample(points_[m]);
      }
    }
    if (sub_slots_.empty()) return;
    // Field::samples on the points as they are, not a FieldWindow over their box: a batch
    // spreads out along its paths, and gathering for that box cost more than it saved
    // (3× slower on bench_blobs_64, no gain on the demo, measured).
    if (sub_slots_.size() == n) return common_->samples(points, samples);
    sub_samples_.resize(sub_slots_.size());
    common_->samples(sub_points_, sub_samples_);
    for (std::size_t j = 0; j < sub_slots_.size(); ++j) samples_[sub_slots_[j]] = sub_samples_[j];
  }

  // Keeps the live particles in their order (consecutive starts stay together in the batch call).
  void drop_finished() {
    std::erase_if(live_, [](const Particle* p) { return !p->live(); });
  }

  std::span<const TraceJob> jobs_;
  const TraceSettings& settings_;
  std::size_t next_ = 0;  // the next job to start
  std::vector<Particle> particles_;
  std::vector<Particle*> live_;  // into particles_, in job order
  std::vector<Particle*> first_;  // the live particles whose stage 0 needs a sample this round
  std::vector<Particle*> fresh_;  // the particles being started
  const Field* common_ = nullptr;  // the field of the batchable particles
  bool all_common_ = false;        // every particle samples common_ in batch
  const SupportSurface* common_support_ = nullptr;  // every particle's T, when they share one
  std::vector<Vec3> points_, sub_points_;
  std::vector<FieldSample> samples_, sub_samples_;
  std::vector<int> sub_slots_;
  bool lanes_;  // kinematic and electric rk45: lane_round()
  detail::KinematicLanes lane_;
  bool dynamic_lanes_;  // dynamic rk45: dynamic_round()
  detail::DynamicLanes dynamic_;
  // The lanes' stage points and their samples, as arrays (kInFlight is a multiple of kLanes).
  std::vector<double> lane_x_ = std::vector<double>(kInFlight), lane_y_ = lane_x_, lane_z_ = lane_x_;
  std::vector<double> lane_v_ = lane_x_, lane_gx_ = lane_x_, lane_gy_ = lane_x_, lane_gz_ = lane_x_;
  std::vector<double> lane_g_ = lane_x_;  // g_T at the steps' ends
  // Electric: T's centre points at the stage points; dynamic: the steps' ends.
  std::vector<double> center_x_ = lane_x_, center_y_ = lane_x_, center_z_ = lane_x_;
};

}  // namespace

void trace_batch(std::span<const TraceJob> jobs, const TraceSettings& settings, std::span<TraceResult> out) {
  Lockstep batch(jobs, settings);
  batch.run();
  batch.results(out);
}

}  // namespace blobtex

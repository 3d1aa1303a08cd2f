// Private: one particle's trace as a state machine, driven stage by stage, so that the scalar
// tracer (one particle) and the batch tracer (many in lockstep) run the very same decisions and
// arithmetic: rk45 batches take their stages in KinematicLanes (kinematic and electric) or
// DynamicLanes, whose terms are this class's, term by term. Only where the field samples come
// from differs.
#pragma once

#include "blobtex/particles.hpp"
#include "lanes.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace blobtex::detail {

// Position and velocity; kinematic and electric particles use only the position.
using State = Eigen::Matrix<double, 6, 1>;

// Dormand–Prince 5(4)'s stage matrix: stage i is evaluated at y + h Σ_j kA[i][j] k_j; its last
// row is the 5th-order weights, so stage 6 lies at the step's end.
inline constexpr double kA[7][6] = {{0, 0, 0, 0, 0, 0},
                                    {1.0 / 5, 0, 0, 0, 0, 0},
                                    {3.0 / 40, 9.0 / 40, 0, 0, 0, 0},
                                    {44.0 / 45, -56.0 / 15, 32.0 / 9, 0, 0, 0},
                                    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729, 0, 0},
                                    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656, 0},
                                    {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
// Its 5th- and 4th-order weights (kB5 is kA's last row).
inline constexpr double kB5[7] = {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84, 0};
inline constexpr double kB4[7] = {5179.0 / 57600, 0, 7571.0 / 16695, 393.0 / 640, -92097.0 / 339200, 187.0 / 2100, 1.0 / 40};

// The embedded error's weights, 5th minus 4th order (stage 1's is 0).
constexpr double error_weight(int i) { return kB5[i] - kB4[i]; }

// Dormand–Prince's continuous extension (Hairer, Nørsett & Wanner's dopri5): the position at
// θ ∈ [0, 1] along an accepted rk45 step x0 → x1 of length h, from the step's seven stage
// derivatives (k[6] at x1), with no further field evaluation. Exact at both ends, where its
// slope is h·k[0] and h·k[6]; fourth order in between.
struct DenseStep {
  Vec3 r[5];
  Vec3 at(double theta) const {
    const double rest = 1 - theta;
    return r[0] + theta * (r[1] + rest * (r[2] + theta * (r[3] + rest * r[4])));
  }
};
DenseStep dense_step(const Vec3& x0, const Vec3& x1, double h, const State* k);

class Particle {
 public:
  // User-provided, so that a batch's std::vector<Particle>(n) does not zero each 1.3 KB particle
  // before constructing it (value-initialization does, for an implicit default constructor);
  // the members below that have no initializer are written before they are read.
  Particle() {}
  // Sets up the trace of `job`. False when there is nothing to integrate (the start lies on T,
  // the result is final); otherwise start_field() comes next, with the field at job.start.
  bool begin(const TraceJob& job, const TraceSettings& settings);
  // Orients the force from ∇F at the start (not counted as an evaluation) and plans step one.
  void start_field(const FieldSample& f0);

  bool live() const { return mode_ != Mode::done; }
  int stages() const;  // stages per step (1, 4 or 7)
  // The current step's stage i (in order 0 … stages()−1): where the field is needed (`out`,
  // written in place: a returned copy stalled on store forwarding), then its sample. False when
  // the particle already has the sample there and has used it: then stage i needs no sample.
  bool stage_point(int i, Vec3& out);
  void stage_sample(int i, const FieldSample& f);
  // The same for a lockstep batch, in one loop each (the per-particle code inlined): stage i ≥ 1
  // of every particle (each needs a sample), and the samples of stage i.
  static void stage_points(std::span<Particle* const> ps, int i, std::span<Vec3> out);
  static void stage_samples(std::span<Particle* const> ps, int i, std::span<const FieldSample> f);
  // After the last stage: the step's outcome (accept, reject, cross, bisect, finish) and the next step.
  void end_step();
  // The same step through KinematicLanes (rk45, kinematic): stage 0's point and sample are
  // taken here as above but its force is not (lane_stage_point, lane_stage_sample), the lanes
  // take stages 0–6 from load_lane() and hand back the step, with the field at its end.
  bool lane_stage_point(Vec3& out);
  void lane_stage_sample(const FieldSample& f);
  void load_lane(KinematicLanes& lanes, std::size_t lane) const;
  // Electric rk45 particles go through the same lanes, their stage 0's sample and T's centre
  // there put at index `lane` of `samples` and `centers` for electric_forces(0, …).
  void load_electric_lane(KinematicLanes& lanes, std::size_t lane, const SampleArrays& samples,
                          const StagePoints& centers) const;
  // g_end: g_T at the step's end when the batch has it (SupportSurface::implicit over all the
  // ends at once), or null.
  // `got`: the field at the batch's stage 6 points, this particle's at index `lane`.
  void end_lane_step(const KinematicLanes& lanes, std::size_t lane, const SampleArrays& got, const double* g_end);
  // The same through DynamicLanes (rk45, dynamic): stage 0's point and sample as for
  // KinematicLanes (lane_stage_point, lane_stage_sample), put at index `lane` of `samples` for
  // DynamicLanes::stage_forces(0, …); the stages, the step's end and factor in the lanes.
  void load_dynamic_lane(DynamicLanes& lanes, std::size_t lane, const SampleArrays& samples) const;
  void end_dynamic_lane_step(const DynamicLanes& lanes, std::size_t lane, const SampleArrays& got, const double* g_end);

  const DrivingField& field() const { return job_.field; }
  const SupportSurface& support() const { return *job_.support; }
  const Vec3& start() const { return job_.start; }
  TraceResult& result() { return result_; }

 private:
  enum class Mode : unsigned char { integrate, bisect, done };

  // The field at a point, kept for a later stage that falls on the very same point.
  struct KnownSample {
    Vec3 point = Vec3::Constant(std::numeric_limits<double>::quiet_NaN());  // matches no point
    FieldSample sample;
  };

  // The force (paper §3.2) at a stage's state, given the field there.
  void derivative(const State& y, const FieldSample& f, State& dy);
  void force(const State& y, const FieldSample& f, State& dy);  // derivative() without the count
  const KnownSample* known_at(const Vec3& x) const;
  Vec3 unit_force(const FieldSample& f);  // s∇F/|∇F|, or the last direction where ∇F vanishes
  Vec3 attraction(const Vec3& x) const;
  State combine(bool want_error, double* error) const;
  double step_factor(double error) const;  // rk45's next step over this one (step_factors)
  double retry_factor(double error, double factor) const;  // the same after a rejected step
  State combine_position(bool want_error, double* error) const;
  void end_integration_step(const State& next, double error, double factor);
  void end_bisection_step(const State& trial);
  void continue_bisection();
  void finish_crossing();
  void finish_lost();
  void plan_step();
  bool confined();  // counts a path point; true when the confinement check found the particle lost
  void stride();
  // Whether the chord from y_ to `to` (g_T there `g_to`, on y_'s side) passes through T and out
  // again: a step longer than a thin support would pass it by.
  // `chord` is |to − y|.
  bool passes_through_support(const Vec3& to, double g_to, double chord) const;
  void bisect_line(const Vec3& d, double h, double g_end);
  void cross_dense(const State& next, double g_end);
  template <class PointAt>
  void bisect_crossing(PointAt&& point_at, double hi, double g_end);

  TraceJob job_;
  const TraceSettings* settings_ = nullptr;
  TraceResult result_;
  Mode mode_ = Mode::done;
  // During end_lane_step: the lanes that hold this step's stage forces, and g_T at its end.
  struct LaneRef {
    const KinematicLanes* lanes = nullptr;
    std::size_t index = 0;
    const double* g_end = nullptr;
    const DynamicLanes* dynamic = nullptr;  // or these hold the stage forces
  } lane_;
  double end_implicit(const State& end) const;  // g_T at the current step's end

  // Motion: sign and orientation fixed at the start.
  double s_ = 1;             // +1: inward (+∇F), −1: outward (−∇F)
  double attract_sign_ = 1;  // orientation of a(x) on the start side of T
  double vanishing_ = 0;     // |∇F| below this counts as zero
  double side_ = 1;          // sign of g_T before the crossing
  double g_y_ = 0;           // g_T at y_
  Vec3 last_direction_ = Vec3::UnitX();
  bool coasted_ = false;
  int evaluations_ = 0;
  int flat_stages_ = 0;      // stages of the current step where the field was flat
  double last_error_ = 0;    // rk45: the error estimate of the last accepted step (PI control)
  bool retried_ = false;     // rk45: the current step follows a rejected try of it

  // Integration: y is the accepted state, the current step goes from y by h_step_.
  State y_ = State::Zero();
  double h_ = 0;             // next integration step
  double h_used_ = 0;        // the integration step that crossed T (bisection bracket)
  double h_step_ = 0;        // the step being taken (h_, or a bisection's trial length)
  // Stage 0 sits at y_. Its sample is known when y_ has not moved since (a rejected step, each
  // step of a crossing bisection, the first step: the start's sample), or when y_ is the end of
  // an accepted rk45 step, whose last stage is evaluated at that very point (Dormand–Prince's
  // "first same as last"). The points are compared bit for bit, so the results keep their bits.
  KnownSample at_y_, at_last_stage_;

  // Stall detection over windows of accepted steps.
  int window_steps_ = 0;
  Vec3 window_start_ = Vec3::Zero();
  double window_length_ = 0;

  // Confinement over long spans of path (see confined()): every kMarkEvery path points, where
  // the particle was and the path length so far, the last kMarks of them (a ring).
  static constexpr int kMarks = 8, kMarkEvery = 256;
  int since_mark_ = 0;
  int marks_taken_ = 0;

  // What a batch's kinematic rk45 step leaves untouched comes last: the members above are read
  // or written every round, and a live batch's particles (~1.3 KB each) outgrow the L1 cache.
  State k_[7];  // the current step's stage derivatives (in the lanes, only a crossing copies them here)
  State stage_y_ = State::Zero();  // the state at the stage being evaluated (not in the lanes)
  Vec3 marks_[kMarks];
  double mark_lengths_[kMarks] = {};

  // Crossing bisection.
  double lo_ = 0, hi_ = 0, best_g_ = 0;
  State best_;
  int iteration_ = 0;
};

}  // namespace blobtex::detail

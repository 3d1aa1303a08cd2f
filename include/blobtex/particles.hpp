// The particle system of paper §3: particles at rest on S travel along a force field derived
// from ∇F until they cross the support surface T, where they pick up texture coordinates.
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/field.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/support.hpp"

#include <span>
#include <vector>

namespace blobtex {

// The field that drives a particle: F_c, or one primitive's own density f_i (trace_field own).
// With `choices` (Field::crease_choices at the start point) the one-hot operators stay fixed.
struct DrivingField {
  const Field* field = nullptr;
  int primitive = -1;           // < 0: the composite field
  std::span<const int> choices; // held crease choices (own field: the polyline piece, one entry);
                                // empty: evaluate the field as it is

  FieldSample sample(const Vec3& x) const {
    if (primitive >= 0)
      return choices.empty() ? field->primitive_sample(primitive, x) : field->primitive_sample(primitive, x, choices[0]);
    return choices.empty() ? field->sample(x) : field->sample(x, choices);
  }
};

// Settings of the tracer, in absolute scene units (see resolve_trace_settings).
struct TraceSettings {
  MotionModel motion = MotionModel::kinematic;
  double viscosity = 1;                 // γ (dynamic)
  Direction direction = Direction::automatic;
  Integrator integrator = Integrator::rk45;
  Crossing crossing = Crossing::continuous;  // the crossing search (see Crossing)
  double step = 0.01;                   // fixed step (euler, rk4) / first step (rk45)
  double max_step = 0.1;                // rk45's largest step; also the coasting step
  double error_tolerance = 1e-7;        // rk45 local error per step (scene units)
  double crossing_tolerance = 1e-7;     // |g_T| at the reported crossing
  int max_steps = 20000;
  double max_length = 100;              // path length after which the particle is lost
  bool record_path = false;             // keep every step's position (for trajectories)
};

// Turns the scene's texturing settings into absolute tracer settings; `scene_size` is the
// diagonal of the scene's bounds (tolerances and the default length limit scale with it).
TraceSettings resolve_trace_settings(const TexturingSettings& texturing, double scene_size);

enum class Outcome { reached, coasted, lost };

// Where one particle ended.
struct TraceResult {
  Vec3 hit = Vec3::Zero();     // on T (reached, coasted) or T's closest point to the start (lost)
  Vec2 uv = Vec2::Zero();      // T's parametric coordinates at `hit`
  Outcome outcome = Outcome::reached;
  int steps = 0;               // integration steps, crossing refinement included
  int field_evaluations = 0;   // gradient evaluations
  double length = 0;           // path length travelled
  std::vector<Vec3> path;      // start, each step, hit (when record_path)
};

// One particle of a batch: where it starts, what drives it, the support it aims for.
struct TraceJob {
  Vec3 start = Vec3::Zero();
  DrivingField field;
  const SupportSurface* support = nullptr;
  bool record_path = false;  // overrides TraceSettings::record_path
};

// Traces the jobs in lockstep, each Runge–Kutta stage of all live particles in one batched field
// call; out[k] has the same bits as the scalar trace of jobs[k]. At most 64 particles are in
// flight, the next job starting as one finishes. Neighbouring starts in order keep the batch
// clustered; texturing passes 64 at a time, which measured faster than 256 on the demo.
void trace_batch(std::span<const TraceJob> jobs, const TraceSettings& settings, std::span<TraceResult> out);

// Traces particles from points of S to one support surface.
class ParticleTracer {
 public:
  ParticleTracer(DrivingField field, const SupportSurface& support, const TraceSettings& settings);
  TraceResult trace(const Vec3& start) const;
  // A batch of starts in lockstep (trace_batch): out[k] is trace(starts[k]), bit for bit.
  void trace(std::span<const Vec3> starts, std::span<TraceResult> out) const;

 private:
  DrivingField field_;
  const SupportSurface* support_;
  TraceSettings settings_;
};

// Particle outcome counts over many traces.
struct TraceCounts {
  long long reached = 0, coasted = 0, lost = 0;
  long long steps = 0, field_evaluations = 0;
  void add(const TraceResult& r);
  void add(const TraceCounts& c);
  long long particles() const { return reached + coasted + lost; }
};

}  // namespace blobtex

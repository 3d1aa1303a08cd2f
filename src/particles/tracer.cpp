// The tracer's settings and entry points; the integration itself is particle.cpp, the
// lockstep batches batch.cpp.
#include "blobtex/particles.hpp"

#include "particle.hpp"

#include <algorithm>
#include <cmath>

namespace blobtex {

TraceSettings resolve_trace_settings(const TexturingSettings& t, double scene_size) {
  TraceSettings s;
  const double size = scene_size > 0 ? scene_size : 1.0;
  s.motion = t.motion;
  s.viscosity = t.viscosity;
  s.direction = t.direction;
  s.integrator = t.integrator;
  s.crossing = t.crossing;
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

// One particle driven through the same state machine as a batch, with scalar samples. (A batch
// of one was 1.5–2.2× slower: its lanes and batched field calls are set up for many.)
TraceResult ParticleTracer::trace(const Vec3& start) const {
  detail::Particle p;
  if (p.begin({start, field_, support_, settings_.record_path}, settings_)) {
    p.start_field(field_.sample(start));
    const int stages = p.stages();
    while (p.live()) {
      for (int i = 0; i < stages; ++i) {
        Vec3 x;
        if (p.stage_point(i, x)) p.stage_sample(i, field_.sample(x));
      }
      p.end_step();
    }
  }
  return std::move(p.result());
}

void ParticleTracer::trace(std::span<const Vec3> starts, std::span<TraceResult> out) const {
  std::vector<TraceJob> jobs(starts.size());
  for (std::size_t k = 0; k < starts.size(); ++k) jobs[k] = {starts[k], field_, support_, settings_.record_path};
  trace_batch(jobs, settings_, out);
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

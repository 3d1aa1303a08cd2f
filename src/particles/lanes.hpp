// Private: the Runge–Kutta arithmetic of a lockstep batch of rk45 particles, kLanes particles
// to a vector: kinematic and electric ones in KinematicLanes (their position-only sums),
// dynamic ones in DynamicLanes. Each particle's decisions (accept, reject, cross, stride) stay in
// Particle; the lanes take its step's forces, stage points and end. A lane's result depends on
// nothing but its own inputs, so one particle has the same bits in any batch and any slot.
#pragma once

#include "blobtex/field.hpp"

#include <Eigen/Core>

#include <span>
#include <vector>

namespace blobtex::detail {

// Particles to a vector: 8 doubles, one AVX-512 register (two AVX2 ones where there is none).
inline constexpr int kLanes = 8;
using Lanes = Eigen::Array<double, kLanes, 1>;

// What the lanes need of a particle's step: where it starts, its length, ∇F there (stage 0's
// sample), and what the unit force needs where ∇F vanishes.
struct LaneStart {
  Vec3 x;
  double h;
  Vec3 g0;
  double last_error; // the particle's last accepted step's error estimate (0 before its first)
  double s;          // +1 inward, −1 outward
  double vanishing;  // |∇F| at or below this counts as zero
  Vec3 last_direction;
};

// A step's results for one particle (its stages' forces stay in the lanes: see force()).
struct LaneStep {
  Vec3 end;            // the 5th-order end, which is also stage 6's point
  double error = 0;    // |5th − 4th order| (the embedded error estimate)
  double factor = 1;   // the next step's length over this one's, from the error
  int flat_stages = 0; // of stages 0–6, those where ∇F vanished
  double moved = 0;    // |end − x|, as Vec3::norm() takes it
  Vec3 direction;      // (end − x)/moved, as Vec3::normalized() takes it (moved > 0)
};

// Where the stages' points go: point m at (x[m], y[m], z[m]), as PointArrays reads them.
struct StagePoints {
  double* x = nullptr;
  double* y = nullptr;
  double* z = nullptr;
};

// rk45's next step over this one, for kLanes steps at once. A rejected step (error > tol) is
// retried 0.9 (tol/error)^0.2 as long; an accepted one is followed by one 0.9 (tol/error)^0.17
// (max(last, 10⁻⁴ tol)/tol)^0.04 as long, with `last` the error of the accepted step before it
// (Gustafsson's PI control, with the constants of Hairer & Wanner's dopri5: a step after one
// of small error grows less, so fewer steps grow past the tolerance and are rejected). Clamped to
// [0.2, 5]; an error of 0 gives 5. The powers are exp and log, vectorized (a scalar pow was 3%
// of a batch). A particle traced alone, of any motion model, takes its factor from lane 0, for
// the same bits. (Defined in lanes.cpp, whose pragmas quiet GCC 12.2's false warnings in 8-wide exp and log.)
Lanes step_factors(const Lanes& error, const Lanes& last_error, double tolerance);

class KinematicLanes {
 public:
  // Starts a step for `n` particles; load() each of them, then start_forces(), before stage 1.
  void reset(std::size_t n);
  void load(std::size_t m, const LaneStart& start);
  // load() from the values themselves: a LaneStart built on the stack was read back lane by lane.
  void load(std::size_t m, const Vec3& x, double h, const Vec3& g0, double last_error, double s, double vanishing,
            const Vec3& last_direction);
  // Stage 0's forces, from the loaded gradients: one vector pass, not a scalar square root and
  // division a particle (5.7% of the demo's batch time, perf).
  void start_forces();
  // Electric particles (paper §3.2's mix of ∇F and an attraction towards T's centre; the same
  // position-only sums): loaded with their attraction's sign, x as stage 0's point; then
  // electric_forces(0, …) with the samples and centre points there.
  void load_electric(std::size_t m, const Vec3& x, double h, double last_error, double s, double vanishing,
                     const Vec3& last_direction, double attract_sign);
  // Stage i's electric forces, as Particle::force takes them, from the samples and T's centre
  // points (SupportSurface::center_point) of the stage points.
  void electric_forces(int i, const SampleArrays& samples, const StagePoints& centers);
  // Stage i ≥ 1's points of every particle, into out's arrays at [0 … n). Each array has
  // room for n rounded up to a multiple of kLanes: the lanes store whole vectors.
  void stage_points(int i, const StagePoints& out);
  // Stage i's forces from the field's gradients at those points (arrays as above).
  void stage_forces(int i, const SampleArrays& samples);
  // After stage 6: the end, error estimate and step factor of each step, for a local error
  // tolerance `tolerance`, and how far and which way it moved.
  void finish(double tolerance);
  LaneStep step(std::size_t m) const;
  Vec3 force(std::size_t m, int i) const;  // particle m's stage i force (only a crossing needs it)
  double moved(std::size_t m) const { return blocks_[m / kLanes].moved[static_cast<int>(m % kLanes)]; }
  Vec3 direction(std::size_t m) const;  // LaneStep's moved and direction, alone

 private:
  template <int I>
  void stage_points_at(const StagePoints& out);
  struct Block;
  static void unit_forces(Block& b, int i, const Lanes (&g)[3]);

  struct Block {  // particles kLanes b … kLanes b + kLanes − 1
    Lanes x[3], h, s, vanishing, last[3], last_error, attract;
    Lanes k[7][3];
    Lanes point[3];  // the last stage's point (after stage 6: the step's end)
    Lanes flat, error, factor;
    Lanes moved, direction[3];
  };
  std::vector<Block> blocks_;
  std::size_t n_ = 0;
};

// The same for dynamic rk45 particles (position and velocity, paper §3.2's viscous motion):
// stages 0–6 and the step's end in lanes, term by term as Particle's scalar sums take them
// (every term of the stage matrix, zeros too, and the error's norm in Eigen's order), so a
// particle's bits are the scalar tracer's. The scalar sums were 44% of a dynamic demo batch
// (perf), and its scalar step factors' std::pow 16% after them.
class DynamicLanes {
 public:
  using State6 = Eigen::Matrix<double, 6, 1>;
  void reset(std::size_t n);
  // Particle m's step: its state y (also stage 0's), length h, and its force's terms; then
  // stage_forces(0, …) with the samples at y.
  void load(std::size_t m, const State6& y, double h, double last_error, double s, double vanishing,
            const Vec3& last_direction);
  void stage_points(int i, const StagePoints& out);  // as KinematicLanes::stage_points
  // Stage i's derivatives (i = 0 too): (v, s∇F − viscosity·v), or (last direction, 0) where ∇F vanishes.
  void stage_forces(int i, const SampleArrays& samples, double viscosity);
  // The 5th-order end, |5th − 4th order| and step factor (step_factors) of each step; the ends'
  // positions go to `ends` (arrays as in stage_points).
  void finish(double tolerance, const StagePoints& ends);
  State6 end(std::size_t m) const;
  double error(std::size_t m) const { return blocks_[m / kLanes].error[static_cast<int>(m % kLanes)]; }
  double factor(std::size_t m) const { return blocks_[m / kLanes].factor[static_cast<int>(m % kLanes)]; }
  int flat_stages(std::size_t m) const {  // of stages 0–6
    return static_cast<int>(blocks_[m / kLanes].flat[static_cast<int>(m % kLanes)]);
  }
  Vec3 stage_six_point(std::size_t m) const;  // where stage 6 was sampled
  // How far and which way the step moves the position, as KinematicLanes::moved and direction.
  double moved(std::size_t m) const { return blocks_[m / kLanes].moved[static_cast<int>(m % kLanes)]; }
  Vec3 direction(std::size_t m) const;
  State6 force(std::size_t m, int i) const;    // stage i's derivative (only a crossing needs it)

 private:
  template <int I>
  void stage_points_at(const StagePoints& out);

  struct Block {
    Lanes y[6], h, s, vanishing, last[3], last_error;
    Lanes k[7][6];
    Lanes point[6];  // the last stage's state
    Lanes flat, end[6], error, factor;
    Lanes moved, direction[3];
  };
  std::vector<Block> blocks_;
  std::size_t n_ = 0;
};

// Inline: the batch tracer moves every live particle in and out of the lanes each round, and
// out-of-line calls passed each one through a struct in memory.
inline void KinematicLanes::load(std::size_t m, const Vec3& x, double h, const Vec3& g0, double last_error, double s,
                                 double vanishing, const Vec3& last_direction) {
  Block& b = blocks_[m / kLanes];
  const int l = static_cast<int>(m % kLanes);
  for (int c = 0; c < 3; ++c) {
    b.x[c][l] = x[c];
    b.k[0][c][l] = g0[c];  // start_forces() makes it the force
    b.last[c][l] = last_direction[c];
  }
  b.h[l] = h;
  b.last_error[l] = last_error;
  b.s[l] = s;
  b.vanishing[l] = vanishing;
  b.flat[l] = 0;
}

inline void KinematicLanes::load_electric(std::size_t m, const Vec3& x, double h, double last_error, double s,
                                          double vanishing, const Vec3& last_direction, double attract_sign) {
  load(m, x, h, Vec3::Zero(), last_error, s, vanishing, last_direction);  // electric_forces(0, …) sets k[0]
  Block& b = blocks_[m / kLanes];
  const int l = static_cast<int>(m % kLanes);
  b.attract[l] = attract_sign;
  for (int c = 0; c < 3; ++c) b.point[c][l] = x[c];
}

inline void KinematicLanes::load(std::size_t m, const LaneStart& p) {
  load(m, p.x, p.h, p.g0, p.last_error, p.s, p.vanishing, p.last_direction);
}

inline LaneStep KinematicLanes::step(std::size_t m) const {
  const Block& b = blocks_[m / kLanes];
  const int l = static_cast<int>(m % kLanes);
  LaneStep s;
  s.end = Vec3(b.point[0][l], b.point[1][l], b.point[2][l]);
  s.error = b.error[l];
  s.factor = b.factor[l];
  s.flat_stages = static_cast<int>(b.flat[l]);
  s.moved = b.moved[l];
  s.direction = Vec3(b.direction[0][l], b.direction[1][l], b.direction[2][l]);
  return s;
}

inline Vec3 KinematicLanes::direction(std::size_t m) const {
  const Block& b = blocks_[m / kLanes];
  const int l = static_cast<int>(m % kLanes);
  return Vec3(b.direction[0][l], b.direction[1][l], b.direction[2][l]);
}

inline Vec3 KinematicLanes::force(std::size_t m, int i) const {
  const Block& b = blocks_[m / kLanes];
  const int l = static_cast<int>(m % kLanes);
  return Vec3(b.k[i][0][l], b.k[i][1][l], b.k[i][2][l]);
}

inline void DynamicLanes::load(std::size_t m, const State6& y, double h, double last_error, double s, double vanishing,
                               const Vec3& last_direction) {
  Block& b = blocks_[m / kLanes];
  const int l = static_cast<int>(m % kLanes);
  for (int c = 0; c < 6; ++c) b.y[c][l] = y[c], b.point[c][l] = y[c];
  for (int c = 0; c < 3; ++c) b.last[c][l] = last_direction[c];
  b.h[l] = h;
  b.last_error[l] = last_error;
  b.s[l] = s;
  b.vanishing[l] = vanishing;
  b.flat[l] = 0;
}

inline DynamicLanes::State6 DynamicLanes::end(std::size_t m) const {
  const Block& b = blocks_[m / kLanes];
  const int l = static_cast<int>(m % kLanes);
  State6 e;
  for (int c = 0; c < 6; ++c) e[c] = b.end[c][l];
  return e;
}

inline Vec3 DynamicLanes::stage_six_point(std::size_t m) const {
  const Block& b = blocks_[m / kLanes];
  const int l = static_cast<int>(m % kLanes);
  return Vec3(b.point[0][l], b.point[1][l], b.point[2][l]);
}

inline Vec3 DynamicLanes::direction(std::size_t m) const {
  const Block& b = blocks_[m / kLanes];
  const int l = static_cast<int>(m % kLanes);
  return Vec3(b.direction[0][l], b.direction[1][l], b.direction[2][l]);
}

inline DynamicLanes::State6 DynamicLanes::force(std::size_t m, int i) const {
  const Block& b = blocks_[m / kLanes];
  const int l = static_cast<int>(m % kLanes);
  State6 k;
  for (int c = 0; c < 6; ++c) k[c] = b.k[i][c][l];
  return k;
}

}  // namespace blobtex::detail

// Dormand–Prince 5(4) stages of kinematic particles, kLanes to a vector: the scalar form spent
// about a quarter of a batch's time on these sums and unit forces (perf, demo), one particle at
// a time, each a chain of dependent latencies.
#include "lanes.hpp"

#include "particle.hpp"

#include <algorithm>
#include <utility>

#if defined(EIGEN_VECTORIZE_AVX512)
#include <immintrin.h>
#endif

// GCC 12.2 warns of its own _mm512_undefined_pd in 8-wide intrinsics (PR 105593).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

namespace blobtex::detail {

namespace {

constexpr double kPiBeta = 0.04;  // PI control's weight of the last accepted error (dopri5's beta)

// √ of each lane, correctly rounded (std::sqrt's bits, as the scalar tracer takes it). Eigen's
// own 8-wide sqrt is not: under its default EIGEN_FAST_MATH, psqrt<Packet8d> (taken for sizes
// that are multiples of 8) is rsqrt14 and two Newton steps; its 4- and 2-wide ones are exact.
inline Lanes sqrt_lanes(const Lanes& a) {
#if defined(EIGEN_VECTORIZE_AVX512) && EIGEN_FAST_MATH
  if constexpr (kLanes % 8 == 0) {
    Lanes r;  // fixed-size Eigen arrays of 8k doubles are 64-byte aligned
    for (int l = 0; l < kLanes; l += 8) _mm512_store_pd(r.data() + l, _mm512_sqrt_pd(_mm512_load_pd(a.data() + l)));
    return r;
  }
#endif
  return a.sqrt();
}

// Lane by lane, a > b ? x : y (Greater) or a <= b ? x : y (not Greater); a NaN compares
// false. Eigen 3.4's select() is not vectorized: it went lane by lane, extracting each.
template <bool Greater>
inline Lanes where(const Lanes& a, const Lanes& b, const Lanes& x, const Lanes& y) {
#if defined(EIGEN_VECTORIZE_AVX512)
  if constexpr (kLanes % 8 == 0) {
    Lanes r;
    for (int l = 0; l < kLanes; l += 8) {
      const __mmask8 m = _mm512_cmp_pd_mask(_mm512_load_pd(a.data() + l), _mm512_load_pd(b.data() + l),
                                            Greater ? _CMP_GT_OQ : _CMP_LE_OQ);
      _mm512_store_pd(r.data() + l, _mm512_mask_blend_pd(m, _mm512_load_pd(y.data() + l), _mm512_load_pd(x.data() + l)));
    }
    return r;
  }
#endif
  if constexpr (Greater) return (a > b).select(x, y);
  else return (a <= b).select(x, y);
}

// Whether every lane lies outside [lo, hi] (a NaN lies inside).
inline bool all_outside(const Lanes& a, double lo, double hi) {
#if defined(EIGEN_VECTORIZE_AVX512)
  if constexpr (kLanes == 8) {
    const __m512d v = _mm512_load_pd(a.data());
    return (_mm512_cmp_pd_mask(v, _mm512_set1_pd(lo), _CMP_LT_OQ) | _mm512_cmp_pd_mask(v, _mm512_set1_pd(hi), _CMP_GT_OQ)) == 0xFF;
  }
#endif
  return ((a < lo) || (a > hi)).all();
}

// Vec3::norm() of each lane's (v0, v1, v2), term by term: (v0² + v1²) + v2², its square root.
inline Lanes norms(const Lanes& v0, const Lanes& v1, const Lanes& v2) { return sqrt_lanes(v0 * v0 + v1 * v1 + v2 * v2); }

// How far and which way each lane moved from `from` to `to`: Vec3::norm() and normalized().
inline void moved_and_direction(const Lanes* to, const Lanes* from, Lanes& moved, Lanes (&direction)[3]) {
  Lanes d[3];
  for (int c = 0; c < 3; ++c) d[c] = to[c] - from[c];
  moved = norms(d[0], d[1], d[2]);
  for (int c = 0; c < 3; ++c) direction[c] = d[c] / moved;
}

}  // namespace

Lanes step_factors(const Lanes& error, const Lanes& last_error, double tolerance) {
  const Lanes accepted = where<false>(error, Lanes::Constant(tolerance), Lanes::Ones(), Lanes::Zero());
  const Lanes last = (last_error.max(1e-4 * tolerance) / tolerance).log();
  const Lanes exponent = 0.2 - (0.75 * kPiBeta) * accepted;
  return (0.9 * (exponent * (tolerance / error).log() + (kPiBeta * accepted) * last).exp()).min(5.0).max(0.2);
}

namespace {

// step_factors(), but where tol/error lies far outside [1.4e-4, 2.2e5] in every lane the clamp
// decides, as in Particle::step_factor, and the powers are skipped: half the demo's lanes lie
// there, and a third of its blocks have only such lanes.
Lanes clamped_factors(const Lanes& error, const Lanes& last_error, double tolerance) {
  const Lanes ratio = tolerance / error;
  if (all_outside(ratio, 1.4e-4, 2.2e5))
    return where<true>(ratio, Lanes::Constant(2.2e5), Lanes::Constant(5.0), Lanes::Constant(0.2));
  return step_factors(error, last_error, tolerance);
}

}  // namespace

void KinematicLanes::reset(std::size_t n) {
  n_ = n;
  blocks_.resize((n + kLanes - 1) / kLanes);
  if (n % kLanes == 0) return;
  // Unused lanes of the last block: zeros (a step of length 0 from the origin), never garbage.
  Block& b = blocks_.back();
  for (Lanes* a : {&b.h, &b.s, &b.vanishing, &b.flat, &b.error, &b.last_error, &b.attract}) a->setZero();
  for (int c = 0; c < 3; ++c) {
    b.x[c].setZero(), b.last[c].setZero(), b.point[c].setZero();
    for (int i = 0; i < 7; ++i) b.k[i][c].setZero();
  }
  b.k[0][0].setOnes();  // a gradient (1, 0, 0) that start_forces() takes as not flat: s = 0 gives k = 0
}

namespace {

// f(std::integral_constant<int, i>) for a stage i in 1 … 6: the stages' sums are unrolled per stage.
template <class F>
void with_stage(int i, F&& f) {
  switch (i) {
    case 1: return f(std::integral_constant<int, 1>{});
    case 2: return f(std::integral_constant<int, 2>{});
    case 3: return f(std::integral_constant<int, 3>{});
    case 4: return f(std::integral_constant<int, 4>{});
    case 5: return f(std::integral_constant<int, 5>{});
    case 6: return f(std::integral_constant<int, 6>{});
  }
}

// x_c += h a_IJ k_J,c over J, unrolled: the stage matrix's entries fold into the code (its
// zeros drop out), and the three components' chains of multiply-adds run side by side in
// registers.
template <int I, class Block, int... J>
[[gnu::always_inline]] inline void add_stages(const Block& b, Lanes& x, Lanes& y, Lanes& z,
                                              std::integer_sequence<int, J...>) {
  const auto add = [&]<int K>(std::integral_constant<int, K>) {
    if constexpr (kA[I][K] != 0) {
      const Lanes ha = b.h * kA[I][K];
      x += ha * b.k[K][0], y += ha * b.k[K][1], z += ha * b.k[K][2];
    }
  };
  (add(std::integral_constant<int, J>{}), ...);
}

}  // namespace

template <int I>
void KinematicLanes::stage_points_at(const StagePoints& out) {
  for (std::size_t first = 0; first < n_; first += kLanes) {
    Block& b = blocks_[first / kLanes];
    Lanes x, y, z;  // assigned, not copy-constructed: a plain copy went by 16-byte moves, then
    x = b.x[0], y = b.x[1], z = b.x[2];  // stalled 32-byte reads on store forwarding
    add_stages<I>(b, x, y, z, std::make_integer_sequence<int, I>{});
    b.point[0] = x, b.point[1] = y, b.point[2] = z;
    Eigen::Map<Lanes>(out.x + first) = x, Eigen::Map<Lanes>(out.y + first) = y, Eigen::Map<Lanes>(out.z + first) = z;
  }
}

void KinematicLanes::stage_points(int i, const StagePoints& out) {
  with_stage(i, [&](auto stage) { stage_points_at<decltype(stage)::value>(out); });
}

// The unit force s∇F/|∇F| at stage i, or the last direction of travel where ∇F vanishes (not
// above `vanishing`, or NaN: as Particle::force). Branch-free: lane-by-lane tests of which lane
// is flat compiled to eight dependent compares and branches on the square roots (perf: 8% of
// a demo batch), where independent blocks could overlap their square roots and divisions.
[[gnu::always_inline]] inline void KinematicLanes::unit_forces(Block& b, int i, const Lanes (&g)[3]) {
  const Lanes norm = norms(g[0], g[1], g[2]);
  const Lanes scale = b.s / norm;
  for (int c = 0; c < 3; ++c) b.k[i][c] = where<true>(norm, b.vanishing, scale * g[c], b.last[c]);
  b.flat += where<true>(norm, b.vanishing, Lanes::Zero(), Lanes::Ones());
}

void KinematicLanes::start_forces() {
  for (Block& b : blocks_) {
    const Lanes g[3] = {b.k[0][0], b.k[0][1], b.k[0][2]};
    unit_forces(b, 0, g);
  }
}

// Lanes past n hold whatever the arrays hold there; they are never read back.
void KinematicLanes::stage_forces(int i, const SampleArrays& samples) {
  for (std::size_t first = 0; first < n_; first += kLanes) {
    const Lanes g[3] = {Eigen::Map<const Lanes>(samples.gx + first), Eigen::Map<const Lanes>(samples.gy + first),
                        Eigen::Map<const Lanes>(samples.gz + first)};
    unit_forces(blocks_[first / kLanes], i, g);
  }
}

// Particle::force's electric case, term by term: k₀ = clamp(F, 0, 1) (std::clamp's NaN and −0
// included), mix = k₀ u + (1 − k₀) a with u the unit force (only where k₀ > 0, which alone
// counts a flat stage; elsewhere k₀·0) and a the unit attraction (x − centre)/|x − centre|, then
// mix/|mix|; the last direction where either length is 0.
void KinematicLanes::electric_forces(int i, const SampleArrays& samples, const StagePoints& centers) {
  const Lanes zero = Lanes::Zero(), one = Lanes::Ones();
  for (std::size_t first = 0; first < n_; first += kLanes) {
    Block& b = blocks_[first / kLanes];
    const Lanes g[3] = {Eigen::Map<const Lanes>(samples.gx + first), Eigen::Map<const Lanes>(samples.gy + first),
                        Eigen::Map<const Lanes>(samples.gz + first)};
    const Lanes value = Eigen::Map<const Lanes>(samples.value + first);
    const Lanes k0 = where<true>(zero, value, zero, where<true>(value, one, one, value));  // std::clamp(F, 0, 1)
    const Lanes norm = norms(g[0], g[1], g[2]);
    const Lanes scale = b.s / norm;
    const Lanes center[3] = {Eigen::Map<const Lanes>(centers.x + first), Eigen::Map<const Lanes>(centers.y + first),
                             Eigen::Map<const Lanes>(centers.z + first)};
    Lanes d[3], mix[3];
    for (int c = 0; c < 3; ++c) d[c] = b.point[c] - center[c];
    const Lanes len = norms(d[0], d[1], d[2]);
    for (int c = 0; c < 3; ++c) {
      const Lanes unit = where<true>(norm, b.vanishing, scale * g[c], b.last[c]);
      const Lanes toward = where<true>(len, zero, (b.attract * d[c]) / len, b.last[c]);
      mix[c] = where<true>(k0, zero, k0 * unit, k0 * 0.0) + (1 - k0) * toward;
    }
    b.flat += where<true>(k0, zero, where<true>(norm, b.vanishing, zero, one), zero);
    const Lanes mix_len = norms(mix[0], mix[1], mix[2]);
    for (int c = 0; c < 3; ++c) b.k[i][c] = where<true>(mix_len, zero, mix[c] / mix_len, b.last[c]);
  }
}

// Each term as Particle::combine_position takes it, and the scalar tracer's step factor: a
// particle's bits are the same in a batch as alone.
void KinematicLanes::finish(double tolerance) {
  for (Block& b : blocks_) {
    Lanes e[3];
    for (int c = 0; c < 3; ++c) {
      e[c] = (b.h * error_weight(0)) * b.k[0][c];
      for (int i = 2; i < 7; ++i) e[c] += (b.h * error_weight(i)) * b.k[i][c];  // weight 1 is 0
    }
    b.error = norms(e[0], e[1], e[2]);
    b.factor = clamped_factors(b.error, b.last_error, tolerance);
    moved_and_direction(b.point, b.x, b.moved, b.direction);
  }
}

void DynamicLanes::reset(std::size_t n) {
  n_ = n;
  blocks_.resize((n + kLanes - 1) / kLanes);
  if (n % kLanes == 0) return;
  Block& b = blocks_.back();  // unused lanes: zeros, never garbage
  for (Lanes* a : {&b.h, &b.s, &b.vanishing, &b.flat, &b.error, &b.last_error}) a->setZero();
  for (int c = 0; c < 6; ++c) {
    b.y[c].setZero(), b.point[c].setZero(), b.end[c].setZero();
    for (int i = 0; i < 7; ++i) b.k[i][c].setZero();
  }
  for (int c = 0; c < 3; ++c) b.last[c].setZero();
}

// state_c = y_c + Σ_{j<i} (h a_ij) k_j,c, every j in order (as Particle::stage_point sums a
// dynamic state, zero entries too: they add ±0, which can turn −0 into +0).
template <int I>
void DynamicLanes::stage_points_at(const StagePoints& out) {
  for (std::size_t first = 0; first < n_; first += kLanes) {
    Block& b = blocks_[first / kLanes];
    for (int c = 0; c < 6; ++c) {
      Lanes x;
      x = b.y[c];
      for (int j = 0; j < I; ++j) x += (b.h * kA[I][j]) * b.k[j][c];
      b.point[c] = x;
    }
    Eigen::Map<Lanes>(out.x + first) = b.point[0], Eigen::Map<Lanes>(out.y + first) = b.point[1],
                                 Eigen::Map<Lanes>(out.z + first) = b.point[2];
  }
}

void DynamicLanes::stage_points(int i, const StagePoints& out) {
  with_stage(i, [&](auto stage) { stage_points_at<decltype(stage)::value>(out); });
}

// Particle::force's dynamic case: |∇F| as Vec3::norm() takes it, (x² + y²) + z².
void DynamicLanes::stage_forces(int i, const SampleArrays& samples, double viscosity) {
  for (std::size_t first = 0; first < n_; first += kLanes) {
    Block& b = blocks_[first / kLanes];
    const Lanes g[3] = {Eigen::Map<const Lanes>(samples.gx + first), Eigen::Map<const Lanes>(samples.gy + first),
                        Eigen::Map<const Lanes>(samples.gz + first)};
    const Lanes norm = norms(g[0], g[1], g[2]);
    for (int c = 0; c < 3; ++c) {
      const Lanes& v = b.point[3 + c];
      b.k[i][c] = where<true>(norm, b.vanishing, v, b.last[c]);
      b.k[i][3 + c] = where<true>(norm, b.vanishing, b.s * g[c] - viscosity * v, Lanes::Zero());
    }
    b.flat += where<true>(norm, b.vanishing, Lanes::Zero(), Lanes::Ones());
  }
}

// Particle::combine's dynamic case: y5 and y4 over all seven stages, and |y5 − y4| summed as
// Eigen reduces six doubles (pairs, as a tree): (d0² + (d2² + d4²)) + (d1² + (d3² + d5²)).
void DynamicLanes::finish(double tolerance, const StagePoints& ends) {
  for (std::size_t first = 0; first < n_; first += kLanes) {
    Block& b = blocks_[first / kLanes];
    Lanes d[6];
    for (int c = 0; c < 6; ++c) {
      Lanes y5, y4;
      y5 = b.y[c], y4 = b.y[c];
      for (int i = 0; i < 7; ++i) {
        y5 += (b.h * kB5[i]) * b.k[i][c];
        y4 += (b.h * kB4[i]) * b.k[i][c];
      }
      b.end[c] = y5;
      d[c] = y5 - y4;
    }
    b.error = sqrt_lanes((d[0] * d[0] + (d[2] * d[2] + d[4] * d[4])) + (d[1] * d[1] + (d[3] * d[3] + d[5] * d[5])));
    b.factor = clamped_factors(b.error, b.last_error, tolerance);
    Eigen::Map<Lanes>(ends.x + first) = b.end[0], Eigen::Map<Lanes>(ends.y + first) = b.end[1],
                                  Eigen::Map<Lanes>(ends.z + first) = b.end[2];
    moved_and_direction(b.end, b.y, b.moved, b.direction);
  }
}

}  // namespace blobtex::detail

#pragma GCC diagnostic pop

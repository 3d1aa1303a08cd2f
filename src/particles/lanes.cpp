// Dormand–Prince 5(4) stages of kinematic particles, four to a vector: the scalar form spent
// about a quarter of a batch's time on these sums and unit forces (perf, demo), one particle at
// a time, each a chain of dependent latencies.
#include "lanes.hpp"

#include "particle.hpp"

#include <algorithm>
#include <utility>

namespace blobtex::detail {

void KinematicLanes::reset(std::size_t n) {
  n_ = n;
  blocks_.resize((n + 3) / 4);
  if (n % 4 == 0) return;
  // Unused lanes of the last block: zeros (a step of length 0 from the origin), never garbage.
  Block& b = blocks_.back();
  for (A4* a : {&b.h, &b.s, &b.vanishing, &b.flat, &b.error}) a->setZero();
  for (int c = 0; c < 3; ++c) {
    b.x[c].setZero(), b.last[c].setZero(), b.point[c].setZero();
    for (int i = 0; i < 7; ++i) b.k[i][c].setZero();
  }
}

void KinematicLanes::load(std::size_t m, const LaneStart& p) {
  Block& b = blocks_[m / 4];
  const int l = static_cast<int>(m % 4);
  for (int c = 0; c < 3; ++c) {
    b.x[c][l] = p.x[c];
    b.k[0][c][l] = p.k0[c];
    b.last[c][l] = p.last_direction[c];
  }
  b.h[l] = p.h;
  b.s[l] = p.s;
  b.vanishing[l] = p.vanishing;
  b.flat[l] = 0;
}

namespace {

// x_c += h a_IJ k_J,c over J, unrolled: the stage matrix's entries fold into the code (its
// zeros drop out), and the three components' chains of multiply-adds run side by side in
// registers.
template <int I, class Block, int... J>
[[gnu::always_inline]] inline void add_stages(const Block& b, Eigen::Array4d& x, Eigen::Array4d& y, Eigen::Array4d& z,
                                              std::integer_sequence<int, J...>) {
  const auto add = [&]<int K>(std::integral_constant<int, K>) {
    if constexpr (kA[I][K] != 0) {
      const Eigen::Array4d ha = b.h * kA[I][K];
      x += ha * b.k[K][0], y += ha * b.k[K][1], z += ha * b.k[K][2];
    }
  };
  (add(std::integral_constant<int, J>{}), ...);
}

}  // namespace

template <int I>
void KinematicLanes::stage_points_at(const StagePoints& out) {
  for (std::size_t first = 0; first < n_; first += 4) {
    Block& b = blocks_[first / 4];
    A4 x, y, z;  // assigned, not copy-constructed: a plain copy went by 16-byte moves, then
    x = b.x[0], y = b.x[1], z = b.x[2];  // stalled 32-byte reads on store forwarding
    add_stages<I>(b, x, y, z, std::make_integer_sequence<int, I>{});
    b.point[0] = x, b.point[1] = y, b.point[2] = z;
    Eigen::Map<A4>(out.x + first) = x, Eigen::Map<A4>(out.y + first) = y, Eigen::Map<A4>(out.z + first) = z;
  }
}

void KinematicLanes::stage_points(int i, const StagePoints& out) {
  switch (i) {
    case 1: return stage_points_at<1>(out);
    case 2: return stage_points_at<2>(out);
    case 3: return stage_points_at<3>(out);
    case 4: return stage_points_at<4>(out);
    case 5: return stage_points_at<5>(out);
    case 6: return stage_points_at<6>(out);
  }
}

// The unit force s∇F/|∇F|, or the last direction of travel where ∇F vanishes (rare: fixed up
// lane by lane). Lanes past n hold whatever the arrays hold there; they are never read back.
void KinematicLanes::stage_forces(int i, const SampleArrays& samples) {
  for (std::size_t first = 0; first < n_; first += 4) {
    Block& b = blocks_[first / 4];
    const A4 g[3] = {Eigen::Map<const A4>(samples.gx + first), Eigen::Map<const A4>(samples.gy + first),
                     Eigen::Map<const A4>(samples.gz + first)};
    const A4 norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    const A4 scale = b.s / norm;
    for (int c = 0; c < 3; ++c) b.k[i][c] = scale * g[c];
    if ((norm > b.vanishing).all()) continue;  // the usual case: no lane is flat
    for (int l = 0; l < 4; ++l) {
      if (norm[l] > b.vanishing[l]) continue;
      for (int c = 0; c < 3; ++c) b.k[i][c][l] = b.last[c][l];
      b.flat[l] += 1;
    }
  }
}

// Each term as Particle::combine_position takes it, and the scalar tracer's step factor: a
// particle's bits are the same in a batch as alone.
void KinematicLanes::finish(double tolerance) {
  for (Block& b : blocks_) {
    A4 e[3];
    for (int c = 0; c < 3; ++c) {
      e[c] = (b.h * error_weight(0)) * b.k[0][c];
      for (int i = 2; i < 7; ++i) e[c] += (b.h * error_weight(i)) * b.k[i][c];  // weight 1 is 0
    }
    b.error = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    b.factor = step_factors(b.error, tolerance);
  }
}

LaneStep KinematicLanes::step(std::size_t m) const {
  const Block& b = blocks_[m / 4];
  const int l = static_cast<int>(m % 4);
  LaneStep s;
  s.end = Vec3(b.point[0][l], b.point[1][l], b.point[2][l]);
  s.error = b.error[l];
  s.factor = b.factor[l];
  s.flat_stages = static_cast<int>(b.flat[l]);
  return s;
}

Vec3 KinematicLanes::force(std::size_t m, int i) const {
  const Block& b = blocks_[m / 4];
  const int l = static_cast<int>(m % 4);
  return Vec3(b.k[i][0][l], b.k[i][1][l], b.k[i][2][l]);
}

}  // namespace blobtex::detail

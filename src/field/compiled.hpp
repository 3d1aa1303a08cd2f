// Private: the flattened form of a model that Field evaluates.
#pragma once

#include "blobtex/field.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <type_traits>
#include <vector>

namespace blobtex::detail {

enum class SkeletonKind { point, segment, polyline, ring };

// One piece of a segment or polyline skeleton (local frame): from a along ab, radius r + t dr.
struct SkeletonSegment {
  Vec3 a = Vec3::Zero(), ab = Vec3::Zero();
  double inv_len2 = 0;  // 1/|ab|² (0 for a degenerate piece)
  double r = 1, dr = 0;
};

// Part of a primitive's support in world space: the points within `radius` of the piece
// a + t ab, t in [0, 1] (a ball when ab = 0). A local distance is at least L's smallest
// singular value times the world one, so `radius` is the local reach over that value (padded
// for rounding). Segments and polylines have one a piece, rotated or sheared points a ball;
// diagonal points (which the index and lattice treat per axis) and rings have none.
struct WorldCapsule {
  Vec3 a, ab;
  double inv_len2;  // 1/|ab|² (0 for a ball)
  double radius;
};

// The x-range [x0, x1] where the line {(x, y, z)} comes within `radius` of k's piece; false where
// it never does. Padded outwards for rounding.
bool capsule_row(const WorldCapsule& k, double radius, double y, double z, double& x0, double& x1);
// The same for a whole world_support, each piece's radius grown by `grow`: the hull of the
// pieces' ranges (a bent polyline's row may cross two apart; the cells between count too).
inline bool support_row(const std::vector<WorldCapsule>& support, double grow, double y, double z, double& x0,
                        double& x1) {
  bool any = false;
  for (const WorldCapsule& k : support) {
    double a, b;
    if (!capsule_row(k, k.radius + grow, y, z, a, b)) continue;
    x0 = any ? std::min(x0, a) : a, x1 = any ? std::max(x1, b) : b;
    any = true;
  }
  return any;
}

// One primitive with its skeleton expressed in its local frame and world→local resolved. The
// members the inline kernels read come first, so that they share few cache lines.
struct CompiledPrimitive {
  SkeletonKind kind = SkeletonKind::point;
  Kernel kernel = Kernel::wyvill;
  // Every skeleton and kernel has an inline kernel in s = d²/R² (below), by skeleton form.
  enum class Form : unsigned char { point, segment, polyline, ring };
  Form form = Form::point;
  // A point with the wyvill kernel, the blobby hot path: k is a polynomial in s = |p − a|²/r².
  bool wyvill_point = false;
  // A segment, or a polyline of several, with the wyvill kernel: k is a polynomial in
  // s = d²/R(t)² of the nearest piece, no square root.
  bool wyvill_segment = false, wyvill_polyline = false;
  bool diagonal = false;         // L is diagonal: the local coordinates separate per axis
  bool unit_linear = false;      // L is exactly the identity: p = x + l (a translated primitive)
  double weight = 1;
  double r2 = 1, inv_r2 = 1, two_inv_r2 = 2;
  double minus_b = -3;           // −blobbiness, blinn's exponent factor
  Aabb world_bounds;
  Mat3 to_local_linear;          // p = L x + l
  Vec3 to_local_offset;
  // Skeleton (local frame). point: a; segment: a, b, r, rb; ring: a = centre, b = normal, major.
  Vec3 a = Vec3::Zero(), b = Vec3::Zero();
  double r = 1, rb = 1, major = 0;
  Vec3 ring_u = Vec3::Zero();    // ring: the unit vector ⊥ b towards the circle point taken on the axis
  std::vector<SkeletonSegment> segments;  // segment and polyline skeletons, piece by piece
  double s_reach = 1;            // k(s) = 0 for s ≥ s_reach (the kernel's reach, squared)
  double blobbiness = 3;
  double local_stretch = 1;      // ‖L‖₂ (padded up): how far a world step can move the local point
  // Where f can be non-zero, in world space, for the index and the lattice (world_support).
  std::vector<WorldCapsule> world_support;
  Affine to_world;               // M_i
  std::vector<Vec3> points;      // polyline
  std::vector<double> radii;
  const Node* node = nullptr;

  double value(const Vec3& x) const;
  FieldSample sample(const Vec3& x) const;
  // A polyline's nearest piece to x (the first of equally near ones), and F and ∇F of that one
  // piece alone: a particle holds its start's piece, as it holds an operator's choice.
  int nearest_piece_index(const Vec3& x) const;
  FieldSample sample_piece(const Vec3& x, int piece) const;
};

// The hot kernels. They repeat the exact arithmetic the plain evaluation has always had (the
// operation order of Eigen's 3×3 product and squaredNorm as compiled here, the division by r²,
// the polynomial as written), so that meshes stay bit for bit what they were; every fused
// multiply-add is explicit and the files that inline them compile with fp-contract=off, so
// the scalar, batch and lattice paths round alike.
[[gnu::always_inline]] inline double wyvill_of_s(double s) {
  return std::fma(s, std::fma(s, 17.0 / 9 - s * 4.0 / 9, -22.0 / 9), 1.0);
}
[[gnu::always_inline]] inline double wyvill_ds(double s) { return std::fma(s, std::fma(s, -12.0 / 9, 34.0 / 9), -22.0 / 9); }  // dk/ds

// exp(−b q²) is cut to 0 where it falls below this (DESIGN §2).
constexpr double kBlinnCutoff = 1e-6;

// e^x for x ≤ 0 (x < −700 is taken as −700), within 2 ulp of std::exp (tested), branch-free
// so that the blinn kernel's point loops vectorize, which libm's exp does not. x = k ln 2 + r
// with |r| ≤ ln 2 / 2; e^r by its Taylor polynomial to degree 13 (truncation < 1e-17); 2^k
// built in the exponent bits.
[[gnu::always_inline]] inline double exp_nonpositive(double x) {
  constexpr double kLn2 = 0x1.62e42fefa39efp-1, kLn2Low = 0x1.abc9e3b39803fp-56, kInvLn2 = 0x1.71547652b82fep0;
  constexpr double kShift = 0x1.8p52;  // adding it rounds to an integer, kept in the low mantissa bits
  x = x > -700 ? x : -700.0;
  const double shifted = std::fma(x, kInvLn2, kShift), k = shifted - kShift;
  const double r = std::fma(-k, kLn2Low, std::fma(-k, kLn2, x));
  // Estrin's scheme: pairs, then powers r², r⁴, r⁸ (a short dependency chain, so that the
  // vectorized loops around it keep both FMA pipes busy).
  const double r2 = r * r, r4 = r2 * r2, r8 = r4 * r4;
  const double a0 = std::fma(r, 1.0, 1.0), a1 = std::fma(r, 1.0 / 6, 0.5), a2 = std::fma(r, 1.0 / 120, 1.0 / 24);
  const double a3 = std::fma(r, 1.0 / 5040, 1.0 / 720), a4 = std::fma(r, 1.0 / 362880, 1.0 / 40320);
  const double a5 = std::fma(r, 1.0 / 39916800, 1.0 / 3628800), a6 = std::fma(r, 1.0 / 6227020800, 1.0 / 479001600);
  const double b0 = std::fma(a1, r2, a0), b1 = std::fma(a3, r2, a2), b2 = std::fma(a5, r2, a4);
  const double p = std::fma(std::fma(a6, r4, b2), r8, std::fma(b1, r4, b0));
  const auto bits = std::bit_cast<unsigned long long>(shifted) << 52;  // k in the exponent field
  return p * std::bit_cast<double>(bits + 0x3ff0000000000000ULL);
}

// Every kernel as a function of s = q² (no root for wyvill and blinn), weight not applied:
// k(s), and k with dk/ds, both exactly 0 where k is (beyond the reach, below blinn's cut-off).
// Selects rather than branches, so that point loops vectorize (the metaball's root and
// exp_nonpositive do too). For wyvill these are the value path's arithmetic.
struct KernelSample {
  double k, dk;
};
template <Kernel K>
[[gnu::always_inline]] inline double kernel_of_s(const CompiledPrimitive& c, double s) {
  if constexpr (K == Kernel::metaball) {
    const double t = 1 - std::sqrt(s);
    return s <= 1.0 / 9 ? 1 - 3 * s : (s < 1 ? 1.5 * t * t : 0.0);
  } else if constexpr (K == Kernel::blinn) {
    const double v = exp_nonpositive(c.minus_b * s);
    return v < kBlinnCutoff ? 0.0 : v;
  } else {
    return s < 1 ? wyvill_of_s(s) : 0.0;
  }
}
template <Kernel K>
[[gnu::always_inline]] inline KernelSample kernel_sample_of_s(const CompiledPrimitive& c, double s) {
  if constexpr (K == Kernel::metaball) {  // dk/ds = (dk/dq) / 2q; the outer piece has q ≥ 1/3
    const double q = std::sqrt(s), t = 1 - q;
    const bool inner = s <= 1.0 / 9, in = s < 1;
    return {inner ? 1 - 3 * s : (in ? 1.5 * t * t : 0.0), inner ? -3.0 : (in ? -1.5 * t / q : 0.0)};
  } else if constexpr (K == Kernel::blinn) {
    const double v = exp_nonpositive(c.minus_b * s);
    const bool cut = v < kBlinnCutoff;
    return {cut ? 0.0 : v, cut ? 0.0 : c.minus_b * v};
  } else {
    const bool in = s < 1;
    return {in ? wyvill_of_s(s) : 0.0, in ? wyvill_ds(s) : 0.0};
  }
}
// weight · k(s), in the arithmetic of each form's value path.
template <Kernel K>
[[gnu::always_inline]] inline double weighted_kernel(const CompiledPrimitive& c, double s) {
  if constexpr (K == Kernel::wyvill) {
    const double f = wyvill_of_s(s) * c.weight;  // computed either way: the select vectorizes
    return s < 1 ? f : 0.0;
  } else {
    return kernel_of_s<K>(c, s) * c.weight;
  }
}

// One local coordinate: row `row` of L times x, plus the offset (rows 0 and 1 went as a packet,
// row 2 alone in the old product). With L diagonal the off-diagonal terms add exact zeros, so
// the lattice path can evaluate a coordinate from its own axis alone.
[[gnu::always_inline]] inline double local_coordinate(const CompiledPrimitive& c, int row, double x, double y, double z) {
  const Mat3& L = c.to_local_linear;
  if (row == 2) return std::fma(L(2, 0), x, std::fma(L(2, 2), z, L(2, 1) * y)) + c.to_local_offset[2];
  return std::fma(L(row, 2), z, std::fma(L(row, 1), y, L(row, 0) * x)) + c.to_local_offset[row];
}

[[gnu::always_inline]] inline bool in_box(const Aabb& b, double x, double y, double z) {
  return (x >= b.min.x()) & (x <= b.max.x()) & (y >= b.min.y()) & (y <= b.max.y()) & (z >= b.min.z()) & (z <= b.max.z());
}

// s = |p − a|²/r² of a wyvill point, from the squares of the first two local offsets p − a and
// the third offset.
[[gnu::always_inline]] inline double wyvill_s(const CompiledPrimitive& c, double wx2_plus_wy2, double wz) {
  return std::fma(wz, wz, wx2_plus_wy2) / c.r2;
}

// f of a point (any kernel) at a world point in its box (branch-free: vectorizes).
template <Kernel K>
[[gnu::always_inline]] inline double point_value(const CompiledPrimitive& c, double x, double y, double z) {
  const double wx = local_coordinate(c, 0, x, y, z) - c.a.x();
  const double wy = local_coordinate(c, 1, x, y, z) - c.a.y();
  const double wz = local_coordinate(c, 2, x, y, z) - c.a.z();
  return weighted_kernel<K>(c, wyvill_s(c, wx * wx + wy * wy, wz));
}

// f and ∇f (world) of a wyvill point at a world point in its box: ∇_p f = w k'(s) 2(p − a)/r²,
// then Lᵀ to world. Gradients had no bits to keep (they were computed through q = d/r before),
// so this one multiplies by 1/r² and evaluates k by Horner: no division, no square root.
struct PointSample {
  double f, gx, gy, gz;
};
// f and Lᵀ l, the local gradient l taken to the world.
[[gnu::always_inline]] inline PointSample world_sample(const CompiledPrimitive& c, double f, double lx, double ly, double lz) {
  const Mat3& L = c.to_local_linear;
  return {f, std::fma(L(2, 0), lz, std::fma(L(1, 0), ly, L(0, 0) * lx)),
          std::fma(L(2, 1), lz, std::fma(L(1, 1), ly, L(0, 1) * lx)),
          std::fma(L(2, 2), lz, std::fma(L(1, 2), ly, L(0, 2) * lx))};
}
[[gnu::always_inline]] inline PointSample wyvill_point_sample(const CompiledPrimitive& c, double x, double y, double z) {
  const double wx = local_coordinate(c, 0, x, y, z) - c.a.x();
  const double wy = local_coordinate(c, 1, x, y, z) - c.a.y();
  const double wz = local_coordinate(c, 2, x, y, z) - c.a.z();
  const double s = std::fma(wz, wz, std::fma(wy, wy, wx * wx)) * c.inv_r2;
  const bool inside = s < 1;
  const double k = std::fma(s, std::fma(s, std::fma(s, -4.0 / 9, 17.0 / 9), -22.0 / 9), 1.0) * c.weight;
  const double dk = c.weight * wyvill_ds(s) * c.two_inv_r2;
  const double d = inside ? dk : 0.0;
  return world_sample(c, inside ? k : 0.0, d * wx, d * wy, d * wz);
}
// The other kernels the same way: ∇_p f = w k'(s) 2(p − a)/r².
template <Kernel K>
[[gnu::always_inline]] inline PointSample point_sample(const CompiledPrimitive& c, double x, double y, double z) {
  if constexpr (K == Kernel::wyvill) {
    return wyvill_point_sample(c, x, y, z);
  } else {
    const double wx = local_coordinate(c, 0, x, y, z) - c.a.x();
    const double wy = local_coordinate(c, 1, x, y, z) - c.a.y();
    const double wz = local_coordinate(c, 2, x, y, z) - c.a.z();
    const KernelSample k = kernel_sample_of_s<K>(c, std::fma(wz, wz, std::fma(wy, wy, wx * wx)) * c.inv_r2);
    const double d = c.weight * k.dk * c.two_inv_r2;
    return world_sample(c, k.k * c.weight, d * wx, d * wy, d * wz);
  }
}

// A wyvill segment at a world point in its box (branch-free: vectorizes). With p the local
// point, t = clamp((p − a)·ab/|ab|², 0, 1) its nearest skeleton parameter, w = p − (a + t ab),
// d² = |w|² and R = r + t (rb − r): s = d²/R², f = weight k(s). Since ∇d² = 2w and
// ∇R = (rb − r) ab/|ab|² where t is interior (0 where clamped),
// ∇f = weight k'(s) (2/R²) (w − (d²/R) ∇R), then Lᵀ to world. No square root, and no
// division by d: on the skeleton w = 0 and so is the gradient. A polyline takes the piece
// nearest to p (the first of equally near ones), as skeleton_q does.
struct SegmentPoint {
  double wx, wy, wz, d2, R, t_raw;
};
[[gnu::always_inline]] inline SegmentPoint nearest_on(const SkeletonSegment& g, double lx, double ly, double lz) {
  const double px = lx - g.a.x(), py = ly - g.a.y(), pz = lz - g.a.z();
  const double t_raw = std::fma(pz, g.ab.z(), std::fma(py, g.ab.y(), px * g.ab.x())) * g.inv_len2;
  const double t0 = t_raw > 0 ? t_raw : 0.0, t = t0 < 1 ? t0 : 1.0;
  const double wx = std::fma(-t, g.ab.x(), px), wy = std::fma(-t, g.ab.y(), py), wz = std::fma(-t, g.ab.z(), pz);
  return {wx, wy, wz, std::fma(wz, wz, std::fma(wy, wy, wx * wx)), std::fma(t, g.dr, g.r), t_raw};
}
// The nearest piece of c's skeleton to world point (x, y, z), and where on it.
[[gnu::always_inline]] inline SegmentPoint nearest_piece(const CompiledPrimitive& c, double x, double y, double z,
                                                          const SkeletonSegment*& piece) {
  const double lx = local_coordinate(c, 0, x, y, z), ly = local_coordinate(c, 1, x, y, z);
  const double lz = local_coordinate(c, 2, x, y, z);
  const SkeletonSegment* g = c.segments.data();
  piece = g;
  SegmentPoint best = nearest_on(g[0], lx, ly, lz);
  for (std::size_t k = 1; k < c.segments.size(); ++k) {
    const SegmentPoint q = nearest_on(g[k], lx, ly, lz);
    if (q.d2 < best.d2) best = q, piece = g + k;
  }
  return best;
}
template <Kernel K>
[[gnu::always_inline]] inline double piece_value(const CompiledPrimitive& c, const SegmentPoint& p) {
  return weighted_kernel<K>(c, p.d2 / (p.R * p.R));
}
template <Kernel K>
[[gnu::always_inline]] inline PointSample piece_sample(const CompiledPrimitive& c, const SegmentPoint& p,
                                                       const SkeletonSegment& g) {
  const double inv_R2 = 1 / (p.R * p.R);
  const double s = p.d2 * inv_R2;
  double k, d;
  if constexpr (K == Kernel::wyvill) {
    // Both computed either way, then selected: with c.weight read under the select, GCC 12 made
    // it a masked load it cannot vectorize, and the chunk loop of every wyvill segment and
    // polyline stayed scalar.
    const bool inside = s < 1;
    const double kv = wyvill_of_s(s) * c.weight, dv = c.weight * wyvill_ds(s) * (2 * inv_R2);
    k = inside ? kv : 0.0;
    d = inside ? dv : 0.0;
  } else {
    const KernelSample ks = kernel_sample_of_s<K>(c, s);
    k = ks.k * c.weight, d = c.weight * ks.dk * (2 * inv_R2);
  }
  const bool interior = (p.t_raw > 0) & (p.t_raw < 1);
  const double taper = interior ? p.d2 / p.R * g.dr * g.inv_len2 : 0.0;  // (d²/R) ∇R = taper ab
  return world_sample(c, k, d * std::fma(-taper, g.ab.x(), p.wx), d * std::fma(-taper, g.ab.y(), p.wy),
                      d * std::fma(-taper, g.ab.z(), p.wz));
}

// The inline kernels of each form and kernel, as static value(c, x, y, z) and sample(c, x, y, z)
// (the batch loops take them as a type, so that every call is direct).
template <Kernel K>
struct PointKernel {
  [[gnu::always_inline]] static double value(const CompiledPrimitive& c, double x, double y, double z) {
    return point_value<K>(c, x, y, z);
  }
  [[gnu::always_inline]] static PointSample sample(const CompiledPrimitive& c, double x, double y, double z) {
    return point_sample<K>(c, x, y, z);
  }
};
// One segment: the loop over pieces is gone, so that the batches' point loop vectorizes.
template <Kernel K>
struct SegmentKernel {
  [[gnu::always_inline]] static SegmentPoint nearest(const CompiledPrimitive& c, double x, double y, double z) {
    return nearest_on(c.segments.front(), local_coordinate(c, 0, x, y, z), local_coordinate(c, 1, x, y, z),
                      local_coordinate(c, 2, x, y, z));
  }
  [[gnu::always_inline]] static double value(const CompiledPrimitive& c, double x, double y, double z) {
    return piece_value<K>(c, nearest(c, x, y, z));
  }
  [[gnu::always_inline]] static PointSample sample(const CompiledPrimitive& c, double x, double y, double z) {
    return piece_sample<K>(c, nearest(c, x, y, z), c.segments.front());
  }
};
template <Kernel K>
struct PolylineKernel {
  [[gnu::always_inline]] static double value(const CompiledPrimitive& c, double x, double y, double z) {
    const SkeletonSegment* piece;
    return piece_value<K>(c, nearest_piece(c, x, y, z, piece));
  }
  [[gnu::always_inline]] static PointSample sample(const CompiledPrimitive& c, double x, double y, double z) {
    const SkeletonSegment* piece;
    const SegmentPoint p = nearest_piece(c, x, y, z, piece);
    return piece_sample<K>(c, p, *piece);
  }
};

// A ring (centre a, unit normal b, circle radius major) at world point (x, y, z): v = p − its
// nearest circle point, from h = (p − a)·b and the radial part ρ of p − a, so that
// |v|² = (ρ − major)² + h² and ∇|v|² = 2v. On the axis every circle point is nearest; the one
// along ring_u is taken, as the plain path does.
template <Kernel K>
struct RingKernel {
  struct Offset {
    double vx, vy, vz, s;
  };
  [[gnu::always_inline]] static Offset offset(const CompiledPrimitive& c, double x, double y, double z) {
    const double wx = local_coordinate(c, 0, x, y, z) - c.a.x(), wy = local_coordinate(c, 1, x, y, z) - c.a.y();
    const double wz = local_coordinate(c, 2, x, y, z) - c.a.z();
    const double h = std::fma(wz, c.b.z(), std::fma(wy, c.b.y(), wx * c.b.x()));
    const double rx = std::fma(-h, c.b.x(), wx), ry = std::fma(-h, c.b.y(), wy), rz = std::fma(-h, c.b.z(), wz);
    const double rho = std::sqrt(std::fma(rz, rz, std::fma(ry, ry, rx * rx)));
    const bool off_axis = rho > 0;
    const double scale = 1 - c.major / rho;  // not used on the axis
    // The axis case computed either way, then selected: read under the select, its parameters
    // became masked loads that GCC 12 cannot vectorize, and the ring's chunk loop stayed scalar.
    const double ax = -c.major * c.ring_u.x(), ay = -c.major * c.ring_u.y(), az = -c.major * c.ring_u.z();
    const double vx = std::fma(h, c.b.x(), off_axis ? rx * scale : ax);
    const double vy = std::fma(h, c.b.y(), off_axis ? ry * scale : ay);
    const double vz = std::fma(h, c.b.z(), off_axis ? rz * scale : az);
    return {vx, vy, vz, std::fma(vz, vz, std::fma(vy, vy, vx * vx)) * c.inv_r2};
  }
  [[gnu::always_inline]] static double value(const CompiledPrimitive& c, double x, double y, double z) {
    return weighted_kernel<K>(c, offset(c, x, y, z).s);
  }
  [[gnu::always_inline]] static PointSample sample(const CompiledPrimitive& c, double x, double y, double z) {
    const Offset o = offset(c, x, y, z);
    const KernelSample k = kernel_sample_of_s<K>(c, o.s);
    const double d = c.weight * k.dk * c.two_inv_r2;
    return world_sample(c, k.k * c.weight, d * o.vx, d * o.vy, d * o.vz);
  }
};

// f(std::integral_constant<Kernel, K>) for c's kernel K.
template <class F>
[[gnu::always_inline]] inline decltype(auto) with_kernel(const CompiledPrimitive& c, F&& f) {
  switch (c.kernel) {
    case Kernel::metaball: return f(std::integral_constant<Kernel, Kernel::metaball>{});
    case Kernel::blinn: return f(std::integral_constant<Kernel, Kernel::blinn>{});
    default: return f(std::integral_constant<Kernel, Kernel::wyvill>{});
  }
}
// f(kernels) with the inline kernels of c's form for kernel K:
// PointKernel<K>, SegmentKernel<K>, PolylineKernel<K> or RingKernel<K>.
template <Kernel K, class F>
[[gnu::always_inline]] inline decltype(auto) with_form_kernels(const CompiledPrimitive& c, F&& f) {
  if (c.form == CompiledPrimitive::Form::point) return f(PointKernel<K>{});
  if (c.form == CompiledPrimitive::Form::segment) return f(SegmentKernel<K>{});
  if (c.form == CompiledPrimitive::Form::ring) return f(RingKernel<K>{});
  return f(PolylineKernel<K>{});
}
// The same for c's own kernel.
template <class F>
[[gnu::always_inline]] inline decltype(auto) with_inline_kernels(const CompiledPrimitive& c, F&& f) {
  return with_kernel(c, [&](auto kernel) -> decltype(auto) { return with_form_kernels<decltype(kernel)::value>(c, f); });
}
// The same as out-of-line functions compiled with fp-contract=off (window.cpp), for the scalar path.
double inline_value_at(const CompiledPrimitive& c, const Vec3& x);
FieldSample inline_sample_at(const CompiledPrimitive& c, const Vec3& x);

// One step x ← x − (F−c)∇F/|∇F|² of project_to_surface; false where it stops (flat, on S, or
// with tolerance > 0 a step shorter than that, not taken). Explicit fma, so that the batch
// projection (FieldWindow) takes the same steps.
inline bool newton_step(const FieldSample& s, double iso, Vec3& p, double tolerance = 0) {
  const Vec3& g = s.gradient;
  const double g2 = std::fma(g.z(), g.z(), std::fma(g.y(), g.y(), g.x() * g.x()));
  if (!(g2 > 1e-300)) return false;
  const double delta = s.value - iso;
  if (delta == 0) return false;
  const double f = delta / g2;
  if (tolerance > 0 && f * f * g2 <= tolerance * tolerance) return false;
  p = Vec3(std::fma(-f, g.x(), p.x()), std::fma(-f, g.y(), p.y()), std::fma(-f, g.z(), p.z()));
  return true;
}

// Bounds of one primitive's f over a world box (padded for rounding).
ValueRange primitive_range(const CompiledPrimitive& c, const Aabb& box);

// Local offsets from the centre along axis k (L diagonal) of the world slab [w_lo, w_hi]: the
// nearest (gap, 0 inside) and the farthest (reach).
struct AxisSpan {
  double gap, reach;
};
[[gnu::always_inline]] inline AxisSpan local_axis_span(const CompiledPrimitive& c, int k, double w_lo, double w_hi) {
  double lo = c.to_local_linear(k, k) * w_lo + c.to_local_offset[k] - c.a[k];
  double hi = c.to_local_linear(k, k) * w_hi + c.to_local_offset[k] - c.a[k];
  if (lo > hi) std::swap(lo, hi);
  return {lo > 0 ? lo : (hi < 0 ? -hi : 0.0), std::max(-lo, hi)};
}
// Bounds of a point's f where s = |p − a|²/r² lies in [s_near, s_far]: every kernel is
// non-increasing in s. With `whole` false the box reaches outside c's, where f = 0. Padded for
// rounding, and for blinn by its cut-off too (rounding may put a point on either side of it).
template <Kernel K>
[[gnu::always_inline]] inline ValueRange point_range(const CompiledPrimitive& c, double s_near, double s_far, bool whole) {
  double lo, hi;
  if constexpr (K == Kernel::wyvill) {  // the sample path's Horner form
    const auto k_of = [](double s) { return s < 1 ? std::fma(s, std::fma(s, std::fma(s, -4.0 / 9, 17.0 / 9), -22.0 / 9), 1.0) : 0.0; };
    lo = c.weight * k_of(s_far), hi = c.weight * k_of(s_near);
  } else {
    lo = c.weight * kernel_of_s<K>(c, s_far), hi = c.weight * kernel_of_s<K>(c, s_near);
    if constexpr (K == Kernel::blinn) lo -= kBlinnCutoff * std::abs(c.weight), hi += kBlinnCutoff * std::abs(c.weight);
  }
  if (lo > hi) std::swap(lo, hi);
  if (!whole) lo = std::min(lo, 0.0), hi = std::max(hi, 0.0);
  return {lo - 1e-9 * (1 + std::abs(lo)), hi + 1e-9 * (1 + std::abs(hi))};
}
// The same for a point with L diagonal over a world box, inline (the polygonizer bounds many
// small boxes): its local box is axis-aligned, so s ranges exactly over [near², far²]/r² of its
// distances to the centre.
[[gnu::always_inline]] inline ValueRange diagonal_point_range(const CompiledPrimitive& c, const Aabb& box) {
  double near2 = 0, far2 = 0;
  bool whole = true;
  for (int k = 0; k < 3; ++k) {
    const double w_lo = std::max(box.min[k], c.world_bounds.min[k]), w_hi = std::min(box.max[k], c.world_bounds.max[k]);
    if (!(w_lo <= w_hi)) return {0, 0};  // outside its box f = 0
    whole = whole && box.min[k] >= c.world_bounds.min[k] && box.max[k] <= c.world_bounds.max[k];
    const AxisSpan a = local_axis_span(c, k, w_lo, w_hi);
    near2 += a.gap * a.gap, far2 += a.reach * a.reach;
  }
  return with_kernel(c, [&](auto kernel) { return point_range<decltype(kernel)::value>(c, near2 * c.inv_r2, far2 * c.inv_r2, whole); });
}
// A point with L diagonal: its f is 0 outside an axis-aligned ellipsoid, which the fast bounds
// and the grid use.
[[gnu::always_inline]] inline bool diagonal_point(const CompiledPrimitive& c) {
  return c.form == CompiledPrimitive::Form::point && c.diagonal;
}
inline ValueRange fast_range(const CompiledPrimitive& c, const Aabb& box) {
  return diagonal_point(c) ? diagonal_point_range(c, box) : primitive_range(c, box);
}

// An operator node of the flattened tree; children are indices into the node array.
struct CompiledNode {
  NodeKind kind = NodeKind::primitive;
  int primitive = -1;            // for primitives
  std::vector<int> children;
  double n = 2;                  // ricci exponent
};

// (Σ vₖⁿ)^(1/n) and its gradient, accumulated relative to the largest vₖ so far (m): the sum
// s = Σ (vₖ/m)ⁿ stays in [1, count], so neither a large n (vⁿ overflowing for v > 1) nor a small one
// (vⁿ⁻¹ overflowing for v < 1) gives inf/NaN: F = m·s^(1/n), ∇F = s^(1/n − 1)·Σ (vₖ/m)ⁿ⁻¹ ∇vₖ.
struct RicciSum {
  double n = 2, m = 0, s = 0;
  Vec3 w = Vec3::Zero();
  void add(double v) {
    if (!(v > 0)) return;
    if (v > m) {
      s = (m > 0 ? s * std::pow(m / v, n) : 0) + 1;
      m = v;
    } else {
      s += std::pow(v / m, n);
    }
  }
  void add(double v, const Vec3& g) {
    if (!(v > 0)) return;
    if (v > m) {
      const double r = m > 0 ? m / v : 0;
      s = (m > 0 ? s * std::pow(r, n) : 0) + 1;
      w = (m > 0 ? Vec3(w * std::pow(r, n - 1)) : Vec3::Zero()) + g;
      m = v;
    } else {
      s += std::pow(v / m, n);
      w += std::pow(v / m, n - 1) * g;
    }
  }
  double value() const { return m > 0 ? m * std::pow(s, 1 / n) : 0; }
  Vec3 gradient() const { return m > 0 ? Vec3(std::pow(s, 1 / n - 1) * w) : Vec3::Zero(); }
};

// Builds the primitive from a node and its accumulated local→world transform, its weight at `time`.
CompiledPrimitive compile_primitive(const Node& node, const Affine& to_world, double time);

}  // namespace blobtex::detail

// Private: the flattened form of a model that Field evaluates.
#pragma once

#include "blobtex/field.hpp"

#include <cmath>
#include <vector>

namespace blobtex::detail {

enum class SkeletonKind { point, segment, polyline, ring };

// One piece of a segment or polyline skeleton (local frame): from a along ab, radius r + t dr.
struct SkeletonSegment {
  Vec3 a = Vec3::Zero(), ab = Vec3::Zero();
  double inv_len2 = 0;  // 1/|ab|² (0 for a degenerate piece)
  double r = 1, dr = 0;
};

// One primitive with its skeleton expressed in its local frame and world→local resolved.
struct CompiledPrimitive {
  SkeletonKind kind = SkeletonKind::point;
  Kernel kernel = Kernel::wyvill;
  double blobbiness = 3, weight = 1;
  Mat3 to_local_linear;          // p = L x + l
  Vec3 to_local_offset;
  Mat3 to_local_linear_t;        // Lᵀ, for gradients
  Affine to_world;               // M_i
  Aabb world_bounds;
  // Skeleton (local frame). point: a; segment: a, b, r, rb; ring: a = centre, b = normal, major.
  Vec3 a = Vec3::Zero(), b = Vec3::Zero();
  double r = 1, rb = 1, major = 0;
  std::vector<Vec3> points;      // polyline
  std::vector<double> radii;
  const Node* node = nullptr;
  // A point with the wyvill kernel, the blobby hot path: k is a polynomial in s = |p − a|²/r².
  bool wyvill_point = false;
  // A segment, or a polyline of several, with the wyvill kernel: k is a polynomial in
  // s = d²/R(t)² of the nearest piece, no square root.
  bool wyvill_segment = false, wyvill_polyline = false;
  std::vector<SkeletonSegment> segments;  // segment and polyline skeletons, piece by piece
  bool diagonal = false;         // L is diagonal: the local coordinates separate per axis
  double r2 = 1, inv_r2 = 1, two_inv_r2 = 2;

  double value(const Vec3& x) const;
  FieldSample sample(const Vec3& x) const;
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

// f of a wyvill point at a world point in its box (branch-free: vectorizes).
[[gnu::always_inline]] inline double wyvill_point_value(const CompiledPrimitive& c, double x, double y, double z) {
  const double wx = local_coordinate(c, 0, x, y, z) - c.a.x();
  const double wy = local_coordinate(c, 1, x, y, z) - c.a.y();
  const double wz = local_coordinate(c, 2, x, y, z) - c.a.z();
  const double s = wyvill_s(c, wx * wx + wy * wy, wz);
  const double f = wyvill_of_s(s) * c.weight;  // computed either way: the select vectorizes
  return s < 1 ? f : 0.0;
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
// The same as out-of-line functions compiled with fp-contract=off (window.cpp), for the scalar path.
double wyvill_point_value_at(const CompiledPrimitive& c, const Vec3& x);
FieldSample wyvill_point_sample_at(const CompiledPrimitive& c, const Vec3& x);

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
[[gnu::always_inline]] inline double wyvill_piece_value(const CompiledPrimitive& c, const SegmentPoint& p) {
  const double s = p.d2 / (p.R * p.R);
  const double f = wyvill_of_s(s) * c.weight;
  return s < 1 ? f : 0.0;
}
[[gnu::always_inline]] inline PointSample wyvill_piece_sample(const CompiledPrimitive& c, const SegmentPoint& p,
                                                              const SkeletonSegment& g) {
  const double inv_R2 = 1 / (p.R * p.R);
  const double s = p.d2 * inv_R2;
  const bool inside = s < 1;
  const double k = wyvill_of_s(s) * c.weight;
  const double d = inside ? c.weight * wyvill_ds(s) * (2 * inv_R2) : 0.0;
  const bool interior = (p.t_raw > 0) & (p.t_raw < 1);
  const double taper = interior ? p.d2 / p.R * g.dr * g.inv_len2 : 0.0;  // (d²/R) ∇R = taper ab
  return world_sample(c, inside ? k : 0.0, d * std::fma(-taper, g.ab.x(), p.wx), d * std::fma(-taper, g.ab.y(), p.wy),
                      d * std::fma(-taper, g.ab.z(), p.wz));
}
// One segment: the loop over pieces is gone, so that the batches' point loop vectorizes.
[[gnu::always_inline]] inline double wyvill_segment_value(const CompiledPrimitive& c, double x, double y, double z) {
  const SkeletonSegment& g = c.segments.front();
  return wyvill_piece_value(c, nearest_on(g, local_coordinate(c, 0, x, y, z), local_coordinate(c, 1, x, y, z),
                                          local_coordinate(c, 2, x, y, z)));
}
[[gnu::always_inline]] inline PointSample wyvill_segment_sample(const CompiledPrimitive& c, double x, double y, double z) {
  const SkeletonSegment& g = c.segments.front();
  return wyvill_piece_sample(
      c, nearest_on(g, local_coordinate(c, 0, x, y, z), local_coordinate(c, 1, x, y, z), local_coordinate(c, 2, x, y, z)), g);
}
[[gnu::always_inline]] inline double wyvill_polyline_value(const CompiledPrimitive& c, double x, double y, double z) {
  const SkeletonSegment* piece;
  return wyvill_piece_value(c, nearest_piece(c, x, y, z, piece));
}
[[gnu::always_inline]] inline PointSample wyvill_polyline_sample(const CompiledPrimitive& c, double x, double y, double z) {
  const SkeletonSegment* piece;
  const SegmentPoint p = nearest_piece(c, x, y, z, piece);
  return wyvill_piece_sample(c, p, *piece);
}
// Either form, out of line (window.cpp), for the scalar path.
double wyvill_segments_value_at(const CompiledPrimitive& c, const Vec3& x);
FieldSample wyvill_segments_sample_at(const CompiledPrimitive& c, const Vec3& x);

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

// The same for a wyvill point with L diagonal, inline (the polygonizer bounds many small boxes):
// the local box is axis-aligned, so s ranges exactly over [near², far²]/r² of its distances
// to the centre, and k is decreasing in s.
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
[[gnu::always_inline]] inline ValueRange wyvill_diagonal_range(const CompiledPrimitive& c, const Aabb& box) {
  double near2 = 0, far2 = 0;
  bool whole = true;
  for (int k = 0; k < 3; ++k) {
    const double w_lo = std::max(box.min[k], c.world_bounds.min[k]), w_hi = std::min(box.max[k], c.world_bounds.max[k]);
    if (!(w_lo <= w_hi)) return {0, 0};  // outside its box f = 0
    whole = whole && box.min[k] >= c.world_bounds.min[k] && box.max[k] <= c.world_bounds.max[k];
    const AxisSpan a = local_axis_span(c, k, w_lo, w_hi);
    near2 += a.gap * a.gap, far2 += a.reach * a.reach;
  }
  const auto k_of = [](double s) { return s < 1 ? std::fma(s, std::fma(s, std::fma(s, -4.0 / 9, 17.0 / 9), -22.0 / 9), 1.0) : 0.0; };
  double lo = c.weight * k_of(far2 * c.inv_r2), hi = c.weight * k_of(near2 * c.inv_r2);
  if (lo > hi) std::swap(lo, hi);
  if (!whole) lo = std::min(lo, 0.0), hi = std::max(hi, 0.0);
  return {lo - 1e-9 * (1 + std::abs(lo)), hi + 1e-9 * (1 + std::abs(hi))};
}
inline ValueRange fast_range(const CompiledPrimitive& c, const Aabb& box) {
  return c.wyvill_point && c.diagonal ? wyvill_diagonal_range(c, box) : primitive_range(c, box);
}

// An operator node of the flattened tree; children are indices into the node array.
struct CompiledNode {
  NodeKind kind = NodeKind::primitive;
  int primitive = -1;            // for primitives
  std::vector<int> children;
  double n = 2;                  // ricci exponent
};

// Builds the primitive from a node and its accumulated local→world transform.
CompiledPrimitive compile_primitive(const Node& node, const Affine& to_world);

}  // namespace blobtex::detail

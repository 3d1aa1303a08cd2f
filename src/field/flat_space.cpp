// Flat space: how far a line runs before it enters any primitive's support (Field::flat_until),
// which lets particles stride through space where the field is exactly zero. Supports are solved
// for exactly where their shape is simple (a point's ball, a segment's or a polyline's capsules,
// a ring's torus), else taken as the primitive's box. fp-contract=off, as in field.cpp, where
// this code was written: the same roundings, so the same strides.
#pragma GCC optimize("fp-contract=off")

#include "field_impl.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace blobtex {

using detail::CompiledNode;
using detail::CompiledPrimitive;

namespace {

constexpr double kNone = 2;  // "the segment does not enter": any value past its end, t = 1

// Where the segment a + t(b − a), t in [0, 1], first enters the closed box, or kNone.
double box_entry(const Aabb& box, const Vec3& a, const Vec3& b) {
  double lo = 0, hi = 1;
  return box.clip(a, b - a, lo, hi) ? lo : kNone;
}

// Squared distance from p to the segment [s0, s1] (a point if s0 = s1).
double point_segment_distance2(const Vec3& p, const Vec3& s0, const Vec3& s1) {
  const Vec3 axis = s1 - s0, w = p - s0;
  const double len2 = axis.squaredNorm();
  const double t = len2 > 0 ? std::clamp(w.dot(axis) / len2, 0.0, 1.0) : 0.0;
  return (w - t * axis).squaredNorm();
}

// Where the line p(t) = pa + t d, t in [0, 1], first comes within distance √r2 of the point s,
// or kNone.
double ball_entry(const Vec3& pa, const Vec3& d, const Vec3& s, double r2) {
  const Vec3 w = pa - s;
  const double C = w.squaredNorm() - r2;
  if (C <= 0) return 0;
  const double A = d.squaredNorm(), B = w.dot(d), disc = B * B - A * C;
  if (!(A > 0) || disc < 0 || B >= 0) return kNone;  // B ≥ 0: moving away from the centre
  const double t = (-B - std::sqrt(disc)) / A;
  return t <= 1 ? t : kNone;
}

// The same for the capsule of radius √r2 around the segment [s0, s1]: the first of its end
// balls' entries and its side's (the infinite cylinder's, where it lies between the ends).
// A line that enters the cylinder beyond an end meets the capsule first in that end's ball.
double capsule_entry(const Vec3& pa, const Vec3& pb, const Vec3& s0, const Vec3& s1, double r2) {
  if (point_segment_distance2(pa, s0, s1) <= r2) return 0;
  const Vec3 d = pb - pa, axis = s1 - s0, w = pa - s0;
  double best = std::min(ball_entry(pa, d, s0, r2), ball_entry(pa, d, s1, r2));
  const double L2 = axis.squaredNorm();
  if (!(L2 > 0)) return best;
  // |w + t d|² L2 − ((w + t d)·axis)² = r2 L2, the squared distance from the axis times L2.
  const double da = d.dot(axis), wa = w.dot(axis);
  const double A = d.squaredNorm() * L2 - da * da, B = w.dot(d) * L2 - wa * da, C = w.squaredNorm() * L2 - wa * wa - r2 * L2;
  const double disc = B * B - A * C;
  if (!(A > 0) || disc < 0) return best;
  const double t = (-B - std::sqrt(disc)) / A, along = wa + t * da;  // along: the axial coordinate × L2
  if (t >= 0 && t <= 1 && along >= 0 && along <= L2) best = std::min(best, t);
  return best;
}

// The first t in [0, 1] where the quartic with Bernstein coefficients b (on [lo, hi]) may be
// ≤ 0, or kNone: de Casteljau halving, a half dropped where all its coefficients are positive
// (the polynomial is then too), down to halves 1e-13 wide. The answer never lies past the
// first root: it is where the search could no longer rule one out.
double first_nonpositive(const double (&b)[5], double lo, double hi, int depth = 0) {
  if (std::min({b[0], b[1], b[2], b[3], b[4]}) > 0) return kNone;
  if (b[0] <= 0 || depth >= 44 || hi - lo < 1e-13) return lo;
  double left[5], right[5], w[5] = {b[0], b[1], b[2], b[3], b[4]};
  for (int k = 0; k < 5; ++k) {  // row k of the triangle: its first entry goes left, its last right
    left[k] = w[0];
    right[4 - k] = w[4 - k];
    for (int j = 0; j < 4 - k; ++j) w[j] = 0.5 * (w[j] + w[j + 1]);
  }
  const double mid = 0.5 * (lo + hi), first = first_nonpositive(left, lo, mid, depth + 1);
  return first != kNone ? first : first_nonpositive(right, mid, hi, depth + 1);
}

// Where the segment pa + t(pb − pa) first comes within ρ of the circle of radius R about
// `centre` in the plane normal to `normal` (unit), or kNone; ρ < R. With q the point relative
// to the centre and z its height, that is (|q|² + R² − ρ²)² ≤ 4R²(|q|² − z²): a quartic in t.
double torus_entry(const Vec3& pa, const Vec3& pb, const Vec3& centre, const Vec3& normal, double R, double rho2) {
  const Vec3 q0 = pa - centre, d = pb - pa;
  const double A = d.squaredNorm(), B = 2 * q0.dot(d), C = q0.squaredNorm();
  const double z0 = q0.dot(normal), dz = d.dot(normal);
  // u = A t² + B t + U0 and s² = S2 t² + S1 t + S0 (the squared distance from the axis).
  const double U0 = C + R * R - rho2, S2 = A - dz * dz, S1 = B - 2 * z0 * dz, S0 = C - z0 * z0, k = 4 * R * R;
  const double p[5] = {U0 * U0 - k * S0, 2 * B * U0 - k * S1, B * B + 2 * A * U0 - k * S2, 2 * A * B, A * A};  // f = Σ p_i tⁱ
  // Power basis to Bernstein's on [0, 1]: b_j = Σ_{i ≤ j} C(j, i) / C(4, i) p_i.
  const double b[5] = {p[0], p[0] + p[1] / 4, p[0] + p[1] / 2 + p[2] / 6, p[0] + 3 * p[1] / 4 + p[2] / 2 + p[3] / 4,
                       p[0] + p[1] + p[2] + p[3] + p[4]};
  return first_nonpositive(b, 0, 1);
}

// Where the segment first enters primitive c's support, or kNone. The support lies in c's box;
// a point's is also a ball (radius r × kernel reach, local coordinates), a segment's a capsule
// (radius the larger of its radii × reach), a polyline's the union of its pieces' capsules and
// a ring's a torus (tube radius r × reach): their entries are solved for. They are grown by a
// relative 1e-9, so that rounding cannot let a segment slip past them.
// With piece ≥ 0, a polyline's support is that piece's capsule alone (a held piece).
double support_entry(const CompiledPrimitive& c, const Vec3& a, const Vec3& b, int piece = -1) {
  const double in_box = box_entry(c.world_bounds, a, b);
  if (in_box == kNone) return in_box;
  const bool point = c.kind == detail::SkeletonKind::point, ring = c.kind == detail::SkeletonKind::ring;
  if (!point && !ring && c.segments.empty()) return in_box;
  const Vec3 pa = c.to_local_linear * a + c.to_local_offset, pb = c.to_local_linear * b + c.to_local_offset;
  const double reach = kernel_reach(c.kernel, c.blobbiness);
  const auto grown2 = [&](double r) { return r * reach * r * reach * (1 + 1e-9); };
  double entry = kNone;
  if (ring) {
    const double rho2 = grown2(c.r);
    if (!(rho2 < c.major * c.major)) return in_box;  // a tube wider than the circle: no hole, its box
    entry = torus_entry(pa, pb, c.a, c.b, c.major, rho2);
  } else if (point) {
    entry = ball_entry(pa, pb - pa, c.a, grown2(c.r));
    if (entry == 0) return 0;
  } else {
    const std::size_t first = piece >= 0 ? static_cast<std::size_t>(piece) : 0;
    const std::size_t end = piece >= 0 ? first + 1 : c.segments.size();
    for (std::size_t k = first; k < end; ++k) {
      const detail::SkeletonSegment& g = c.segments[k];
      entry = std::min(entry, capsule_entry(pa, pb, g.a, g.a + g.ab, grown2(std::max(g.r, g.r + g.dr))));
    }
  }
  return entry == kNone ? kNone : std::max(entry, in_box);
}

// The first entry below `index`, if before `best`; nodes' reach boxes prune the descent.
double entry_below(const Field::Impl& f, int index, const Vec3& a, const Vec3& b, double best) {
  if (box_entry(f.reach[index], a, b) >= best) return best;
  const CompiledNode& n = f.nodes[index];
  if (n.kind == NodeKind::primitive) return std::min(best, support_entry(f.prims[n.primitive], a, b));
  for (int c : n.children) best = entry_below(f, c, a, b, best);
  return best;
}

}  // namespace

double Field::flat_until(const Vec3& a, const Vec3& b, int primitive) const { return flat_until(a, b, primitive, {}); }

double Field::flat_until(const Vec3& a, const Vec3& b, int primitive, std::span<const int> choices) const {
  const Impl& f = *impl_;
  // The piece primitive i holds, or −1 (all of its pieces): only polylines of a flat blend hold one.
  const bool held = !choices.empty() && (primitive >= 0 || f.flat_blend);
  const auto piece = [&](int i) {
    if (!held || f.prims[i].form != CompiledPrimitive::Form::polyline) return -1;
    return primitive >= 0 ? choices[0] : choices[static_cast<std::size_t>(f.prim_node[i])];
  };
  double best = kNone;
  if (primitive >= 0) {
    best = support_entry(f.prims[primitive], a, b, piece(primitive));
  } else if (!f.flat_blend || !f.grid.built()) {
    best = held ? kNone : entry_below(f, f.root, a, b, kNone);
    if (held)  // a flat blend without its grid: its few primitives one by one
      for (int i = 0; i < static_cast<int>(f.prims.size()); ++i) best = std::min(best, support_entry(f.prims[i], a, b, piece(i)));
  } else {
    // Through the grid, a long segment goes in pieces about a cell long, in order, until one
    // holds an entry: one gather over its whole box would list the primitives of every cell
    // in that box. An entry lies in the piece it happens in, so the first found is the least.
    // support_entry is the whole segment's, so each primitive is tested once, in the first
    // piece whose cells list it (a blob spans several cells: pieces share most primitives).
    // Those tested early but entered only later have entries past the piece where the walk
    // stops, so the least entry and the stopping piece are the same as with one test per
    // piece and primitive.
    double lo = 0, hi = 1;
    if (!f.grid.box.clip(a, b - a, lo, hi)) return 1.0;  // no primitive outside the grid's box
    const Vec3 d = b - a;
    const double cells = (d.cwiseAbs().cwiseProduct(f.grid.inv_cell)).maxCoeff() * (hi - lo);
    const int pieces = std::clamp(static_cast<int>(std::ceil(cells)), 1, 1 << 16);
    const auto at = [&](double t) { return t == 0 ? a : t == 1 ? b : Vec3(a + t * d); };
    thread_local std::vector<unsigned> tested;  // per primitive: the call that tested it
    thread_local unsigned call = 0;
    if (tested.size() != f.prims.size() || ++call == 0) tested.assign(f.prims.size(), 0), call = 1;
    for (int j = 0; j < pieces; ++j) {
      const double t0 = lo + (hi - lo) * j / pieces, t1 = j + 1 == pieces ? hi : lo + (hi - lo) * (j + 1) / pieces;
      Aabb box;
      box.extend(at(t0)), box.extend(at(t1));
      f.for_cell_items(box, [&](int i) {
        if (tested[i] == call) return;
        tested[i] = call;
        best = std::min(best, support_entry(f.prims[i], a, b, piece(i)));
      });
      if (best <= t1) break;
    }
  }
  return std::min(best, 1.0);
}

}  // namespace blobtex

// The composite field: operators over the compiled primitives, contributions, scalar evaluation
// (the spatial index is grid.cpp, flat space flat_space.cpp).
// fp-contract=off as in window.cpp, so that both compile the tree's operators alike.
#pragma GCC optimize("fp-contract=off")

#include "field_impl.hpp"
#include "common/hash.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

namespace blobtex {

using detail::CompiledNode;
using detail::CompiledPrimitive;

int Field::Impl::compile(const Node& node, const Affine& parent, double time) {
  const Affine to_world = parent * node.transform.at(time);
  CompiledNode out;
  out.kind = node.kind;
  out.n = node.ricci_n;
  if (node.kind == NodeKind::primitive) {
    out.primitive = static_cast<int>(prims.size());
    prims.push_back(detail::compile_primitive(node, to_world, time));
  } else {
    for (const Node& child : node.children) out.children.push_back(compile(child, to_world, time));
  }
  nodes.push_back(std::move(out));
  return static_cast<int>(nodes.size()) - 1;
}

Aabb Field::Impl::node_bounds(int index) const {
  const CompiledNode& n = nodes[index];
  if (n.kind == NodeKind::primitive) return prims[n.primitive].world_bounds;
  if (n.children.empty()) return {};
  Aabb box = node_bounds(n.children[0]);
  if (n.kind == NodeKind::difference) return box;
  for (std::size_t k = 1; k < n.children.size(); ++k) {
    const Aabb child = node_bounds(n.children[k]);
    box = n.kind == NodeKind::intersection ? box.intersected(child) : (box.extend(child), box);
  }
  return box;
}

void Field::Impl::finish() {
  const CompiledNode& top = nodes[root];
  flat_blend = top.kind == NodeKind::primitive ||
               (top.kind == NodeKind::blend && std::all_of(top.children.begin(), top.children.end(),
                                                           [&](int c) { return nodes[c].kind == NodeKind::primitive; }));
  bounds = node_bounds(root);
  // A polyline's pieces meet at creases too (where the nearest piece changes), inside the primitive.
  const auto polyline = [&](const CompiledNode& n) {
    return n.kind == NodeKind::primitive && prims[n.primitive].form == detail::CompiledPrimitive::Form::polyline;
  };
  for (const CompiledNode& n : nodes) {
    has_creases |= one_hot(n.kind) || polyline(n);
    has_one_hot |= one_hot(n.kind);
  }
  prim_node.assign(prims.size(), -1);
  for (std::size_t i = 0; i < nodes.size(); ++i)
    if (nodes[i].kind == NodeKind::primitive) prim_node[nodes[i].primitive] = static_cast<int>(i);
  zero_value.assign(nodes.size(), 0.0);  // children come before parents
  reach.assign(nodes.size(), Aabb{});
  crease_below.assign(nodes.size(), 0);
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const CompiledNode& n = nodes[i];
    if (n.kind == NodeKind::primitive) {
      reach[i] = prims[n.primitive].world_bounds;
      crease_below[i] = polyline(n);
      continue;
    }
    zero_value[i] = combine(n, [&](int c) { return zero_value[c]; });
    crease_below[i] = one_hot(n.kind);
    for (int c : n.children) reach[i].extend(reach[c]), crease_below[i] |= crease_below[c];
  }
  build_grid();
}

// The deciding child of every one-hot operator and the nearest piece of every polyline (−1 for
// the other nodes).
void Field::Impl::choose(int index, const Vec3& x, std::vector<int>& out, std::vector<double>& memo) const {
  const CompiledNode& n = nodes[index];
  if (n.kind == NodeKind::primitive) {
    if (crease_below[index]) out[index] = prims[n.primitive].nearest_piece_index(x);
    return;
  }
  for (int c : n.children) choose(c, x, out, memo);
  if (one_hot(n.kind)) out[index] = deciding_child(index, x, memo);
}

int Field::Impl::deciding_child(int index, const Vec3& x, std::vector<double>& memo) const {
  const CompiledNode& n = nodes[index];
  std::vector<double> v;
  for (int c : n.children) v.push_back(value_memo(c, x, memo));
  if (n.kind == NodeKind::union_) return static_cast<int>(std::max_element(v.begin(), v.end()) - v.begin());
  if (n.kind == NodeKind::intersection) return static_cast<int>(std::min_element(v.begin(), v.end()) - v.begin());
  if (v.size() == 1) return 0;
  const auto b = std::max_element(v.begin() + 1, v.end()) - v.begin();
  return v[0] <= 2 * iso - v[b] ? 0 : static_cast<int>(b);
}

// Down the deciding path only: a one-hot operator's other children do not shape S at x.
std::uint64_t Field::Impl::sheet(int index, const Vec3& x, std::uint64_t h, std::vector<double>& memo) const {
  const CompiledNode& n = nodes[index];
  if (n.kind == NodeKind::primitive || !crease_below[index]) return h;
  if (!one_hot(n.kind)) {
    for (int c : n.children) h = sheet(c, x, h, memo);
    return h;
  }
  const int d = deciding_child(index, x, memo);
  h = detail::mix64(h ^ (static_cast<std::uint64_t>(index) << 20) ^ static_cast<std::uint64_t>(d));
  return sheet(n.children[d], x, h, memo);
}

FieldSample Field::Impl::sample_held(int index, const Vec3& x, std::span<const int> choices) const {
  const CompiledNode& n = nodes[index];
  // Without a one-hot operator below, held choices change nothing: prune as sample() does.
  if (!crease_below[index]) return sample(index, x);
  switch (n.kind) {
    case NodeKind::union_:
    case NodeKind::intersection: return sample_held(n.children[choices[index]], x, choices);
    case NodeKind::difference: {
      const int k = choices[index];
      const FieldSample s = sample_held(n.children[k], x, choices);
      return k == 0 ? s : FieldSample{2 * iso - s.value, -s.gradient};
    }
    case NodeKind::blend: {
      FieldSample s;
      for (int c : n.children) {
        const FieldSample cs = sample_held(c, x, choices);
        s.value += cs.value;
        s.gradient += cs.gradient;
      }
      return s;
    }
    case NodeKind::ricci: {
      detail::RicciSum sum{n.n};
      for (int c : n.children) {
        const FieldSample cs = sample_held(c, x, choices);
        sum.add(cs.value, cs.gradient);
      }
      if (!(sum.m > 0)) return {};
      return {sum.value(), sum.gradient()};
    }
    case NodeKind::primitive: return prims[n.primitive].sample_piece(x, choices[index]);  // a polyline
  }
  return {};
}

// Hands `share` down the tree as DESIGN §2 defines α.
void Field::Impl::contribute(int index, const Vec3& x, double share, std::span<double> alpha) const {
  const CompiledNode& n = nodes[index];
  if (n.kind == NodeKind::primitive) {
    alpha[n.primitive] += share;
    return;
  }
  const std::size_t count = n.children.size();
  std::vector<double> v(count);
  for (std::size_t k = 0; k < count; ++k) v[k] = value(n.children[k], x);
  auto give_one = [&](std::size_t k) { contribute(n.children[k], x, share, alpha); };
  switch (n.kind) {
    case NodeKind::blend:
    case NodeKind::ricci: {
      std::vector<double> w(count);
      double total = 0, top = 0;  // ricci: the weights vₖⁿ relative to the largest vₖ (no overflow)
      if (n.kind == NodeKind::ricci)
        for (std::size_t k = 0; k < count; ++k) top = std::max(top, v[k]);
      for (std::size_t k = 0; k < count; ++k) {
        w[k] = n.kind == NodeKind::blend ? v[k] : (v[k] > 0 ? std::pow(v[k] / top, n.n) : 0.0);
        total += w[k];
      }
      for (std::size_t k = 0; k < count; ++k)
        contribute(n.children[k], x, total > 0 ? share * w[k] / total : share / count, alpha);
      return;
    }
    case NodeKind::union_:
      give_one(std::max_element(v.begin(), v.end()) - v.begin());  // first on ties
      return;
    case NodeKind::intersection:
      give_one(std::min_element(v.begin(), v.end()) - v.begin());
      return;
    case NodeKind::difference: {
      if (count == 1) return give_one(0);
      const std::size_t b = std::max_element(v.begin() + 1, v.end()) - v.begin();
      return give_one(v[0] <= 2 * iso - v[b] ? 0 : b);
    }
    case NodeKind::primitive: return;
  }
}

Field::Field(const Node& model, double iso, double time) : impl_(std::make_unique<Impl>()), iso_(iso) {
  impl_->iso = iso;
  impl_->root = impl_->compile(model, Affine::Identity(), time);
  impl_->finish();
}

Field::~Field() = default;
Field::Field(Field&&) noexcept = default;
Field& Field::operator=(Field&&) noexcept = default;

int Field::primitive_count() const { return static_cast<int>(impl_->prims.size()); }

namespace {

// Wyvill points one at a time, without a branch: where particles have spread, a point lies in
// a candidate's support about as often as not (on bench_blobs_64 a tracer's point has 2.7
// candidates, 2.4 boxes holding it, 1.1 supports), and a branch on that mispredicts. A term
// outside comes out +0 where the batch path adds ±0, which leaves every sum's bits as they
// are: a sum that starts at +0 is never −0. Untransformed and translated primitives (L = I)
// skip the product L x. Segments and polylines the same way. Scattered samples (24th session):
// bench_blobs_64 33.5 → 42.5 M/s, bench_segments_64 27.0 → 33.1 M/s.
struct LocalPoint {
  double lx, ly, lz;  // L x + l
  std::uint64_t keep; // all ones where x is in c's box (the support is decided by the kernel's s)
};
[[gnu::always_inline]] inline LocalPoint local_point(const CompiledPrimitive& c, const Vec3& x) {
  const double px = x.x(), py = x.y(), pz = x.z();
  const std::uint64_t keep = -static_cast<std::uint64_t>(detail::in_box(c.world_bounds, px, py, pz));
  if (c.unit_linear)  // L x is x itself (but for the sign of a zero): the product's terms are left out
    return {px + c.to_local_offset.x(), py + c.to_local_offset.y(), pz + c.to_local_offset.z(), keep};
  return {detail::local_coordinate(c, 0, px, py, pz), detail::local_coordinate(c, 1, px, py, pz),
          detail::local_coordinate(c, 2, px, py, pz), keep};
}
struct PointOffsets {
  double wx, wy, wz;  // p − a, local
  std::uint64_t keep;
};
[[gnu::always_inline]] inline PointOffsets point_offsets(const CompiledPrimitive& c, const Vec3& x) {
  const LocalPoint l = local_point(c, x);
  return {l.lx - c.a.x(), l.ly - c.a.y(), l.lz - c.a.z(), l.keep};
}
[[gnu::always_inline]] inline double masked(double t, std::uint64_t keep) {
  return std::bit_cast<double>(std::bit_cast<std::uint64_t>(t) & keep);
}
[[gnu::always_inline]] inline std::uint64_t mask_of(bool b) { return -static_cast<std::uint64_t>(b); }

// point_value<Kernel::wyvill>'s arithmetic.
[[gnu::always_inline]] inline double point_term(const CompiledPrimitive& c, const Vec3& x) {
  const PointOffsets o = point_offsets(c, x);
  const double s = detail::wyvill_s(c, o.wx * o.wx + o.wy * o.wy, o.wz);
  return masked(detail::wyvill_of_s(s) * c.weight, o.keep & mask_of(s < 1));
}

// wyvill_point_sample's arithmetic, added to the sums.
[[gnu::always_inline]] inline void add_point_term(const CompiledPrimitive& c, const Vec3& x, double& v, double& gx,
                                                  double& gy, double& gz) {
  const PointOffsets o = point_offsets(c, x);
  const double s = std::fma(o.wz, o.wz, std::fma(o.wy, o.wy, o.wx * o.wx)) * c.inv_r2;
  const double k = std::fma(s, std::fma(s, std::fma(s, -4.0 / 9, 17.0 / 9), -22.0 / 9), 1.0) * c.weight;
  const double d = c.weight * detail::wyvill_ds(s) * c.two_inv_r2;
  const detail::PointSample p = c.unit_linear ? detail::PointSample{k, d * o.wx, d * o.wy, d * o.wz}
                                              : detail::world_sample(c, k, d * o.wx, d * o.wy, d * o.wz);
  const std::uint64_t keep = o.keep & mask_of(s < 1);
  v += masked(p.f, keep), gx += masked(p.gx, keep), gy += masked(p.gy, keep), gz += masked(p.gz, keep);
}

[[gnu::always_inline]] inline double pick(std::uint64_t mask, double a, double b) {
  return std::bit_cast<double>((std::bit_cast<std::uint64_t>(a) & mask) | (std::bit_cast<std::uint64_t>(b) & ~mask));
}

// A wyvill segment's or polyline's piece nearest to the local point (the first of equally near
// ones, as nearest_piece), and where on it, without a branch.
struct NearestPiece {
  detail::SegmentPoint p;
  const detail::SkeletonSegment* g;
};
[[gnu::always_inline]] inline NearestPiece nearest_piece_of(const CompiledPrimitive& c, const LocalPoint& l) {
  const detail::SkeletonSegment* g = c.segments.data();
  detail::SegmentPoint best = detail::nearest_on(g[0], l.lx, l.ly, l.lz);
  std::size_t at = 0;
  for (std::size_t k = 1; k < c.segments.size(); ++k) {
    const detail::SegmentPoint q = detail::nearest_on(g[k], l.lx, l.ly, l.lz);
    const bool nearer = q.d2 < best.d2;
    const std::uint64_t m = mask_of(nearer);
    best = {pick(m, q.wx, best.wx), pick(m, q.wy, best.wy), pick(m, q.wz, best.wz),
            pick(m, q.d2, best.d2), pick(m, q.R, best.R),   pick(m, q.t_raw, best.t_raw)};
    at = nearer ? k : at;
  }
  return {best, g + at};
}

// The same for a wyvill segment or polyline: piece_value's arithmetic on the nearest piece…
[[gnu::always_inline]] inline double segment_term(const CompiledPrimitive& c, const Vec3& x) {
  const LocalPoint l = local_point(c, x);
  const detail::SegmentPoint p = nearest_piece_of(c, l).p;
  const double s = p.d2 / (p.R * p.R);
  return masked(detail::wyvill_of_s(s) * c.weight, l.keep & mask_of(s < 1));
}

// … and piece_sample's on piece g at p, added to the sums.
[[gnu::always_inline]] inline void add_piece_term(const CompiledPrimitive& c, const LocalPoint& l,
                                                  const detail::SegmentPoint& p, const detail::SkeletonSegment& g,
                                                  double& v, double& gx, double& gy, double& gz) {
  const double inv_R2 = 1 / (p.R * p.R);
  const double s = p.d2 * inv_R2;
  const double k = detail::wyvill_of_s(s) * c.weight, d = c.weight * detail::wyvill_ds(s) * (2 * inv_R2);
  const double taper = masked(p.d2 / p.R * g.dr * g.inv_len2, mask_of((p.t_raw > 0) & (p.t_raw < 1)));
  const double ex = d * std::fma(-taper, g.ab.x(), p.wx), ey = d * std::fma(-taper, g.ab.y(), p.wy);
  const double ez = d * std::fma(-taper, g.ab.z(), p.wz);
  const detail::PointSample q = c.unit_linear ? detail::PointSample{k, ex, ey, ez} : detail::world_sample(c, k, ex, ey, ez);
  const std::uint64_t keep = l.keep & mask_of(s < 1);
  v += masked(q.f, keep), gx += masked(q.gx, keep), gy += masked(q.gy, keep), gz += masked(q.gz, keep);
}
// A segment: its one piece, without the search.
[[gnu::always_inline]] inline void add_segment_term(const CompiledPrimitive& c, const Vec3& x, double& v, double& gx,
                                                    double& gy, double& gz) {
  const LocalPoint l = local_point(c, x);
  const detail::SkeletonSegment& g = c.segments.front();
  add_piece_term(c, l, detail::nearest_on(g, l.lx, l.ly, l.lz), g, v, gx, gy, gz);
}
// Out of line, its term returned: inlined, or adding to the sums by reference, it made the
// candidate loop slower for every other primitive (segments' samples 6%, points' 5%).
[[gnu::noinline]] detail::PointSample polyline_term(const CompiledPrimitive& c, const Vec3& x) {
  const LocalPoint l = local_point(c, x);
  const NearestPiece n = nearest_piece_of(c, l);
  double v = 0, gx = 0, gy = 0, gz = 0;
  add_piece_term(c, l, n.p, *n.g, v, gx, gy, gz);
  return {v, gx, gy, gz};
}
// The same with the piece held (a particle's crease choice): piece_sample's arithmetic on it, as
// CompiledPrimitive::sample_piece has it.
[[gnu::noinline]] detail::PointSample held_piece_term(const CompiledPrimitive& c, const Vec3& x, int piece) {
  const LocalPoint l = local_point(c, x);
  const detail::SkeletonSegment& g = c.segments[static_cast<std::size_t>(piece)];
  double v = 0, gx = 0, gy = 0, gz = 0;
  add_piece_term(c, l, detail::nearest_on(g, l.lx, l.ly, l.lz), g, v, gx, gy, gz);
  return {v, gx, gy, gz};
}

}  // namespace

// Flat blends inline the wyvill point and segment kernels (the same arithmetic as
// CompiledPrimitive's, with fp-contract off here too, so the same bits): scattered points —
// rays, particles that have spread apart — come this way one at a time. The candidate lambdas are always_inline: as
// out-of-line calls their sums went through memory.
double Field::value(const Vec3& x) const {
  if (impl_->flat_blend) {
    double sum = 0;
    impl_->for_candidates(x, [&](int i) __attribute__((always_inline)) {
      const CompiledPrimitive& c = impl_->prims[i];
      if (c.wyvill_point || c.wyvill_segment || c.wyvill_polyline) {
        sum += c.wyvill_point ? point_term(c, x) : segment_term(c, x);
        return;
      }
      if (c.world_bounds.contains(x)) sum += c.value(x);  // other kernels and rings, out of line
    });
    return sum;
  }
  return impl_->value(impl_->root, x);
}

namespace {

// One primitive's term of a flat blend's sample at x (in its box): the wyvill point and
// segment kernels inline, the others out of line.
[[gnu::always_inline]] inline void add_term(const CompiledPrimitive& c, const Vec3& x, double& v, double& gx, double& gy,
                                            double& gz) {
  if (c.wyvill_point || c.wyvill_segment) {
    const detail::PointSample p = c.wyvill_point ? detail::wyvill_point_sample(c, x.x(), x.y(), x.z())
                                                 : detail::SegmentKernel<Kernel::wyvill>::sample(c, x.x(), x.y(), x.z());
    v += p.f, gx += p.gx, gy += p.gy, gz += p.gz;
  } else {
    const FieldSample p = c.sample(x);
    v += p.value, gx += p.gradient.x(), gy += p.gradient.y(), gz += p.gradient.z();
  }
}

}  // namespace

FieldSample Field::sample(const Vec3& x) const {
  if (impl_->flat_blend) {
    double v = 0, gx = 0, gy = 0, gz = 0;
    impl_->for_candidates(x, [&](int i) __attribute__((always_inline)) {
      const CompiledPrimitive& c = impl_->prims[i];
      if (c.wyvill_point) return add_point_term(c, x, v, gx, gy, gz);
      if (c.wyvill_segment) return add_segment_term(c, x, v, gx, gy, gz);
      if (c.wyvill_polyline) {
        const detail::PointSample q = polyline_term(c, x);
        v += q.f, gx += q.gx, gy += q.gy, gz += q.gz;
        return;
      }
      if (c.world_bounds.contains(x)) add_term(c, x, v, gx, gy, gz);
    });
    return {v, Vec3(gx, gy, gz)};
  }
  return impl_->sample(impl_->root, x);
}

std::vector<int> Field::crease_choices(const Vec3& x) const {
  if (!impl_->has_creases) return {};
  std::vector<int> out(impl_->nodes.size(), -1);
  std::vector<double> memo = impl_->empty_memo();
  impl_->choose(impl_->root, x, out, memo);
  return out;
}

bool Field::has_sheets() const { return impl_->has_one_hot; }

std::uint64_t Field::sheet(const Vec3& x) const {
  if (!impl_->has_one_hot) return 0;
  std::vector<double> memo = impl_->empty_memo();
  return impl_->sheet(impl_->root, x, 0, memo);
}

FieldSample Field::sample(const Vec3& x, std::span<const int> choices) const {
  if (choices.empty()) return sample(x);
  if (impl_->flat_blend) {
    // Only polylines hold a choice in a flat blend. Its loop over the candidates is sample()'s
    // (a scene with one polyline among many blobs still visits only the blobs near x), with the
    // same terms, and a wyvill polyline's held piece without branches, as its nearest piece
    // there: every particle of a polyline scene samples this way. The box test comes first
    // here: without a grid every primitive is a candidate (the Figure 6-like composite object's
    // particles took 0.046 s without it, 0.035 s with it).
    double v = 0, gx = 0, gy = 0, gz = 0;
    impl_->for_candidates(x, [&](int i) __attribute__((always_inline)) {
      const CompiledPrimitive& c = impl_->prims[i];
      if (!c.world_bounds.contains(x)) return;
      if (c.wyvill_point) return add_point_term(c, x, v, gx, gy, gz);
      if (c.wyvill_segment) return add_segment_term(c, x, v, gx, gy, gz);
      if (c.wyvill_polyline) {
        const detail::PointSample q = held_piece_term(c, x, choices[impl_->prim_node[i]]);
        v += q.f, gx += q.gx, gy += q.gy, gz += q.gz;
        return;
      }
      if (c.form != CompiledPrimitive::Form::polyline) return add_term(c, x, v, gx, gy, gz);
      const FieldSample p = c.sample_piece(x, choices[impl_->prim_node[i]]);
      v += p.value, gx += p.gradient.x(), gy += p.gradient.y(), gz += p.gradient.z();
    });
    return {v, Vec3(gx, gy, gz)};
  }
  return impl_->sample_held(impl_->root, x, choices);
}

void Field::contributions(const Vec3& x, std::span<double> alpha) const {
  std::fill(alpha.begin(), alpha.end(), 0.0);
  impl_->contribute(impl_->root, x, 1.0, alpha);
}

std::vector<double> Field::contributions(const Vec3& x) const {
  std::vector<double> alpha(primitive_count());
  contributions(x, alpha);
  return alpha;
}

FieldSample Field::primitive_sample(int i, const Vec3& x) const { return impl_->prims[i].sample(x); }
int Field::primitive_piece(int i, const Vec3& x) const {
  const detail::CompiledPrimitive& c = impl_->prims[i];
  return c.form == detail::CompiledPrimitive::Form::polyline ? c.nearest_piece_index(x) : -1;
}
FieldSample Field::primitive_sample(int i, const Vec3& x, int piece) const {
  return piece < 0 ? impl_->prims[i].sample(x) : impl_->prims[i].sample_piece(x, piece);
}
const Affine& Field::primitive_to_world(int i) const { return impl_->prims[i].to_world; }
const Node& Field::primitive_node(int i) const { return *impl_->prims[i].node; }
Aabb Field::primitive_bounds(int i) const { return impl_->prims[i].world_bounds; }
Aabb Field::bounds() const { return impl_->bounds; }

ValueRange Field::value_range(const Aabb& box) const {
  if (box.empty()) return {0, 0};
  if (impl_->flat_blend) {  // only the primitives meeting the box
    thread_local std::vector<int> near;
    impl_->gather(box, near);
    double lo = 0, hi = 0;
    for (int i : near) {
      const ValueRange r = detail::fast_range(impl_->prims[i], box);
      lo += r.lo, hi += r.hi;
    }
    return near.size() <= 1 ? ValueRange{lo, hi} : detail::padded(lo, hi);
  }
  return impl_->range(impl_->root, [&](int i) { return detail::fast_range(impl_->prims[i], box); });
}

Vec3 project_to_surface(const Field& field, const Vec3& x, int steps) {
  Vec3 p = x;
  for (int k = 0; k < steps; ++k)
    if (!detail::newton_step(field.sample(p), field.iso(), p)) break;
  return p;
}

}  // namespace blobtex

// Batch evaluation: many points at a time over a gathered list of primitives, structure of
// arrays, so that the wyvill-point loops vectorize. Every path sums the primitives in index
// order with the same per-primitive arithmetic as Field::value/sample, hence the same bits.
// The batch loops are written for the vectorizer; -O2 alone (GCC 12) only vectorizes loops
// whose trip count needs no epilogue. fp-contract=off: the kernels' fused multiply-adds are
// explicit (compiled.hpp), no others may appear. None of these changes what an operation
// rounds to.
#pragma GCC optimize("tree-vectorize", "vect-cost-model=dynamic", "no-trapping-math", "fp-contract=off")

#include "field_impl.hpp"

#include <algorithm>
#include <array>
#include <deque>
#include <new>


namespace blobtex {

using detail::CompiledPrimitive;

namespace {

constexpr int kChunk = 64;  // points per batch: the SoA arrays stay in L1

// Points in structure-of-arrays form with their sums.
struct Chunk {
  alignas(64) std::array<double, kChunk> x, y, z, v, gx, gy, gz;
  int n = 0;

  void load(std::span<const Vec3> points, std::size_t first) {
    n = static_cast<int>(std::min<std::size_t>(kChunk, points.size() - first));
    for (int k = 0; k < n; ++k) {
      const Vec3& p = points[first + k];
      x[k] = p.x(), y[k] = p.y(), z[k] = p.z();
    }
  }
  void load(const PointArrays& points, std::size_t first) {
    n = static_cast<int>(std::min<std::size_t>(kChunk, points.n - first));
    std::copy_n(points.x + first, n, x.data());
    std::copy_n(points.y + first, n, y.data());
    std::copy_n(points.z + first, n, z.data());
  }

  // The box of the n points: min and max over the arrays four at a time (point by point
  // through Aabb::extend, a chain of dependent min/max, this was ~5% of a particle batch on
  // the demo; Eigen's dynamic-size reductions stayed out-of-line calls).
  Aabb bounds() const {
    Aabb box;
    const std::array<const double*, 3> axes{x.data(), y.data(), z.data()};
    for (int c = 0; c < 3; ++c) {
      const double* a = axes[c];
      Eigen::Array4d lo = Eigen::Array4d::Constant(box.min[c]), hi = Eigen::Array4d::Constant(box.max[c]);
      int k = 0;
      for (; k + 4 <= n; k += 4) {
        const Eigen::Map<const Eigen::Array4d> v(a + k);
        lo = lo.min(v), hi = hi.max(v);
      }
      box.min[c] = lo.minCoeff(), box.max[c] = hi.maxCoeff();
      for (; k < n; ++k) box.min[c] = std::min(box.min[c], a[k]), box.max[c] = std::max(box.max[c], a[k]);
    }
    return box;
  }
};

// One form's inline kernels (Kernels: PointKernel<K>, …) added at n points, exactly 0 outside
// c's box (restrict parameters: GCC then needs no alias checks). Every instance but the
// polylines' (an inner loop over pieces) must vectorize, and nothing warns when one stops:
// `-fopt-info-vec-all` on this file should report "loop vectorized" for this loop 17–18 times.
// A kernel parameter read only under a select (a masked load) or a square root with errno
// kept ten of them scalar until the tenth session.
template <bool Grad, class Kernels>
[[gnu::always_inline]] inline void add_kernel(const CompiledPrimitive& c, int n, const double* __restrict x,
                                              const double* __restrict y, const double* __restrict z,
                                              double* __restrict v, double* __restrict gx, double* __restrict gy,
                                              double* __restrict gz) {
  for (int k = 0; k < n; ++k) {
    const bool in = detail::in_box(c.world_bounds, x[k], y[k], z[k]);
    if constexpr (Grad) {
      const detail::PointSample p = Kernels::sample(c, x[k], y[k], z[k]);
      v[k] += in ? p.f : 0.0;
      gx[k] += in ? p.gx : 0.0;
      gy[k] += in ? p.gy : 0.0;
      gz[k] += in ? p.gz : 0.0;
    } else {
      const double f = Kernels::value(c, x[k], y[k], z[k]);
      v[k] += in ? f : 0.0;
    }
  }
}

// The same for any form and kernel, one instance of the loop each.
template <bool Grad>
void add_inline_kernel(const CompiledPrimitive& c, int n, const double* x, const double* y, const double* z, double* v,
                       double* gx, double* gy, double* gz) {
  detail::with_inline_kernels(c, [&](auto kernels) { add_kernel<Grad, decltype(kernels)>(c, n, x, y, z, v, gx, gy, gz); });
}

// Sums of f (and ∇f) at a chunk's points.
struct ChunkSums {
  alignas(64) std::array<double, kChunk> v, gx, gy, gz;
  void zero(int n, bool grad) {
    std::fill_n(v.begin(), n, 0.0);
    if (grad) std::fill_n(gx.begin(), n, 0.0), std::fill_n(gy.begin(), n, 0.0), std::fill_n(gz.begin(), n, 0.0);
  }
};

// Adds f_c (and ∇f_c) at the chunk's points to the sums; exactly 0 where c's box does not
// contain a point, as the scalar path skips it there. `box` bounds the chunk's points.
template <bool Grad>
void add_primitive(const CompiledPrimitive& c, const Chunk& ch, const Aabb& box, double* v, double* gx, double* gy,
                   double* gz) {
  const int n = ch.n;
  if (!c.world_bounds.overlaps(box)) return;
  add_inline_kernel<Grad>(c, n, ch.x.data(), ch.y.data(), ch.z.data(), v, gx, gy, gz);
}

// Σ f_i (and ∇f_i with Grad) over `prims` at the chunk's points, in index order. `box` bounds
// the points (ch.bounds()): primitives missing it add nothing.
template <bool Grad>
void sum_primitives(const std::vector<CompiledPrimitive>& all, std::span<const int> prims, Chunk& ch, const Aabb& box) {
  std::fill_n(ch.v.begin(), ch.n, 0.0);
  if constexpr (Grad) std::fill_n(ch.gx.begin(), ch.n, 0.0), std::fill_n(ch.gy.begin(), ch.n, 0.0), std::fill_n(ch.gz.begin(), ch.n, 0.0);
  for (int i : prims) add_primitive<Grad>(all[i], ch, box, ch.v.data(), ch.gx.data(), ch.gy.data(), ch.gz.data());
}

// First index in [0, n) with xs[i] ≥ lo, and one past the last with xs[i] ≤ hi (xs ascending).
std::pair<int, int> index_range(std::span<const double> xs, double lo, double hi) {
  const auto b = std::lower_bound(xs.begin(), xs.end(), lo);
  const auto e = std::upper_bound(b, xs.end(), hi);
  return {static_cast<int>(b - xs.begin()), static_cast<int>(e - xs.begin())};
}

}  // namespace

namespace detail {
double inline_value_at(const CompiledPrimitive& c, const Vec3& x) {
  return with_inline_kernels(c, [&](auto kernels) { return decltype(kernels)::value(c, x.x(), x.y(), x.z()); });
}
FieldSample inline_sample_at(const CompiledPrimitive& c, const Vec3& x) {
  const PointSample p =
      with_inline_kernels(c, [&](auto kernels) { return decltype(kernels)::sample(c, x.x(), x.y(), x.z()); });
  return {p.f, Vec3(p.gx, p.gy, p.gz)};
}

int CompiledPrimitive::nearest_piece_index(const Vec3& x) const {
  if (segments.size() < 2) return 0;
  const SkeletonSegment* piece;
  (void)nearest_piece(*this, x.x(), x.y(), x.z(), piece);
  return static_cast<int>(piece - segments.data());
}

FieldSample CompiledPrimitive::sample_piece(const Vec3& x, int piece) const {
  if (!world_bounds.contains(x)) return {};
  const SkeletonSegment& g = segments[static_cast<std::size_t>(piece)];
  const SegmentPoint near = nearest_on(g, local_coordinate(*this, 0, x.x(), x.y(), x.z()),
                                       local_coordinate(*this, 1, x.x(), x.y(), x.z()),
                                       local_coordinate(*this, 2, x.x(), x.y(), x.z()));
  const PointSample p =
      with_kernel(*this, [&](auto kernel) { return piece_sample<decltype(kernel)::value>(*this, near, g); });
  return {p.f, Vec3(p.gx, p.gy, p.gz)};
}
}  // namespace detail

struct FieldWindow::Scratch {
  Chunk chunk;
  std::vector<char> live;        // per node, for trees: has a gathered primitive below
  std::vector<double> wx2, wy2, wz;
  std::vector<int> outside;      // chunk points outside the box
  std::deque<std::vector<double>> arrays;  // trees on a lattice: per-node value arrays, a stack (stable references)
  std::size_t arrays_used = 0;
  std::vector<const double*> node_arrays;
  std::deque<ChunkSums> sums;           // trees on a chunk: per-node sums, a stack
  std::size_t sums_used = 0;
  std::vector<const ChunkSums*> node_sums;
};

FieldWindow::FieldWindow() : scratch_(std::make_unique<Scratch>()) {}
FieldWindow::~FieldWindow() = default;
FieldWindow::FieldWindow(FieldWindow&&) noexcept = default;
FieldWindow& FieldWindow::operator=(FieldWindow&&) noexcept = default;

void FieldWindow::reset(const Field& field, const Aabb& box) {
  field_ = &field;
  box_ = box;
  const Field::Impl& f = *field.impl_;
  f.gather(box, prims_);
  if (f.flat_blend) return;
  std::vector<char>& live = scratch_->live;
  live.assign(f.nodes.size(), 0);
  std::vector<char> gathered(f.prims.size(), 0);
  for (int i : prims_) gathered[i] = 1;
  for (std::size_t n = 0; n < f.nodes.size(); ++n) {  // children come before parents
    const detail::CompiledNode& node = f.nodes[n];
    if (node.kind == NodeKind::primitive) live[n] = gathered[node.primitive];
    else for (int c : node.children) live[n] |= live[c];
  }
}

namespace {

// A tree at a chunk's points, node by node as tree_lattice does on a lattice (same bits as
// value_live / sample_live): a blend adds its live children in order, any other operator
// combines its children's sums point by point with the scalar combine.
template <bool Grad>
void tree_chunk(const Field::Impl& f, FieldWindow::Scratch& s, int index, const Chunk& ch, const Aabb& box, ChunkSums& out) {
  const detail::CompiledNode& node = f.nodes[index];
  const int n = ch.n;
  out.zero(n, Grad);
  const auto add = [&](const CompiledPrimitive& c) {
    add_primitive<Grad>(c, ch, box, out.v.data(), out.gx.data(), out.gy.data(), out.gz.data());
  };
  if (node.kind == NodeKind::primitive) return add(f.prims[node.primitive]);
  const std::size_t mark = s.sums_used;
  const auto child_sums = [&](int c) -> const ChunkSums* {
    if (s.sums_used == s.sums.size()) s.sums.emplace_back();
    ChunkSums& a = s.sums[s.sums_used++];
    tree_chunk<Grad>(f, s, c, ch, box, a);
    return &a;
  };
  if (node.kind == NodeKind::blend) {
    for (int c : node.children) {
      if (!s.live[c]) continue;
      if (f.nodes[c].kind == NodeKind::primitive) {
        add(f.prims[f.nodes[c].primitive]);
        continue;
      }
      const ChunkSums& a = *child_sums(c);
      for (int k = 0; k < n; ++k) out.v[k] += a.v[k];
      if constexpr (Grad)
        for (int k = 0; k < n; ++k) out.gx[k] += a.gx[k], out.gy[k] += a.gy[k], out.gz[k] += a.gz[k];
      s.sums_used = mark;
    }
    return;
  }
  std::vector<const ChunkSums*>& sums = s.node_sums;  // by child node: its sums, or null (dead)
  sums.resize(f.nodes.size());
  for (int c : node.children) sums[c] = s.live[c] ? child_sums(c) : nullptr;
  for (int k = 0; k < n; ++k) {
    if constexpr (Grad) {
      const FieldSample r = f.combine_sample(node, [&](int c) {
        const ChunkSums* a = sums[c];
        return a ? FieldSample{a->v[k], Vec3(a->gx[k], a->gy[k], a->gz[k])} : FieldSample{f.zero_value[c], Vec3::Zero()};
      });
      out.v[k] = r.value, out.gx[k] = r.gradient.x(), out.gy[k] = r.gradient.y(), out.gz[k] = r.gradient.z();
    } else {
      out.v[k] = f.combine(node, [&](int c) { return sums[c] ? sums[c]->v[k] : f.zero_value[c]; });
    }
  }
  s.sums_used = mark;
}

}  // namespace

namespace {

// F (and ∇F) of a window (its gathered primitives, its live nodes) at the chunk's points,
// into ch.v (ch.gx, …); right for the points inside the window's box.
template <bool Grad>
void evaluate_chunk(const Field::Impl& f, FieldWindow::Scratch& s, std::span<const int> prims, Chunk& ch) {
  if (f.flat_blend) return sum_primitives<Grad>(f.prims, prims, ch, ch.bounds());
  if (s.sums.empty()) s.sums.emplace_back();
  s.sums_used = 1;
  ChunkSums& out = s.sums[0];
  if (!s.live[f.root]) out.zero(ch.n, Grad);
  else tree_chunk<Grad>(f, s, f.root, ch, ch.bounds(), out);
  std::copy_n(out.v.begin(), ch.n, ch.v.begin());
  if constexpr (Grad) {
    std::copy_n(out.gx.begin(), ch.n, ch.gx.begin());
    std::copy_n(out.gy.begin(), ch.n, ch.gy.begin());
    std::copy_n(out.gz.begin(), ch.n, ch.gz.begin());
  }
}

}  // namespace

ValueRange FieldWindow::value_range(const Aabb& box) const {
  const Field::Impl& f = *field_->impl_;
  if (f.flat_blend) {
    double lo = 0, hi = 0;
    for (int i : prims_) {
      const ValueRange r = detail::fast_range(f.prims[i], box);
      lo += r.lo, hi += r.hi;
    }
    return prims_.size() <= 1 ? ValueRange{lo, hi} : detail::padded(lo, hi);
  }
  // Primitives whose boxes miss the box give [0, 0] there.
  return f.range(f.root, [&](int i) { return detail::fast_range(f.prims[i], box); }, &scratch_->live);
}

void FieldWindow::value_ranges(std::span<const double> xs, std::span<const double> ys, std::span<const double> zs,
                               std::span<ValueRange> out) const {
  const Field::Impl& f = *field_->impl_;
  const int na = static_cast<int>(xs.size()) - 1, nb = static_cast<int>(ys.size()) - 1, nc = static_cast<int>(zs.size()) - 1;
  const auto box_of = [&](int a, int b, int c) {
    return Aabb{Vec3(xs[a], ys[b], zs[c]), Vec3(xs[a + 1], ys[b + 1], zs[c + 1])};
  };
  if (!f.flat_blend) {
    for (int c = 0; c < nc; ++c)
      for (int b = 0; b < nb; ++b)
        for (int a = 0; a < na; ++a) out[a + na * (b + nb * c)] = value_range(box_of(a, b, c));
    return;
  }
  std::fill(out.begin(), out.end(), ValueRange{0, 0});
  // Per axis and interval: does the primitive's box meet it, hold it, and how near and far is
  // its centre (squared, local frame)? A box's bounds then come from three table entries.
  struct Axis {
    std::vector<char> meets, holds;
    std::vector<double> near2, far2;
  };
  thread_local std::array<Axis, 3> axes;
  const std::array<std::span<const double>, 3> edges{xs, ys, zs};
  for (int p : prims_) {
    const CompiledPrimitive& c = f.prims[p];
    if (!detail::diagonal_point(c)) {
      for (int k = 0; k < nc; ++k)
        for (int j = 0; j < nb; ++j)
          for (int i = 0; i < na; ++i) {
            const ValueRange r = detail::fast_range(c, box_of(i, j, k));
            out[i + na * (j + nb * k)].lo += r.lo, out[i + na * (j + nb * k)].hi += r.hi;
          }
      continue;
    }
    for (int k = 0; k < 3; ++k) {
      Axis& ax = axes[k];
      const std::span<const double> e = edges[k];
      const int n = static_cast<int>(e.size()) - 1;
      ax.meets.resize(n), ax.holds.resize(n), ax.near2.resize(n), ax.far2.resize(n);
      for (int q = 0; q < n; ++q) {
        const double w_lo = std::max(e[q], c.world_bounds.min[k]), w_hi = std::min(e[q + 1], c.world_bounds.max[k]);
        ax.meets[q] = w_lo <= w_hi;
        ax.holds[q] = e[q] >= c.world_bounds.min[k] && e[q + 1] <= c.world_bounds.max[k];
        double lo = c.to_local_linear(k, k) * w_lo + c.to_local_offset[k] - c.a[k];
        double hi = c.to_local_linear(k, k) * w_hi + c.to_local_offset[k] - c.a[k];
        if (lo > hi) std::swap(lo, hi);
        const double gap = lo > 0 ? lo : (hi < 0 ? -hi : 0.0), reach = std::max(-lo, hi);
        ax.near2[q] = gap * gap, ax.far2[q] = reach * reach;
      }
    }
    detail::with_kernel(c, [&](auto kernel) {
      for (int k = 0; k < nc; ++k) {
        if (!axes[2].meets[k]) continue;
        for (int j = 0; j < nb; ++j) {
          if (!axes[1].meets[j]) continue;
          for (int i = 0; i < na; ++i) {
            if (!axes[0].meets[i]) continue;
            const double near2 = axes[0].near2[i] + axes[1].near2[j] + axes[2].near2[k];
            const double far2 = axes[0].far2[i] + axes[1].far2[j] + axes[2].far2[k];
            const bool whole = axes[0].holds[i] && axes[1].holds[j] && axes[2].holds[k];
            const ValueRange p = detail::point_range<decltype(kernel)::value>(c, near2 * c.inv_r2, far2 * c.inv_r2, whole);
            ValueRange& r = out[i + na * (j + nb * k)];
            r.lo += p.lo, r.hi += p.hi;
          }
        }
      }
    });
  }
  for (ValueRange& r : out) r = detail::padded(r.lo, r.hi);
}

double FieldWindow::value(const Vec3& x) const {
  const Field::Impl& f = *field_->impl_;
  if (!box_.contains(x)) return field_->value(x);
  if (!f.flat_blend) return f.value_live(f.root, x, scratch_->live);
  double sum = 0;
  for (int i : prims_) sum += f.prims[i].value(x);
  return sum;
}

FieldSample FieldWindow::sample(const Vec3& x) const {
  const Field::Impl& f = *field_->impl_;
  if (!box_.contains(x)) return field_->sample(x);
  if (!f.flat_blend) return f.sample_live(f.root, x, scratch_->live);
  FieldSample s;
  for (int i : prims_) {
    const FieldSample p = f.prims[i].sample(x);
    s.value += p.value;
    s.gradient += p.gradient;
  }
  return s;
}

void FieldWindow::values(std::span<const Vec3> points, std::span<double> out) const {
  const Field::Impl& f = *field_->impl_;
  Chunk& ch = scratch_->chunk;
  for (std::size_t first = 0; first < points.size(); first += kChunk) {
    ch.load(points, first);
    evaluate_chunk<false>(f, *scratch_, prims_, ch);
    for (int k = 0; k < ch.n; ++k)
      out[first + k] = box_.contains(points[first + k]) ? ch.v[k] : field_->value(points[first + k]);
  }
}

void FieldWindow::samples(std::span<const Vec3> points, std::span<FieldSample> out) const {
  const Field::Impl& f = *field_->impl_;
  Chunk& ch = scratch_->chunk;
  for (std::size_t first = 0; first < points.size(); first += kChunk) {
    ch.load(points, first);
    evaluate_chunk<true>(f, *scratch_, prims_, ch);
    for (int k = 0; k < ch.n; ++k) {
      const Vec3& p = points[first + k];
      out[first + k] = box_.contains(p) ? FieldSample{ch.v[k], Vec3(ch.gx[k], ch.gy[k], ch.gz[k])} : field_->sample(p);
    }
  }
}

long long FieldWindow::project(std::span<Vec3> points, int steps, double tolerance, std::span<FieldSample> start,
                              std::span<FieldSample> end) const {
  const Field::Impl& f = *field_->impl_;
  const double iso = field_->iso();
  long long evaluations = 0;
  // Chunk by chunk; each round evaluates the points still moving, gathered together.
  Chunk& ch = scratch_->chunk;
  std::array<int, kChunk> moving;
  for (std::size_t first = 0; first < points.size(); first += kChunk) {
    const int n = static_cast<int>(std::min<std::size_t>(kChunk, points.size() - first));
    int count = n;
    for (int k = 0; k < n; ++k) moving[k] = k;
    const bool want_end = !end.empty();
    for (int round = 0; count > 0 && (round < steps || (round == steps && want_end) || round == 0); ++round) {
      for (int m = 0; m < count; ++m) {
        const Vec3& p = points[first + moving[m]];
        ch.x[m] = p.x(), ch.y[m] = p.y(), ch.z[m] = p.z();
      }
      ch.n = count;
      evaluate_chunk<true>(f, *scratch_, prims_, ch);
      evaluations += count;
      int kept = 0;
      for (int m = 0; m < count; ++m) {
        const int k = moving[m];
        Vec3& p = points[first + k];
        const FieldSample s = box_.contains(p) ? FieldSample{ch.v[m], Vec3(ch.gx[m], ch.gy[m], ch.gz[m])} : field_->sample(p);
        if (round == 0 && !start.empty()) start[first + k] = s;
        if (want_end) end[first + k] = s;
        if (round < steps && detail::newton_step(s, iso, p, tolerance)) moving[kept++] = k;
      }
      count = kept;
    }
  }
  return evaluations;
}

namespace {

// The lattice a FieldWindow evaluates: coordinates per axis and the rows wanted.
struct Lattice {
  std::span<const double> xs, ys, zs;
  std::span<const LatticeRow> rows;
  int nx() const { return static_cast<int>(xs.size()); }
  int ny() const { return static_cast<int>(ys.size()); }
  int nz() const { return static_cast<int>(zs.size()); }
  std::size_t size() const { return xs.size() * ys.size() * zs.size(); }
  double* row_of(double* out, int j, int k) const { return out + static_cast<std::ptrdiff_t>(nx()) * (j + ny() * k); }
  // f(j, k, row, first sample of the row in the layout) for every non-empty row.
  template <class F>
  void for_rows(F&& f) const {
    for (int k = 0; k < nz(); ++k)
      for (int j = 0; j < ny(); ++j) {
        const LatticeRow r = rows[j + ny() * k];
        if (r.begin < r.end) f(j, k, r, static_cast<std::ptrdiff_t>(nx()) * (j + ny() * k));
      }
  }
  void zero(double* out) const {
    for_rows([&](int, int, LatticeRow r, std::ptrdiff_t at) { std::fill(out + at + r.begin, out + at + r.end, 0.0); });
  }
};

// A ring with L diagonal over the lattice's samples in [i0, i1) × [j0, j1) × [k0, k1). Its f is
// exactly 0 outside the ball |p − a| ≤ major + R and the slab |(p − a)·b| ≤ R (R = r √s_reach),
// since the distance to the circle is at least |p − a| − major and at least |(p − a)·b|. Along
// a row the two meet in one interval, so the row's ends outside either are skipped (with a
// margin over rounding); the kernel decides inside. ox, oy, oz: scratch for the per-axis
// local offsets from the centre.
template <Kernel K>
void add_ring_lattice(const CompiledPrimitive& c, const Lattice& l, double* out, std::array<int, 6> range,
                      std::vector<double>& ox, std::vector<double>& oy, std::vector<double>& oz) {
  const auto [i0, i1, j0, j1, k0, k1] = range;
  ox.resize(l.xs.size()), oy.resize(l.ys.size()), oz.resize(l.zs.size());
  for (int i = i0; i < i1; ++i) ox[i] = detail::local_coordinate(c, 0, l.xs[i], 0, 0) - c.a.x();
  for (int j = j0; j < j1; ++j) oy[j] = detail::local_coordinate(c, 1, 0, l.ys[j], 0) - c.a.y();
  for (int k = k0; k < k1; ++k) oz[k] = detail::local_coordinate(c, 2, 0, 0, l.zs[k]) - c.a.z();
  const double R = c.r * std::sqrt(c.s_reach);
  const double ball2 = (c.major + R) * (c.major + R) * (1 + 1e-9), slab = R * (1 + 1e-9);
  for (int k = k0; k < k1; ++k)
    for (int j = j0; j < j1; ++j) {
      const LatticeRow r = l.rows[j + l.ny() * k];
      int from = std::max(r.begin, i0), to = std::min(r.end, i1);
      const double yz2 = oy[j] * oy[j] + oz[k] * oz[k], h_yz = oy[j] * c.b.y() + oz[k] * c.b.z();
      const auto outside = [&](int i) { return ox[i] * ox[i] + yz2 > ball2 || std::abs(ox[i] * c.b.x() + h_yz) > slab; };
      while (from < to && outside(from)) ++from;
      while (to > from && outside(to - 1)) --to;
      double* __restrict o = l.row_of(out, j, k);
      const double y = l.ys[j], z = l.zs[k];
      for (int i = from; i < to; ++i) o[i] += detail::RingKernel<K>::value(c, l.xs[i], y, z);
    }
}

// Adds primitive c's f at the lattice's wanted samples inside its box to `out` (the others
// get nothing: f is 0 there). wx2, wy2, wz: scratch for the separable per-axis offsets.
template <Kernel K>
void add_primitive_lattice(const CompiledPrimitive& c, const Lattice& l, double* out, std::vector<double>& wx2v,
                           std::vector<double>& wy2v, std::vector<double>& wzv) {
  const std::span<const double> xs = l.xs, ys = l.ys, zs = l.zs;
  const auto [i0, i1] = index_range(xs, c.world_bounds.min.x(), c.world_bounds.max.x());
  const auto [j0, j1] = index_range(ys, c.world_bounds.min.y(), c.world_bounds.max.y());
  const auto [k0, k1] = index_range(zs, c.world_bounds.min.z(), c.world_bounds.max.z());
  if (i0 >= i1 || j0 >= j1 || k0 >= k1) return;
  if (c.form == CompiledPrimitive::Form::ring && c.diagonal)
    return add_ring_lattice<K>(c, l, out, {i0, i1, j0, j1, k0, k1}, wx2v, wy2v, wzv);
  const bool separable = detail::diagonal_point(c);
  if (separable) {  // the local coordinates per axis; off-diagonal terms are exact zeros
    wx2v.resize(xs.size()), wy2v.resize(ys.size()), wzv.resize(zs.size());
    for (int i = i0; i < i1; ++i) {
      const double w = detail::local_coordinate(c, 0, xs[i], 0, 0) - c.a.x();
      wx2v[i] = w * w;
    }
    for (int j = j0; j < j1; ++j) {
      const double w = detail::local_coordinate(c, 1, 0, ys[j], 0) - c.a.y();
      wy2v[j] = w * w;
    }
    for (int k = k0; k < k1; ++k) wzv[k] = detail::local_coordinate(c, 2, 0, 0, zs[k]) - c.a.z();
  }
  const double r2 = c.r2, reach2 = c.r2 * c.s_reach;
  for (int k = k0; k < k1; ++k)
    for (int j = j0; j < j1; ++j) {
      const LatticeRow r = l.rows[j + l.ny() * k];
      const int lo = std::max(r.begin, i0), hi = std::min(r.end, i1);
      if (lo >= hi) continue;
      double* __restrict o = l.row_of(out, j, k);
      if (separable) {
        const double wy2 = wy2v[j], wz = wzv[k];
        const double* __restrict wx2 = wx2v.data();
        // Only where the row passes through the ball s < s_reach is f non-zero: skip the ends
        // of the box's span where wx² exceeds what is left of r² s_reach by more than rounding
        // could explain (a conservative cut; the kernel below still decides).
        const double room = (reach2 - (wy2 + wz * wz)) + 1e-12 * reach2;
        if (room <= 0) continue;
        int from = lo, to = hi;
        while (from < to && wx2[from] > room) ++from;
        while (to > from && wx2[to - 1] > room) --to;
        for (int i = from; i < to; ++i) o[i] += detail::weighted_kernel<K>(c, std::fma(wz, wz, wx2[i] + wy2) / r2);  // s as wyvill_s
      } else {
        const double y = ys[j], z = zs[k];
        int from = lo, to = hi;
        // A rotated or sheared point: only where the row meets its world ball (f is 0 elsewhere).
        // Segments' rows are not cut: the capsule's range cost more than it saved (lattice of
        // bench_segments_64 331 → 228 M samples/s with it).
        if (c.kind == detail::SkeletonKind::point && !c.world_support.empty()) {
          const detail::WorldCapsule& ball = c.world_support.front();
          const double dy = y - ball.a.y(), dz = z - ball.a.z();
          const double room = ball.radius * ball.radius - (dy * dy + dz * dz);
          if (!(room > 0)) continue;
          const double half = std::sqrt(room);
          const auto [b, e] = index_range(xs.subspan(lo, hi - lo), ball.a.x() - half, ball.a.x() + half);
          from = lo + b, to = lo + e;
        }
        detail::with_form_kernels<K>(c, [&](auto kernels) {
          for (int i = from; i < to; ++i) o[i] += decltype(kernels)::value(c, xs[i], y, z);
        });
      }
    }
}
void add_primitive_lattice(const CompiledPrimitive& c, const Lattice& l, double* out, std::vector<double>& wx2v,
                           std::vector<double>& wy2v, std::vector<double>& wzv) {
  detail::with_kernel(c, [&](auto kernel) { add_primitive_lattice<decltype(kernel)::value>(c, l, out, wx2v, wy2v, wzv); });
}

}  // namespace

namespace {

// A tree, node by node over the whole lattice (children before parents): a blend adds its
// live children in order, primitives straight into its array; any other operator combines its
// children's arrays sample by sample with the scalar path's own combine. Dead children hold
// their zero_value, as in value_live, so the bits are value()'s.
void tree_lattice(const Field::Impl& f, FieldWindow::Scratch& s, int index, const Lattice& l, double* out) {
  const detail::CompiledNode& node = f.nodes[index];
  l.zero(out);
  if (node.kind == NodeKind::primitive) return add_primitive_lattice(f.prims[node.primitive], l, out, s.wx2, s.wy2, s.wz);
  const auto child_array = [&](int c) {  // a fresh array for child c, filled
    if (s.arrays_used == s.arrays.size()) s.arrays.emplace_back();
    std::vector<double>& a = s.arrays[s.arrays_used++];
    a.resize(l.size());
    tree_lattice(f, s, c, l, a.data());
    return a.data();
  };
  const std::size_t mark = s.arrays_used;
  if (node.kind == NodeKind::blend) {
    for (int c : node.children) {
      if (!s.live[c]) continue;
      const detail::CompiledNode& child = f.nodes[c];
      if (child.kind == NodeKind::primitive) {
        add_primitive_lattice(f.prims[child.primitive], l, out, s.wx2, s.wy2, s.wz);
        continue;
      }
      const double* a = child_array(c);
      l.for_rows([&](int, int, LatticeRow r, std::ptrdiff_t at) {
        for (int i = r.begin; i < r.end; ++i) out[at + i] += a[at + i];
      });
      s.arrays_used = mark;
    }
    return;
  }
  std::vector<const double*>& arrays = s.node_arrays;  // by child node: its array, or null (dead)
  arrays.resize(f.nodes.size());
  for (int c : node.children) arrays[c] = s.live[c] ? child_array(c) : nullptr;
  l.for_rows([&](int, int, LatticeRow r, std::ptrdiff_t at) {
    for (int i = r.begin; i < r.end; ++i)
      out[at + i] = f.combine(node, [&](int c) { return arrays[c] ? arrays[c][at + i] : f.zero_value[c]; });
  });
  s.arrays_used = mark;
}

}  // namespace

void FieldWindow::values_lattice(std::span<const double> xs, std::span<const double> ys, std::span<const double> zs,
                                 std::span<const LatticeRow> rows, std::span<double> out) const {
  const Field::Impl& f = *field_->impl_;
  const Lattice l{xs, ys, zs, rows};
  Scratch& s = *scratch_;
  if (!f.flat_blend) {
    if (!s.live[f.root]) return l.zero(out.data());
    s.arrays_used = 0;
    return tree_lattice(f, s, f.root, l, out.data());
  }
  l.zero(out.data());
  for (int p : prims_) add_primitive_lattice(f.prims[p], l, out.data(), s.wx2, s.wy2, s.wz);
}

// Field's own batch paths: a chunk of nearby points gathers its primitives once through the
// grid; scattered points (a gather much longer than a grid cell's list) go one by one.
namespace {

// A flat blend at `points` (a span of Vec3 or PointArrays), chunk by chunk: `scalar(k)`
// evaluates point k the plain way, `store(k, ch, m)` takes it from slot m of the evaluated chunk.
template <bool Grad, class Points, class Scalar, class Store>
void batch_flat(const Field::Impl& f, const Points& points, std::size_t count, Scalar&& scalar, Store&& store) {
  thread_local Chunk ch;
  thread_local std::vector<int> near;
  const std::size_t limit = f.batch_limit();
  for (std::size_t first = 0; first < count; first += kChunk) {
    ch.load(points, first);
    const Aabb box = ch.bounds();
    if (!f.near_enough(box) || (f.gather(box, near), near.size() > limit)) {  // scattered points
      for (int m = 0; m < ch.n; ++m) scalar(first + m);
      continue;
    }
    sum_primitives<Grad>(f.prims, near, ch, box);
    for (int m = 0; m < ch.n; ++m) store(first + m, ch, m);
  }
}

// A tree at `points`, chunk by chunk through a window over the chunk's box (the window's
// results are the plain bits); chunks whose window gathers many primitives go point by point.
template <class Scalar, class Batch>
void batch_tree(const Field& field, std::span<const Vec3> points, Scalar&& scalar, Batch&& batch) {
  thread_local FieldWindow window;
  const int limit = std::max(8, field.primitive_count() / 4);
  for (std::size_t first = 0; first < points.size(); first += kChunk) {
    const std::size_t n = std::min<std::size_t>(kChunk, points.size() - first);
    Aabb box;
    for (std::size_t m = 0; m < n; ++m) box.extend(points[first + m]);
    window.reset(field, box);
    if (window.gathered() <= limit) {
      batch(window, first, n);
      continue;
    }
    for (std::size_t k = first; k < first + n; ++k) scalar(k);
  }
}

}  // namespace

void Field::values(std::span<const Vec3> points, std::span<double> out) const {
  const auto scalar = [&](std::size_t k) { out[k] = value(points[k]); };
  if (!impl_->flat_blend) {
    return batch_tree(*this, points, scalar, [&](const FieldWindow& w, std::size_t first, std::size_t n) {
      w.values(points.subspan(first, n), out.subspan(first, n));
    });
  }
  batch_flat<false>(*impl_, points, points.size(), scalar, [&](std::size_t k, const Chunk& ch, int m) { out[k] = ch.v[m]; });
}

// Results are written in place, component by component: a FieldSample temporary copied in
// with 16-byte moves stalled on store forwarding (perf: ~6% of a particle batch).
void Field::samples(std::span<const Vec3> points, std::span<FieldSample> out) const {
  const auto scalar = [&](std::size_t k) { ::new (&out[k]) FieldSample(sample(points[k])); };
  if (!impl_->flat_blend) {
    return batch_tree(*this, points, scalar, [&](const FieldWindow& w, std::size_t first, std::size_t n) {
      w.samples(points.subspan(first, n), out.subspan(first, n));
    });
  }
  batch_flat<true>(*impl_, points, points.size(), scalar, [&](std::size_t k, const Chunk& ch, int m) {
    FieldSample& o = out[k];
    o.value = ch.v[m], o.gradient.x() = ch.gx[m], o.gradient.y() = ch.gy[m], o.gradient.z() = ch.gz[m];
  });
}

void Field::samples(PointArrays points, SampleArrays out) const {
  const auto put = [&](std::size_t k, const FieldSample& s) {
    out.value[k] = s.value, out.gx[k] = s.gradient.x(), out.gy[k] = s.gradient.y(), out.gz[k] = s.gradient.z();
  };
  const auto point = [&](std::size_t k) { return Vec3(points.x[k], points.y[k], points.z[k]); };
  if (!impl_->flat_blend) {  // trees: through the Vec3 form (its windows take Vec3 chunks)
    thread_local std::vector<Vec3> at;
    thread_local std::vector<FieldSample> got;
    at.resize(points.n), got.resize(points.n);
    for (std::size_t k = 0; k < points.n; ++k) at[k] = point(k);
    samples(at, got);
    for (std::size_t k = 0; k < points.n; ++k) put(k, got[k]);
    return;
  }
  // Scattered points go one by one from a Vec3 copy of the chunk made beforehand. A Vec3 built
  // just before each call made the tracer on bench_blobs_64 2.6% slower (66.0 against 64.3 ns
  // an evaluation, pinned runs), all of it in Field::sample: its loads of the fresh stores.
  thread_local std::array<Vec3, kChunk> at;
  std::size_t at_first = points.n;  // the chunk `at` holds
  const auto scalar = [&](std::size_t k) {
    if (k < at_first || k >= at_first + kChunk) {
      at_first = k;
      const std::size_t n = std::min<std::size_t>(kChunk, points.n - k);
      for (std::size_t m = 0; m < n; ++m) at[m] = point(k + m);
    }
    put(k, sample(at[k - at_first]));
  };
  batch_flat<true>(*impl_, points, points.n, scalar,
                   [&](std::size_t k, const Chunk& ch, int m) {
                     out.value[k] = ch.v[m], out.gx[k] = ch.gx[m], out.gy[k] = ch.gy[m], out.gz[k] = ch.gz[m];
                   });
}

}  // namespace blobtex

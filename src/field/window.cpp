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
};

// One wyvill point added at n points (restrict parameters: GCC then needs no alias checks).
template <bool Grad>
void add_wyvill_point(const CompiledPrimitive& c, int n, const double* __restrict x, const double* __restrict y,
                      const double* __restrict z, double* __restrict v, double* __restrict gx, double* __restrict gy,
                      double* __restrict gz) {
  for (int k = 0; k < n; ++k) {
    const bool in = detail::in_box(c.world_bounds, x[k], y[k], z[k]);
    if constexpr (Grad) {
      const detail::PointSample p = detail::wyvill_point_sample(c, x[k], y[k], z[k]);
      v[k] += in ? p.f : 0.0;
      gx[k] += in ? p.gx : 0.0;
      gy[k] += in ? p.gy : 0.0;
      gz[k] += in ? p.gz : 0.0;
    } else {
      const double f = detail::wyvill_point_value(c, x[k], y[k], z[k]);
      v[k] += in ? f : 0.0;
    }
  }
}

// Σ f_i (and ∇f_i with Grad) over `prims` at the chunk's points, in index order; a primitive
// adds exactly 0 where its box does not contain the point, as the scalar path skips it.
template <bool Grad>
void sum_primitives(const std::vector<CompiledPrimitive>& all, std::span<const int> prims, Chunk& ch) {
  const int n = ch.n;
  std::fill_n(ch.v.begin(), n, 0.0);
  if constexpr (Grad) std::fill_n(ch.gx.begin(), n, 0.0), std::fill_n(ch.gy.begin(), n, 0.0), std::fill_n(ch.gz.begin(), n, 0.0);
  Aabb box;  // of the chunk: primitives missing it add nothing
  for (int k = 0; k < n; ++k) box.extend(Vec3(ch.x[k], ch.y[k], ch.z[k]));
  for (int i : prims) {
    const CompiledPrimitive& c = all[i];
    if (!c.world_bounds.overlaps(box)) continue;
    if (c.wyvill_point) {
      add_wyvill_point<Grad>(c, n, ch.x.data(), ch.y.data(), ch.z.data(), ch.v.data(), ch.gx.data(), ch.gy.data(),
                             ch.gz.data());
      continue;
    }
    for (int k = 0; k < n; ++k) {
      if (!detail::in_box(c.world_bounds, ch.x[k], ch.y[k], ch.z[k])) continue;
      const Vec3 p(ch.x[k], ch.y[k], ch.z[k]);
      if constexpr (Grad) {
        const FieldSample s = c.sample(p);
        ch.v[k] += s.value, ch.gx[k] += s.gradient.x(), ch.gy[k] += s.gradient.y(), ch.gz[k] += s.gradient.z();
      } else {
        ch.v[k] += c.value(p);
      }
    }
  }
}

// First index in [0, n) with xs[i] ≥ lo, and one past the last with xs[i] ≤ hi (xs ascending).
std::pair<int, int> index_range(std::span<const double> xs, double lo, double hi) {
  const auto b = std::lower_bound(xs.begin(), xs.end(), lo);
  const auto e = std::upper_bound(b, xs.end(), hi);
  return {static_cast<int>(b - xs.begin()), static_cast<int>(e - xs.begin())};
}

}  // namespace

namespace detail {
double wyvill_point_value_at(const CompiledPrimitive& c, const Vec3& x) { return wyvill_point_value(c, x.x(), x.y(), x.z()); }
FieldSample wyvill_point_sample_at(const CompiledPrimitive& c, const Vec3& x) {
  const PointSample p = wyvill_point_sample(c, x.x(), x.y(), x.z());
  return {p.f, Vec3(p.gx, p.gy, p.gz)};
}
}  // namespace detail

struct FieldWindow::Scratch {
  Chunk chunk;
  std::vector<char> live;        // per node, for trees: has a gathered primitive below
  std::vector<double> wx2, wy2, wz;
  std::vector<int> outside;      // chunk points outside the box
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
  return f.range(f.root, [&](int i) { return detail::fast_range(f.prims[i], box); });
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
    if (!(c.wyvill_point && c.diagonal)) {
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
    const auto k_of = [](double s) { return s < 1 ? std::fma(s, std::fma(s, std::fma(s, -4.0 / 9, 17.0 / 9), -22.0 / 9), 1.0) : 0.0; };
    for (int k = 0; k < nc; ++k) {
      if (!axes[2].meets[k]) continue;
      for (int j = 0; j < nb; ++j) {
        if (!axes[1].meets[j]) continue;
        for (int i = 0; i < na; ++i) {
          if (!axes[0].meets[i]) continue;
          const double near2 = axes[0].near2[i] + axes[1].near2[j] + axes[2].near2[k];
          const double far2 = axes[0].far2[i] + axes[1].far2[j] + axes[2].far2[k];
          double lo = c.weight * k_of(far2 * c.inv_r2), hi = c.weight * k_of(near2 * c.inv_r2);
          if (lo > hi) std::swap(lo, hi);
          if (!(axes[0].holds[i] && axes[1].holds[j] && axes[2].holds[k])) lo = std::min(lo, 0.0), hi = std::max(hi, 0.0);
          ValueRange& r = out[i + na * (j + nb * k)];
          r.lo += lo - 1e-9 * (1 + std::abs(lo)), r.hi += hi + 1e-9 * (1 + std::abs(hi));
        }
      }
    }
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
  if (!f.flat_blend) {
    for (std::size_t k = 0; k < points.size(); ++k) out[k] = value(points[k]);
    return;
  }
  Chunk& ch = scratch_->chunk;
  for (std::size_t first = 0; first < points.size(); first += kChunk) {
    ch.load(points, first);
    sum_primitives<false>(f.prims, prims_, ch);
    for (int k = 0; k < ch.n; ++k)
      out[first + k] = box_.contains(points[first + k]) ? ch.v[k] : field_->value(points[first + k]);
  }
}

void FieldWindow::samples(std::span<const Vec3> points, std::span<FieldSample> out) const {
  const Field::Impl& f = *field_->impl_;
  if (!f.flat_blend) {
    for (std::size_t k = 0; k < points.size(); ++k) out[k] = sample(points[k]);
    return;
  }
  Chunk& ch = scratch_->chunk;
  for (std::size_t first = 0; first < points.size(); first += kChunk) {
    ch.load(points, first);
    sum_primitives<true>(f.prims, prims_, ch);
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
  if (!f.flat_blend) {
    for (std::size_t k = 0; k < points.size(); ++k) {
      Vec3& p = points[k];
      FieldSample s = sample(p);
      ++evaluations;
      if (!start.empty()) start[k] = s;
      for (int step = 0; step < steps; ++step) {
        if (!detail::newton_step(s, iso, p, tolerance)) break;
        if (step + 1 == steps && end.empty()) break;  // nobody needs F at the final point
        s = sample(p);
        ++evaluations;
      }
      if (!end.empty()) end[k] = s;
    }
    return evaluations;
  }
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
      sum_primitives<true>(f.prims, prims_, ch);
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

void FieldWindow::values_lattice(std::span<const double> xs, std::span<const double> ys, std::span<const double> zs,
                                 std::span<const LatticeRow> rows, std::span<double> out) const {
  const Field::Impl& f = *field_->impl_;
  const int nx = static_cast<int>(xs.size()), ny = static_cast<int>(ys.size()), nz = static_cast<int>(zs.size());
  const auto row_of = [&](int j, int k) { return out.data() + static_cast<std::ptrdiff_t>(nx) * (j + ny * k); };
  if (!f.flat_blend) {
    for (int k = 0; k < nz; ++k)
      for (int j = 0; j < ny; ++j) {
        const LatticeRow r = rows[j + ny * k];
        double* o = row_of(j, k);
        for (int i = r.begin; i < r.end; ++i) o[i] = value(Vec3(xs[i], ys[j], zs[k]));
      }
    return;
  }
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j) {
      const LatticeRow r = rows[j + ny * k];
      if (r.begin < r.end) std::fill(row_of(j, k) + r.begin, row_of(j, k) + r.end, 0.0);
    }
  Scratch& s = *scratch_;
  s.wx2.resize(nx), s.wy2.resize(ny), s.wz.resize(nz);
  for (int p : prims_) {
    const CompiledPrimitive& c = f.prims[p];
    const auto [i0, i1] = index_range(xs, c.world_bounds.min.x(), c.world_bounds.max.x());
    const auto [j0, j1] = index_range(ys, c.world_bounds.min.y(), c.world_bounds.max.y());
    const auto [k0, k1] = index_range(zs, c.world_bounds.min.z(), c.world_bounds.max.z());
    if (i0 >= i1 || j0 >= j1 || k0 >= k1) continue;
    const bool separable = c.wyvill_point && c.diagonal;
    if (separable) {  // the local coordinates per axis; off-diagonal terms are exact zeros
      for (int i = i0; i < i1; ++i) {
        const double w = detail::local_coordinate(c, 0, xs[i], 0, 0) - c.a.x();
        s.wx2[i] = w * w;
      }
      for (int j = j0; j < j1; ++j) {
        const double w = detail::local_coordinate(c, 1, 0, ys[j], 0) - c.a.y();
        s.wy2[j] = w * w;
      }
      for (int k = k0; k < k1; ++k) s.wz[k] = detail::local_coordinate(c, 2, 0, 0, zs[k]) - c.a.z();
    }
    const double r2 = c.r2, weight = c.weight;
    for (int k = k0; k < k1; ++k)
      for (int j = j0; j < j1; ++j) {
        const LatticeRow r = rows[j + ny * k];
        const int lo = std::max(r.begin, i0), hi = std::min(r.end, i1);
        if (lo >= hi) continue;
        double* __restrict o = row_of(j, k);
        if (separable) {
          const double wy2 = s.wy2[j], wz = s.wz[k];
          const double* __restrict wx2 = s.wx2.data();
          // Only where the row passes through the ball s < 1 is f non-zero: skip the ends of
          // the box's span where wx² exceeds what is left of r² by more than rounding could
          // explain (a conservative cut; the test s < 1 below still decides).
          const double room = (r2 - (wy2 + wz * wz)) + 1e-12 * r2;
          if (room <= 0) continue;
          int from = lo, to = hi;
          while (from < to && wx2[from] > room) ++from;
          while (to > from && wx2[to - 1] > room) --to;
          for (int i = from; i < to; ++i) {
            const double q = std::fma(wz, wz, wx2[i] + wy2) / r2;  // = wyvill_s
            const double f = detail::wyvill_of_s(q) * weight;
            o[i] += q < 1 ? f : 0.0;
          }
        } else if (c.wyvill_point) {
          const double y = ys[j], z = zs[k];
          for (int i = lo; i < hi; ++i) o[i] += detail::wyvill_point_value(c, xs[i], y, z);
        } else {
          for (int i = lo; i < hi; ++i) o[i] += c.value(Vec3(xs[i], ys[j], zs[k]));
        }
      }
  }
}

// Field's own batch paths: a chunk of nearby points gathers its primitives once through the
// grid; scattered points (a gather much longer than a grid cell's list) go one by one.
void Field::values(std::span<const Vec3> points, std::span<double> out) const {
  if (!impl_->flat_blend) {
    for (std::size_t k = 0; k < points.size(); ++k) out[k] = value(points[k]);
    return;
  }
  thread_local Chunk ch;
  thread_local std::vector<int> near;
  const std::size_t limit = impl_->batch_limit();
  for (std::size_t first = 0; first < points.size(); first += kChunk) {
    ch.load(points, first);
    Aabb box;
    for (int k = 0; k < ch.n; ++k) box.extend(points[first + k]);
    if (!impl_->near_enough(box) || (impl_->gather(box, near), near.size() > limit)) {  // scattered points
      for (int k = 0; k < ch.n; ++k) out[first + k] = value(points[first + k]);
      continue;
    }
    sum_primitives<false>(impl_->prims, near, ch);
    std::copy_n(ch.v.begin(), ch.n, out.begin() + first);
  }
}

void Field::samples(std::span<const Vec3> points, std::span<FieldSample> out) const {
  if (!impl_->flat_blend) {
    for (std::size_t k = 0; k < points.size(); ++k) out[k] = sample(points[k]);
    return;
  }
  thread_local Chunk ch;
  thread_local std::vector<int> near;
  const std::size_t limit = impl_->batch_limit();
  for (std::size_t first = 0; first < points.size(); first += kChunk) {
    ch.load(points, first);
    Aabb box;
    for (int k = 0; k < ch.n; ++k) box.extend(points[first + k]);
    if (!impl_->near_enough(box) || (impl_->gather(box, near), near.size() > limit)) {  // scattered points
      for (int k = 0; k < ch.n; ++k) out[first + k] = sample(points[first + k]);
      continue;
    }
    sum_primitives<true>(impl_->prims, near, ch);
    for (int k = 0; k < ch.n; ++k) out[first + k] = {ch.v[k], Vec3(ch.gx[k], ch.gy[k], ch.gz[k])};
  }
}

}  // namespace blobtex

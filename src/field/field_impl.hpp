// Private: Field::Impl, the compiled tree with its spatial index, shared by field.cpp and
// window.cpp (the batch paths).
#pragma once

#include "compiled.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace blobtex {

// A uniform grid over the field's bounds; each cell lists the primitives whose support box meets it.
// Used when the model is one blend of primitives, the common blobby case, so a point sums only
// the primitives that can be non-zero there.
struct PrimitiveGrid {
  Aabb box;
  Eigen::Vector3i cells = Eigen::Vector3i::Zero();
  Vec3 inv_cell = Vec3::Zero();
  std::vector<int> offsets;   // CSR: cell c lists items[offsets[c] .. offsets[c+1]), ascending
  std::vector<int> items;

  bool built() const { return !offsets.empty(); }
  int axis_cell(double x, int k) const {
    return std::clamp(static_cast<int>(std::floor((x - box.min[k]) * inv_cell[k])), 0, cells[k] - 1);
  }
  // Spelled out per axis: a loop filling an Eigen::Vector3i went through the stack, stored
  // lane by lane and read back (perf: the scalar field's hottest lines on scattered points).
  int cell_of(const Vec3& x) const {
    const auto axis = [&](int k) {
      return std::clamp(static_cast<int>((x[k] - box.min[k]) * inv_cell[k]), 0, cells[k] - 1);
    };
    const int cx = axis(0), cy = axis(1), cz = axis(2);
    return (cz * cells.y() + cy) * cells.x() + cx;
  }
};

// The operators whose value is one child's (DESIGN §2: α is one-hot there).
inline bool one_hot(NodeKind k) {
  return k == NodeKind::union_ || k == NodeKind::intersection || k == NodeKind::difference;
}

struct Field::Impl {
  std::vector<detail::CompiledPrimitive> prims;
  std::vector<detail::CompiledNode> nodes;  // children before parents
  int root = 0;
  double iso = 0.5;
  bool flat_blend = false;  // root is a blend of primitives (or one primitive)
  bool has_creases = false;
  bool has_one_hot = false;  // a union, intersection or difference: S may have sharp creases
  PrimitiveGrid grid;
  Aabb bounds;
  std::vector<int> prim_node;      // per primitive, its node
  std::vector<double> zero_value;  // each node's value where all its primitives are 0
  // Per node: the union of its primitives' support boxes (outside it the node is zero_value
  // with a zero gradient), and whether a one-hot operator lies below (held choices differ there).
  std::vector<Aabb> reach;
  std::vector<char> crease_below;
  // Trees: per node, its index in child_grids (a grid over a blend's children), or −1.
  std::vector<int> node_grid;
  std::vector<PrimitiveGrid> child_grids;

  int compile(const Node& node, const Affine& parent, double time);
  Aabb node_bounds(int index) const;
  void build_grid();
  void finish();

  // The primitives whose support box meets `box`, ascending (through the grid when built).
  void gather(const Aabb& box, std::vector<int>& out) const;
  // f(i) for each item of each grid cell the box meets (grid built): a primitive listed by
  // several of those cells comes once for each, in no particular order.
  template <class F>
  void for_cell_items(const Aabb& box, F&& f) const {
    if (box.empty() || !box.overlaps(grid.box)) return;
    Eigen::Vector3i lo, hi;
    for (int k = 0; k < 3; ++k) lo[k] = grid.axis_cell(box.min[k], k), hi[k] = grid.axis_cell(box.max[k], k);
    for (int z = lo.z(); z <= hi.z(); ++z)
      for (int y = lo.y(); y <= hi.y(); ++y)
        for (int x = lo.x(); x <= hi.x(); ++x) {
          const int c = (z * grid.cells.y() + y) * grid.cells.x() + x;
          for (int k = grid.offsets[c]; k < grid.offsets[c + 1]; ++k) f(grid.items[k]);
        }
  }
  // Whether a batch's box is small enough (a few grid cells) to gather for it at all.
  bool near_enough(const Aabb& box) const {
    if (!grid.built() || !box.overlaps(grid.box)) return true;
    long long cells = 1;
    for (int k = 0; k < 3; ++k) cells *= grid.axis_cell(box.max[k], k) - grid.axis_cell(box.min[k], k) + 1;
    return cells <= 8;
  }
  // Longest gather for which a batch beats point-by-point evaluation through the grid.
  std::size_t batch_limit() const {
    if (!grid.built()) return prims.size();
    return 4 * grid.items.size() / std::max<std::size_t>(1, grid.offsets.size() - 1) + 8;
  }

  // Σ f_i over the primitives near x (flat blend only). Sums in index order, like the plain loop,
  // so both paths give the same bits.
  template <class F>
  void for_candidates(const Vec3& x, F&& f) const {
    if (grid.built()) {
      if (!grid.box.contains(x)) return;
      const int c = grid.cell_of(x);
      for (int k = grid.offsets[c]; k < grid.offsets[c + 1]; ++k) f(grid.items[k]);
    } else {
      for (int i = 0; i < static_cast<int>(prims.size()); ++i) f(i);
    }
  }

  // An operator's value from its children's (child(c) gives child node c's value).
  template <class Child>
  double combine(const detail::CompiledNode& n, Child&& child) const {
    switch (n.kind) {
      case NodeKind::primitive: return 0;
      case NodeKind::blend: {
        double sum = 0;
        for (int c : n.children) sum += child(c);
        return sum;
      }
      case NodeKind::union_: {
        double best = child(n.children[0]);
        for (std::size_t k = 1; k < n.children.size(); ++k) best = std::max(best, child(n.children[k]));
        return best;
      }
      case NodeKind::intersection: {
        double best = child(n.children[0]);
        for (std::size_t k = 1; k < n.children.size(); ++k) best = std::min(best, child(n.children[k]));
        return best;
      }
      case NodeKind::difference: {
        const double fa = child(n.children[0]);
        if (n.children.size() == 1) return fa;
        double fb = child(n.children[1]);
        for (std::size_t k = 2; k < n.children.size(); ++k) fb = std::max(fb, child(n.children[k]));
        return std::min(fa, 2 * iso - fb);
      }
      case NodeKind::ricci: {
        detail::RicciSum sum{n.n};
        for (int c : n.children) sum.add(child(c));
        return sum.value();
      }
    }
    return 0;
  }

  template <class Child>
  FieldSample combine_sample(const detail::CompiledNode& n, Child&& child) const {
    switch (n.kind) {
      case NodeKind::primitive: return {};
      case NodeKind::blend: {
        FieldSample s;
        for (int c : n.children) {
          const FieldSample cs = child(c);
          s.value += cs.value;
          s.gradient += cs.gradient;
        }
        return s;
      }
      case NodeKind::union_:
      case NodeKind::intersection: {
        FieldSample best = child(n.children[0]);
        for (std::size_t k = 1; k < n.children.size(); ++k) {
          const FieldSample cs = child(n.children[k]);
          const bool better = n.kind == NodeKind::union_ ? cs.value > best.value : cs.value < best.value;
          if (better) best = cs;
        }
        return best;
      }
      case NodeKind::difference: {
        const FieldSample a = child(n.children[0]);
        if (n.children.size() == 1) return a;
        FieldSample b = child(n.children[1]);
        for (std::size_t k = 2; k < n.children.size(); ++k) {
          const FieldSample cs = child(n.children[k]);
          if (cs.value > b.value) b = cs;
        }
        if (a.value <= 2 * iso - b.value) return a;
        return {2 * iso - b.value, -b.gradient};
      }
      case NodeKind::ricci: {
        detail::RicciSum sum{n.n};
        for (int c : n.children) {
          const FieldSample cs = child(c);
          sum.add(cs.value, cs.gradient);
        }
        if (!(sum.m > 0)) return {};
        return {sum.value(), sum.gradient()};
      }
    }
    return {};
  }

  // The tree evaluated at x; a subtree none of whose supports contains x is not visited (its
  // primitives are all 0 there, so it is its zero_value, up to the sign of a zero).
  // A grid-indexed blend visits only the children listed for x's cell (ascending, so the sum
  // runs in child order; the others add zeros).
  double value(int index, const Vec3& x) const {
    const detail::CompiledNode& n = nodes[index];
    if (n.kind == NodeKind::primitive) return prims[n.primitive].value(x);
    if (!reach[index].contains(x)) return zero_value[index];
    if (const PrimitiveGrid* g = blend_grid(index)) {
      double sum = 0;
      const int c = g->cell_of(x);
      for (int k = g->offsets[c]; k < g->offsets[c + 1]; ++k) sum += value(n.children[g->items[k]], x);
      return sum;
    }
    return combine(n, [&](int c) { return value(c, x); });
  }
  FieldSample sample(int index, const Vec3& x) const {
    const detail::CompiledNode& n = nodes[index];
    if (n.kind == NodeKind::primitive) return prims[n.primitive].sample(x);
    if (!reach[index].contains(x)) return {zero_value[index], Vec3::Zero()};
    if (const PrimitiveGrid* g = blend_grid(index)) {
      FieldSample s;
      const int c = g->cell_of(x);
      for (int k = g->offsets[c]; k < g->offsets[c + 1]; ++k) {
        const FieldSample cs = sample(n.children[g->items[k]], x);
        s.value += cs.value;
        s.gradient += cs.gradient;
      }
      return s;
    }
    return combine_sample(n, [&](int c) { return sample(c, x); });
  }
  const PrimitiveGrid* blend_grid(int index) const {
    return node_grid.empty() || node_grid[index] < 0 ? nullptr : &child_grids[node_grid[index]];
  }
  // The same with only the nodes marked `live` evaluated; the others hold their zero_value
  // (exact where their primitives' boxes do not contain x).
  double value_live(int index, const Vec3& x, const std::vector<char>& live) const {
    if (!live[index]) return zero_value[index];
    const detail::CompiledNode& n = nodes[index];
    if (n.kind == NodeKind::primitive) return prims[n.primitive].value(x);
    return combine(n, [&](int c) { return value_live(c, x, live); });
  }
  FieldSample sample_live(int index, const Vec3& x, const std::vector<char>& live) const {
    if (!live[index]) return {zero_value[index], Vec3::Zero()};
    const detail::CompiledNode& n = nodes[index];
    if (n.kind == NodeKind::primitive) return prims[n.primitive].sample(x);
    return combine_sample(n, [&](int c) { return sample_live(c, x, live); });
  }

  // value_range composed through the tree; `prim_range(i)` gives primitive i's. With `live`
  // (a window's), dead nodes are exactly their zero_value over the window's box.
  template <class PrimRange>
  ValueRange range(int index, PrimRange&& prim_range, const std::vector<char>* live = nullptr) const;

  // value(index, x) with every node's value kept in `memo` (NaN: not yet), so that a walk down
  // nested one-hot operators evaluates each subtree once, not once per operator above it (which
  // was quadratic in the depth: seconds for a chain of 256 unions).
  double value_memo(int index, const Vec3& x, std::vector<double>& memo) const {
    double& m = memo[index];
    if (!std::isnan(m)) return m;
    const detail::CompiledNode& n = nodes[index];
    if (n.kind == NodeKind::primitive) m = prims[n.primitive].value(x);
    else if (!reach[index].contains(x)) m = zero_value[index];
    else if (const PrimitiveGrid* g = blend_grid(index)) {
      double sum = 0;
      const int c = g->cell_of(x);
      for (int k = g->offsets[c]; k < g->offsets[c + 1]; ++k) sum += value_memo(n.children[g->items[k]], x, memo);
      m = sum;
    } else {
      m = combine(n, [&](int c) { return value_memo(c, x, memo); });
    }
    return m;
  }
  std::vector<double> empty_memo() const { return std::vector<double>(nodes.size(), std::nan("")); }

  FieldSample sample_held(int index, const Vec3& x, std::span<const int> choices) const;
  void choose(int index, const Vec3& x, std::vector<int>& out, std::vector<double>& memo) const;
  int deciding_child(int index, const Vec3& x, std::vector<double>& memo) const;  // of a one-hot operator node
  std::uint64_t sheet(int index, const Vec3& x, std::uint64_t h, std::vector<double>& memo) const;
  void contribute(int index, const Vec3& x, double share, std::span<double> alpha) const;
};

namespace detail {
// Rounding slack added to composed bounds.
inline ValueRange padded(double lo, double hi) { return {lo - 1e-9 * (1 + std::abs(lo)), hi + 1e-9 * (1 + std::abs(hi))}; }
}  // namespace detail

template <class PrimRange>
ValueRange Field::Impl::range(int index, PrimRange&& prim_range, const std::vector<char>* live) const {
  const detail::CompiledNode& n = nodes[index];
  if (live && !(*live)[index]) return {zero_value[index], zero_value[index]};
  if (n.kind == NodeKind::primitive) return prim_range(n.primitive);
  if (n.children.empty()) return {0, 0};
  std::vector<ValueRange> r;
  r.reserve(n.children.size());
  for (int c : n.children) r.push_back(range(c, prim_range, live));
  double lo = r[0].lo, hi = r[0].hi;
  switch (n.kind) {
    case NodeKind::blend:
      for (std::size_t k = 1; k < r.size(); ++k) lo += r[k].lo, hi += r[k].hi;
      break;
    case NodeKind::union_:
      for (std::size_t k = 1; k < r.size(); ++k) lo = std::max(lo, r[k].lo), hi = std::max(hi, r[k].hi);
      break;
    case NodeKind::intersection:
      for (std::size_t k = 1; k < r.size(); ++k) lo = std::min(lo, r[k].lo), hi = std::min(hi, r[k].hi);
      break;
    case NodeKind::difference: {  // min(F_a, 2c − max of the others)
      if (r.size() == 1) break;
      double b_lo = r[1].lo, b_hi = r[1].hi;
      for (std::size_t k = 2; k < r.size(); ++k) b_lo = std::max(b_lo, r[k].lo), b_hi = std::max(b_hi, r[k].hi);
      lo = std::min(lo, 2 * iso - b_hi), hi = std::min(hi, 2 * iso - b_lo);
      break;
    }
    case NodeKind::ricci: {  // (Σ max(F, 0)^n)^(1/n) grows with every child
      if (!(n.n > 0)) return {-std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()};
      detail::RicciSum s_lo{n.n}, s_hi{n.n};
      for (const ValueRange& c : r) {
        s_lo.add(c.lo);
        s_hi.add(c.hi);
      }
      lo = s_lo.value(), hi = s_hi.value();
      break;
    }
    case NodeKind::primitive: break;
  }
  return detail::padded(lo, hi);
}

}  // namespace blobtex

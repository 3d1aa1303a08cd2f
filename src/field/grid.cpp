// The primitive grid, the spatial index of flat blends (and of big blends inside trees): per
// cell, the primitives that can be non-zero there, so that a point visits only those.
// fp-contract=off, as in field.cpp, where this code was written.
#pragma GCC optimize("fp-contract=off")

#include "field_impl.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

namespace blobtex {

using detail::CompiledNode;
using detail::CompiledPrimitive;

// At most this many (primitive, cell) entries in a primitive index: 128 MiB of ints.
constexpr long long kMaxIndexPairs = 1LL << 25;

// A grid over `bounds` listing, per cell, the boxes (by position, ascending) that meet it; about
// 9 cells per axis per cube root of the count (at most 48). Empty (not built) for fewer than 8
// boxes. A box may also be left out of cells it meets but where its primitive is exactly zero:
// `gap2(i, axis, lo, hi)` is a squared distance along one axis from primitive i's support centre
// to the slab [lo, hi], and the cell is dropped when the three sum to `reach2(i)` or more
// (separable, so the test is three additions per cell). Box i is also left out of the cells
// whose centre lies farther than half a cell's diagonal from `prims[i]`'s world_support, if
// given: row by row, the centres within reach form an interval (capsule_row).
template <class Gap2, class Reach2>
static PrimitiveGrid index_boxes(const std::vector<Aabb>& boxes, const Aabb& bounds, Gap2&& gap2, Reach2&& reach2,
                                 const std::vector<CompiledPrimitive>* prims = nullptr) {
  PrimitiveGrid grid;
  const int count = static_cast<int>(boxes.size());
  if (count < 8 || bounds.empty()) return grid;
  grid.box = bounds;
  const int per_axis = std::clamp(static_cast<int>(std::ceil(9 * std::cbrt(count))), 2, 48);
  const double h = bounds.size().maxCoeff() / per_axis;
  for (int k = 0; k < 3; ++k) {
    grid.cells[k] = std::max(1, static_cast<int>(std::ceil(bounds.size()[k] / h)));
    grid.inv_cell[k] = grid.cells[k] / std::max(bounds.size()[k], 1e-300);
  }
  const int total = grid.cells.prod();
  // Two passes over the (box, cell) pairs, counting then filling, straight into the CSR arrays.
  std::array<std::vector<double>, 3> gaps;
  // The cells' centres along each axis, and half their diagonal, padded for the rounding of the
  // index's point-to-cell mapping: what `near` looks at.
  std::array<std::vector<double>, 3> centres;
  Vec3 padded = Vec3::Zero();
  for (int k = 0; k < 3; ++k) {
    padded[k] = 1 / grid.inv_cell[k] + 2e-6 / grid.inv_cell[k];
    for (int c = 0; c < grid.cells[k]; ++c) centres[k].push_back(bounds.min[k] + (c + 0.5) / grid.inv_cell[k]);
  }
  const double half_diagonal = 0.5 * padded.norm();
  const auto for_pairs = [&](auto&& f) {
    for (int i = 0; i < count; ++i) {
      const Aabb& b = boxes[i];
      if (b.empty()) continue;
      Eigen::Vector3i lo, hi;
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::clamp(static_cast<int>(std::floor((b.min[k] - bounds.min[k]) * grid.inv_cell[k])), 0, grid.cells[k] - 1);
        hi[k] = std::clamp(static_cast<int>(std::floor((b.max[k] - bounds.min[k]) * grid.inv_cell[k])), 0, grid.cells[k] - 1);
        // The cells' slabs as the index maps points to them, padded for that mapping's rounding.
        const double pad = 1e-6 / grid.inv_cell[k];
        gaps[k].resize(hi[k] - lo[k] + 1);
        for (int c = lo[k]; c <= hi[k]; ++c)
          gaps[k][c - lo[k]] = gap2(i, k, bounds.min[k] + c / grid.inv_cell[k] - pad, bounds.min[k] + (c + 1) / grid.inv_cell[k] + pad);
      }
      const double limit = reach2(i);
      const std::vector<detail::WorldCapsule>* support =
          prims && !(*prims)[i].world_support.empty() ? &(*prims)[i].world_support : nullptr;
      for (int z = lo.z(); z <= hi.z(); ++z)
        for (int y = lo.y(); y <= hi.y(); ++y) {
          const double yz = gaps[2][z - lo.z()] + gaps[1][y - lo.y()];
          if (!(yz < limit)) continue;
          double x0 = -std::numeric_limits<double>::infinity(), x1 = -x0;
          if (support && !detail::support_row(*support, half_diagonal, centres[1][y], centres[2][z], x0, x1)) continue;
          for (int x = lo.x(); x <= hi.x(); ++x)
            if (yz + gaps[0][x - lo.x()] < limit && centres[0][x] >= x0 && centres[0][x] <= x1)
              f((z * grid.cells.y() + y) * grid.cells.x() + x, i);
        }
    }
  };
  // Boxes that overlap nearly everywhere (thousands of coincident primitives) would make the
  // index larger than the field it serves, and its int offsets overflow: no index then, and the
  // field visits every primitive, as it must anyway.
  long long pairs = 0;  // at most: every cell of each box's range
  for (const Aabb& b : boxes) {
    if (b.empty()) continue;
    long long cells = 1;
    for (int k = 0; k < 3; ++k) {
      const int lo = std::clamp(static_cast<int>(std::floor((b.min[k] - bounds.min[k]) * grid.inv_cell[k])), 0, grid.cells[k] - 1);
      const int hi = std::clamp(static_cast<int>(std::floor((b.max[k] - bounds.min[k]) * grid.inv_cell[k])), 0, grid.cells[k] - 1);
      cells *= hi - lo + 1;
    }
    pairs += cells;
  }
  if (pairs > kMaxIndexPairs) return PrimitiveGrid{};
  grid.offsets.assign(total + 1, 0);
  for_pairs([&](int c, int) { ++grid.offsets[c + 1]; });
  for (int c = 0; c < total; ++c) grid.offsets[c + 1] += grid.offsets[c];
  grid.items.resize(grid.offsets[total]);
  std::vector<int> fill(grid.offsets.begin(), grid.offsets.end() - 1);
  for_pairs([&](int c, int i) { grid.items[fill[c]++] = i; });  // boxes in ascending order per cell
  return grid;
}

// A point with L diagonal is exactly zero (value and gradient) outside its ball, an
// axis-aligned ellipsoid: the squared local distance from its centre to the world slab
// [lo, hi] along axis k (infinite where the slab misses its box). Skipping an exact zero leaves
// every sum's bits as they were. Other primitives: gap 0, their boxes decide.
static double support_gap2(const CompiledPrimitive& c, int k, double lo, double hi) {
  if (!detail::diagonal_point(c)) return 0;
  const double w_lo = std::max(lo, c.world_bounds.min[k]), w_hi = std::min(hi, c.world_bounds.max[k]);
  if (!(w_lo <= w_hi)) return std::numeric_limits<double>::infinity();
  const double gap = detail::local_axis_span(c, k, w_lo, w_hi).gap;
  return gap * gap;
}

static double support_reach2(const CompiledPrimitive& c) {
  return detail::diagonal_point(c) ? (1 + 1e-6) * c.r2 * c.s_reach : std::numeric_limits<double>::infinity();  // margin over s's rounding
}

void Field::Impl::build_grid() {
  if (flat_blend) {
    std::vector<Aabb> boxes;
    for (const CompiledPrimitive& p : prims) boxes.push_back(p.world_bounds);
    grid = index_boxes(
        boxes, bounds, [&](int i, int k, double lo, double hi) { return support_gap2(prims[i], k, lo, hi); },
        [&](int i) { return support_reach2(prims[i]); }, &prims);
    return;
  }
  // A tree: each blend with many children gets a grid over its children's reach, so that a
  // point visits only the children that can be non-zero there.
  node_grid.assign(nodes.size(), -1);
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const CompiledNode& n = nodes[i];
    if (n.kind != NodeKind::blend || n.children.size() < 8) continue;
    // Skipping a child adds its zero_value, which must then be an exact 0.
    if (!std::all_of(n.children.begin(), n.children.end(), [&](int c) { return zero_value[c] == 0; })) continue;
    std::vector<Aabb> boxes;
    for (int c : n.children) boxes.push_back(reach[c]);
    PrimitiveGrid g = index_boxes(
        boxes, reach[i], [](int, int, double, double) { return 0.0; },
        [](int) { return std::numeric_limits<double>::infinity(); });
    if (!g.built()) continue;
    node_grid[i] = static_cast<int>(child_grids.size());
    child_grids.push_back(std::move(g));
  }
}

void Field::Impl::gather(const Aabb& box, std::vector<int>& out) const {
  out.clear();
  if (box.empty()) return;
  const int count = static_cast<int>(prims.size());
  const auto scan_all = [&] {
    for (int i = 0; i < count; ++i)
      if (prims[i].world_bounds.overlaps(box)) out.push_back(i);
  };
  if (!grid.built()) return scan_all();
  if (!box.overlaps(grid.box)) return;
  Eigen::Vector3i lo, hi;
  for (int k = 0; k < 3; ++k) lo[k] = grid.axis_cell(box.min[k], k), hi[k] = grid.axis_cell(box.max[k], k);
  // A box over many cells would visit each primitive several times: one pass over all is less.
  const long long cells = static_cast<long long>(hi.x() - lo.x() + 1) * (hi.y() - lo.y() + 1) * (hi.z() - lo.z() + 1);
  if (cells * static_cast<long long>(grid.items.size()) > static_cast<long long>(count) * static_cast<long long>(grid.offsets.size() - 1))
    return scan_all();
  for (int z = lo.z(); z <= hi.z(); ++z)
    for (int y = lo.y(); y <= hi.y(); ++y)
      for (int x = lo.x(); x <= hi.x(); ++x) {
        const int c = (z * grid.cells.y() + y) * grid.cells.x() + x;
        for (int k = grid.offsets[c]; k < grid.offsets[c + 1]; ++k)
          if (prims[grid.items[k]].world_bounds.overlaps(box)) out.push_back(grid.items[k]);
      }
  if (lo != hi) {
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
  }
}

}  // namespace blobtex

// Cutting a mesh into charts: the pieces of a baked atlas (packing.cpp lays them out).
#include "charts.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>

namespace blobtex::atlas_detail {

namespace {

// A triangle may sit in a chart of direction d only if its normal is within ~69° of d
// (cos ≥ 0.35): the projection then keeps at least that share of its width across.
constexpr double kMinCos = 0.35;
// Islands of fewer triangles than this join a larger neighbour when their normals allow it:
// every chart costs a gutter, and the seams between charts are where coarse mip levels blur.
constexpr std::size_t kSmallIsland = 24;

const std::array<Vec3, 6> kAxes = {Vec3(1, 0, 0), Vec3(-1, 0, 0), Vec3(0, 1, 0),
                                   Vec3(0, -1, 0), Vec3(0, 0, 1),  Vec3(0, 0, -1)};

struct Topology {
  std::vector<Vec3> normal;                // unit; zero for a degenerate triangle
  std::vector<std::array<int, 3>> across;  // the neighbour over edge (k, k+1); −1 at a boundary or non-manifold edge
};

Topology topology(const TriangleMesh& m) {
  const std::size_t nt = m.triangles.size();
  Topology out;
  out.normal.resize(nt);
  out.across.assign(nt, {-1, -1, -1});
  struct Side {
    std::uint64_t key;
    int triangle, edge;
  };
  std::vector<Side> sides;
  sides.reserve(3 * nt);
  for (std::size_t t = 0; t < nt; ++t) {
    const Eigen::Vector3i& tri = m.triangles[t];
    const Vec3 n = (m.positions[size_t(tri[1])] - m.positions[size_t(tri[0])])
                       .cross(m.positions[size_t(tri[2])] - m.positions[size_t(tri[0])]);
    const double len = n.norm();
    out.normal[t] = len > 0 ? Vec3(n / len) : Vec3::Zero();
    for (int k = 0; k < 3; ++k) {
      const auto a = std::uint32_t(tri[k]), b = std::uint32_t(tri[(k + 1) % 3]);
      sides.push_back({(std::uint64_t(std::min(a, b)) << 32) | std::max(a, b), int(t), k});
    }
  }
  std::sort(sides.begin(), sides.end(), [](const Side& x, const Side& y) {
    return x.key != y.key ? x.key < y.key : x.triangle < y.triangle;
  });
  for (std::size_t i = 0; i < sides.size();) {
    std::size_t j = i;
    while (j < sides.size() && sides[j].key == sides[i].key) ++j;
    if (j - i == 2 && sides[i].triangle != sides[i + 1].triangle) {
      out.across[size_t(sides[i].triangle)][size_t(sides[i].edge)] = sides[i + 1].triangle;
      out.across[size_t(sides[i + 1].triangle)][size_t(sides[i + 1].edge)] = sides[i].triangle;
    }
    i = j;
  }
  return out;
}

int nearest_axis(const Vec3& n) {
  int best = 0;
  for (int k = 1; k < 6; ++k)
    if (n.dot(kAxes[size_t(k)]) > n.dot(kAxes[size_t(best)])) best = k;
  return best;
}

// Whether a triangle of normal n may be projected along direction `axis` (a degenerate one may).
bool fits(const Vec3& n, int axis) { return n.isZero() || n.dot(kAxes[size_t(axis)]) >= kMinCos; }

// A triangle whose direction two of its three neighbours do not share takes theirs, when its
// normal fits it: this straightens the jagged borders where the nearest axis changes.
void smooth_labels(const Topology& topo, std::vector<int>& label) {
  for (int pass = 0; pass < 4; ++pass) {
    std::vector<int> next = label;
    bool changed = false;
    for (std::size_t t = 0; t < label.size(); ++t) {
      const auto& nb = topo.across[t];
      for (int k = 0; k < 3; ++k) {
        if (nb[size_t(k)] < 0) continue;
        const int l = label[size_t(nb[size_t(k)])];
        if (l == label[t]) continue;
        const int agree = int(nb[0] >= 0 && label[size_t(nb[0])] == l) + int(nb[1] >= 0 && label[size_t(nb[1])] == l) +
                          int(nb[2] >= 0 && label[size_t(nb[2])] == l);
        if (agree >= 2 && fits(topo.normal[t], l)) {
          next[t] = l;
          changed = true;
          break;
        }
      }
    }
    label.swap(next);
    if (!changed) break;
  }
}

// Connected pieces of triangles that share a label, numbered in the order of their lowest
// triangle.
std::vector<int> components(const Topology& topo, const std::vector<int>& label, int& count) {
  const std::size_t nt = label.size();
  std::vector<int> comp(nt, -1), stack;
  count = 0;
  for (std::size_t s = 0; s < nt; ++s) {
    if (comp[s] >= 0) continue;
    comp[s] = count;
    stack.assign(1, int(s));
    while (!stack.empty()) {
      const int t = stack.back();
      stack.pop_back();
      for (const int u : topo.across[size_t(t)])
        if (u >= 0 && comp[size_t(u)] < 0 && label[size_t(u)] == label[size_t(t)]) {
          comp[size_t(u)] = count;
          stack.push_back(u);
        }
    }
    ++count;
  }
  return comp;
}

// Small islands take the direction of the large neighbouring piece they share most edges with,
// when all their normals fit it (large pieces stay, so that no two islands swap).
void merge_islands(const Topology& topo, std::vector<int>& label) {
  for (int round = 0; round < 2; ++round) {
    int count = 0;
    const std::vector<int> comp = components(topo, label, count);
    std::vector<std::vector<int>> members(static_cast<std::size_t>(count));
    for (std::size_t t = 0; t < comp.size(); ++t) members[size_t(comp[t])].push_back(int(t));
    bool changed = false;
    for (const auto& island : members) {
      if (island.size() >= kSmallIsland) continue;
      std::array<int, 6> edges{};
      for (const int t : island)
        for (const int u : topo.across[size_t(t)])
          if (u >= 0 && members[size_t(comp[size_t(u)])].size() >= kSmallIsland) ++edges[size_t(label[size_t(u)])];
      int best = -1;
      for (int l = 0; l < 6; ++l)
        if (edges[size_t(l)] > 0 && (best < 0 || edges[size_t(l)] > edges[size_t(best)]) &&
            std::all_of(island.begin(), island.end(), [&](int t) { return fits(topo.normal[size_t(t)], l); }))
          best = l;
      if (best < 0) continue;
      for (const int t : island) label[size_t(t)] = best;
      changed = true;
    }
    if (!changed) break;
  }
}

// The chart's plane: perpendicular to its triangles' mean normal when all of them fit that
// direction, else to its axis; u is the world axis least along the normal, made perpendicular.
void set_projection(const TriangleMesh& m, const Topology& topo, int axis, Chart& c) {
  Vec3 mean = Vec3::Zero();
  for (const int t : c.triangles) {
    const Eigen::Vector3i& tri = m.triangles[size_t(t)];
    mean += (m.positions[size_t(tri[1])] - m.positions[size_t(tri[0])])
                .cross(m.positions[size_t(tri[2])] - m.positions[size_t(tri[0])]);
  }
  Vec3 n = kAxes[size_t(axis)];
  if (mean.norm() > 0) {
    const Vec3 candidate = mean.normalized();
    if (std::all_of(c.triangles.begin(), c.triangles.end(), [&](int t) {
          const Vec3& nt = topo.normal[size_t(t)];
          return nt.isZero() || nt.dot(candidate) >= kMinCos;
        }))
      n = candidate;
  }
  int k = 0;
  for (int j = 1; j < 3; ++j)
    if (std::abs(n[j]) < std::abs(n[k])) k = j;
  const Vec3 e = Vec3::Unit(k);
  c.u_axis = (e - e.dot(n) * n).normalized();
  c.v_axis = n.cross(c.u_axis);  // u × v = n: triangles facing n keep their orientation
  c.min = Vec2::Constant(std::numeric_limits<double>::infinity());
  c.max = -c.min;
  for (const int t : c.triangles)
    for (int j = 0; j < 3; ++j) {
      const Vec2 p = c.project(m.positions[size_t(m.triangles[size_t(t)][j])]);
      c.min = c.min.cwiseMin(p);
      c.max = c.max.cwiseMax(p);
    }
}

using Flat = std::array<Vec2, 3>;

// Whether two flat triangles share interior points: no edge direction of either separates them
// by more than eps (touching along an edge or at a corner is not overlapping).
bool interiors_overlap(const Flat& a, const Flat& b, double eps) {
  for (int side = 0; side < 2; ++side) {
    const Flat& p = side == 0 ? a : b;
    for (int k = 0; k < 3; ++k) {
      const Vec2 e = p[size_t((k + 1) % 3)] - p[size_t(k)];
      const double len = e.norm();
      if (!(len > 0)) continue;
      const Vec2 axis(-e.y() / len, e.x() / len);
      double lo_a = std::numeric_limits<double>::infinity(), hi_a = -lo_a, lo_b = lo_a, hi_b = -lo_a;
      for (int j = 0; j < 3; ++j) {
        const double x = axis.dot(a[size_t(j)]), y = axis.dot(b[size_t(j)]);
        lo_a = std::min(lo_a, x), hi_a = std::max(hi_a, x);
        lo_b = std::min(lo_b, y), hi_b = std::max(hi_b, y);
      }
      if (hi_a <= lo_b + eps || hi_b <= lo_a + eps) return false;
    }
  }
  return true;
}

// Whether the chart's projection covers some point twice (a fold of the surface over itself
// along the projection direction). Triangles are binned into a grid of about two triangles'
// size and compared within each bin.
bool overlaps_itself(const TriangleMesh& m, const Chart& c) {
  const std::size_t n = c.triangles.size();
  if (n < 2) return false;
  const Vec2 extent = c.max - c.min;
  const double scale = std::max(extent.x(), extent.y());
  if (!(scale > 0)) return false;
  const double eps = 1e-9 * scale;
  std::vector<Flat> flat(n);
  double area = 0;
  for (std::size_t i = 0; i < n; ++i) {
    for (int j = 0; j < 3; ++j) flat[i][size_t(j)] = c.project(m.positions[size_t(m.triangles[size_t(c.triangles[i])][j])]);
    const Vec2 e1 = flat[i][1] - flat[i][0], e2 = flat[i][2] - flat[i][0];
    area += std::abs(e1.x() * e2.y() - e1.y() * e2.x()) / 2;
  }
  const double cell = std::max(2 * std::sqrt(area / double(n)), scale / 1024);
  const int gx = int(extent.x() / cell) + 1, gy = int(extent.y() / cell) + 1;
  std::vector<std::pair<std::int64_t, int>> binned;
  for (std::size_t i = 0; i < n; ++i) {
    const Flat& f = flat[i];
    const Vec2 e1 = f[1] - f[0], e2 = f[2] - f[0];
    if (!(std::abs(e1.x() * e2.y() - e1.y() * e2.x()) > eps * eps)) continue;  // no interior to overlap
    Vec2 lo = f[0].cwiseMin(f[1]).cwiseMin(f[2]) - c.min, hi = f[0].cwiseMax(f[1]).cwiseMax(f[2]) - c.min;
    const int x0 = std::clamp(int(lo.x() / cell), 0, gx - 1), x1 = std::clamp(int(hi.x() / cell), 0, gx - 1);
    const int y0 = std::clamp(int(lo.y() / cell), 0, gy - 1), y1 = std::clamp(int(hi.y() / cell), 0, gy - 1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) binned.emplace_back(std::int64_t(y) * gx + x, int(i));
  }
  std::sort(binned.begin(), binned.end());
  for (std::size_t i = 0; i < binned.size();) {
    std::size_t j = i;
    while (j < binned.size() && binned[j].first == binned[i].first) ++j;
    for (std::size_t a = i; a < j; ++a)
      for (std::size_t b = a + 1; b < j; ++b)
        if (interiors_overlap(flat[size_t(binned[a].second)], flat[size_t(binned[b].second)], eps)) return true;
    i = j;
  }
  return false;
}

// Halves a chart across its longer projected side (by the triangles' centroids) and returns the
// connected pieces of each half.
std::vector<Chart> split(const TriangleMesh& m, const Topology& topo, const Chart& c, std::vector<int>& mark,
                         int& stamp) {
  const int along = (c.max.x() - c.min.x()) >= (c.max.y() - c.min.y()) ? 0 : 1;
  std::vector<std::pair<double, int>> keyed;
  keyed.reserve(c.triangles.size());
  for (const int t : c.triangles) {
    const Eigen::Vector3i& tri = m.triangles[size_t(t)];
    const Vec3 centroid = (m.positions[size_t(tri[0])] + m.positions[size_t(tri[1])] + m.positions[size_t(tri[2])]) / 3;
    keyed.emplace_back(c.project(centroid)[along], t);
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<Chart> pieces;
  const std::size_t half = keyed.size() / 2;
  for (int h = 0; h < 2; ++h) {
    const int id = ++stamp;  // mark[t] == id: t is in this half and not yet in a piece
    for (std::size_t i = h == 0 ? 0 : half; i < (h == 0 ? half : keyed.size()); ++i) mark[size_t(keyed[i].second)] = id;
    std::vector<int> stack;
    for (std::size_t i = h == 0 ? 0 : half; i < (h == 0 ? half : keyed.size()); ++i) {
      const int s = keyed[i].second;
      if (mark[size_t(s)] != id) continue;
      Chart piece;
      mark[size_t(s)] = 0;
      stack.assign(1, s);
      while (!stack.empty()) {
        const int t = stack.back();
        stack.pop_back();
        piece.triangles.push_back(t);
        for (const int u : topo.across[size_t(t)])
          if (u >= 0 && mark[size_t(u)] == id) {
            mark[size_t(u)] = 0;
            stack.push_back(u);
          }
      }
      std::sort(piece.triangles.begin(), piece.triangles.end());
      pieces.push_back(std::move(piece));
    }
  }
  return pieces;
}

}  // namespace

std::vector<Chart> make_charts(const TriangleMesh& m) {
  const Topology topo = topology(m);
  const std::size_t nt = m.triangles.size();
  std::vector<int> label(nt);
  for (std::size_t t = 0; t < nt; ++t) label[t] = nearest_axis(topo.normal[t]);
  smooth_labels(topo, label);
  merge_islands(topo, label);
  int count = 0;
  const std::vector<int> comp = components(topo, label, count);
  std::vector<Chart> pending(static_cast<std::size_t>(count)), charts;
  std::vector<int> axis(static_cast<std::size_t>(count));
  for (std::size_t t = 0; t < nt; ++t) {
    pending[size_t(comp[t])].triangles.push_back(int(t));
    axis[size_t(comp[t])] = label[t];
  }
  std::vector<int> mark(nt, 0);
  int stamp = 0;
  for (std::size_t i = 0; i < pending.size(); ++i) {
    std::vector<std::pair<Chart, int>> work{{std::move(pending[i]), axis[i]}};
    while (!work.empty()) {
      auto [c, a] = std::move(work.back());
      work.pop_back();
      set_projection(m, topo, a, c);
      if (!overlaps_itself(m, c)) {
        charts.push_back(std::move(c));
        continue;
      }
      for (Chart& piece : split(m, topo, c, mark, stamp)) work.emplace_back(std::move(piece), a);
    }
  }
  return charts;
}

}  // namespace blobtex::atlas_detail

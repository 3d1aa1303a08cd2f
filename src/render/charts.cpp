// Cutting a mesh into charts and packing their rectangles: the layout of a baked atlas.
#include "charts.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>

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

int round_up4(double x) { return 4 * int(std::ceil(x / 4 - 1e-9)); }

// A packing of the charts' rectangles: where each goes and whether it is turned by a quarter.
struct Layout {
  long long width = 0, height = 0;  // used (64 bits: trial densities may overshoot far)
  std::vector<Placement> at;        // valid when width and height fit an image
  std::vector<char> turned;
};

// Rectangles of `size` (multiples of 4) packed bottom-left on a skyline `row` texels wide,
// largest side first: each goes, upright or turned, where its top ends lowest (then leftmost).
Layout skyline(const std::vector<std::array<int, 2>>& size, long long row) {
  const std::size_t n = size.size();
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    const auto& p = size[size_t(a)];
    const auto& q = size[size_t(b)];
    const int pa = std::max(p[0], p[1]), qa = std::max(q[0], q[1]);
    return pa != qa ? pa > qa : std::min(p[0], p[1]) > std::min(q[0], q[1]);
  });
  struct Segment {
    long long x, y, w;
  };
  std::vector<Segment> sky{{0, 0, row}};
  Layout out;
  out.at.resize(n);
  out.turned.assign(n, 0);
  for (const int c : order) {
    long long best_top = std::numeric_limits<long long>::max(), best_x = 0, best_y = 0;
    int best_turn = -1;
    for (int turn = 0; turn < 2; ++turn) {
      const long long w = size[size_t(c)][turn], h = size[size_t(c)][1 - turn];
      for (std::size_t i = 0; i < sky.size() && sky[i].x + w <= row; ++i) {
        long long y = 0;
        for (std::size_t j = i; j < sky.size() && sky[j].x < sky[i].x + w; ++j) y = std::max(y, sky[j].y);
        if (y + h < best_top || (y + h == best_top && sky[i].x < best_x))
          best_top = y + h, best_x = sky[i].x, best_y = y, best_turn = turn;
      }
    }
    if (best_turn < 0) {  // wider than the row either way
      out.width = out.height = std::numeric_limits<long long>::max() / 4;
      return out;
    }
    const long long w = size[size_t(c)][best_turn], h = size[size_t(c)][1 - best_turn];
    Placement& at = out.at[size_t(c)];
    at.x = int(std::min<long long>(best_x, 1 << 30)), at.y = int(std::min<long long>(best_y, 1 << 30));
    at.width = int(w), at.height = int(h);
    out.turned[size_t(c)] = char(best_turn);
    out.width = std::max(out.width, best_x + w);
    out.height = std::max(out.height, best_top);
    // The skyline: the new top over [x, x + w), what was there cut away.
    std::vector<Segment> next;
    next.reserve(sky.size() + 2);
    for (const Segment& g : sky) {
      if (g.x + g.w <= best_x || g.x >= best_x + w) {
        if (g.x >= best_x + w && (next.empty() || next.back().x + next.back().w <= best_x))
          next.push_back({best_x, best_top, w});
        next.push_back(g);
        continue;
      }
      if (g.x < best_x) next.push_back({g.x, g.y, best_x - g.x});
      if (next.empty() || next.back().x + next.back().w <= best_x) next.push_back({best_x, best_top, w});
      if (g.x + g.w > best_x + w) next.push_back({best_x + w, g.y, g.x + g.w - best_x - w});
    }
    if (next.empty() || next.back().x + next.back().w <= best_x) next.push_back({best_x, best_top, w});
    sky.clear();
    for (const Segment& g : next) {  // merge neighbours of one height
      if (!sky.empty() && sky.back().y == g.y && sky.back().x + sky.back().w == g.x) sky.back().w += g.w;
      else sky.push_back(g);
    }
  }
  return out;
}

// The charts' rectangles at `density`: the projection's extent and the gutter, rounded up to 4.
std::vector<std::array<int, 2>> rectangles(const std::vector<Chart>& charts, double density, int gutter) {
  std::vector<std::array<int, 2>> size(charts.size());
  for (std::size_t c = 0; c < charts.size(); ++c) {
    // Saturated far beyond the largest image, so that a density too high for it cannot overflow.
    const Vec2 e = ((charts[c].max - charts[c].min) * density).cwiseMin(double(1 << 24));
    size[c] = {round_up4(std::ceil(e.x()) + 2 * gutter), round_up4(std::ceil(e.y()) + 2 * gutter)};
  }
  return size;
}

// The squarest skyline packing of the rectangles, of a few row widths tried.
Layout squarest(const std::vector<std::array<int, 2>>& size) {
  double area = 0;
  int narrowest = 4;  // every rectangle fits a row this wide, turned or not
  for (const auto& r : size) {
    area += double(r[0]) * r[1];
    narrowest = std::max(narrowest, std::min(r[0], r[1]));
  }
  Layout best;
  double best_side = std::numeric_limits<double>::infinity();
  double row = std::max(double(narrowest), std::sqrt(area));
  for (int attempt = 0; attempt < 16; ++attempt, row *= 1.05) {
    Layout l = skyline(size, round_up4(std::min(row, 1e9)));
    const double side = double(std::max(l.width, l.height));
    if (side < best_side) best_side = side, best = std::move(l);
    if (best.height <= best.width) break;
  }
  return best;
}

double median_edge(const TriangleMesh& m) {
  std::vector<double> lengths;
  lengths.reserve(3 * m.triangles.size());
  for (const Eigen::Vector3i& tri : m.triangles)
    for (int k = 0; k < 3; ++k) lengths.push_back((m.positions[size_t(tri[k])] - m.positions[size_t(tri[(k + 1) % 3])]).norm());
  if (lengths.empty()) return 1;
  std::nth_element(lengths.begin(), lengths.begin() + std::ptrdiff_t(lengths.size() / 2), lengths.end());
  const double med = lengths[lengths.size() / 2];
  return med > 0 ? med : 1;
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

Packing pack_charts(const TriangleMesh& m, std::vector<Chart>& charts, const AtlasSettings& s) {
  const int largest = SceneLimits::max_texture_side;
  if (s.max_side < 16 || s.max_side > largest || s.gutter < 1 || s.gutter > 64 || !(s.min_edge_texels > 0) ||
      !(s.max_edge_texels >= s.min_edge_texels) || !(s.max_edge_texels <= largest))
    throw std::invalid_argument("bake_atlas: settings need max_side 16…" + std::to_string(largest) +
                                ", gutter 1…64 and 0 < min_edge_texels ≤ max_edge_texels ≤ " + std::to_string(largest));
  Packing out;
  if (charts.empty()) {  // nothing to bake: the smallest image the gutter's alignment allows
    out.width = out.height = 4;
    return out;
  }
  const double edge = median_edge(m);
  const double most = s.max_edge_texels / edge, least = s.min_edge_texels / edge;
  // Whether the charts fit a square of max_side at this density.
  const auto fits = [&](double density) {
    const Layout l = skyline(rectangles(charts, density, s.gutter), s.max_side);
    return l.width <= s.max_side && l.height <= s.max_side;
  };
  double density = most;
  if (!fits(most)) {
    // The largest density that fits: halve until it fits, then bisect.
    double lo = most, hi = most;
    for (int i = 0; i < 64 && !fits(lo); ++i) hi = lo, lo /= 2;
    for (int i = 0; i < 16; ++i) {
      const double mid = std::sqrt(lo * hi);
      (fits(mid) ? lo : hi) = mid;
    }
    density = std::max(lo, least);
  }
  const std::vector<std::array<int, 2>> size = rectangles(charts, density, s.gutter);
  Layout l = squarest(size);
  if (density < most) {  // filling max_side: its own row may pack tighter than the squarest
    Layout full = skyline(size, s.max_side);
    if (full.width <= s.max_side && full.height <= s.max_side && std::max(full.width, full.height) <= std::max(l.width, l.height))
      l = std::move(full);
  }
  if (std::max(l.width, l.height) > largest)
    throw std::invalid_argument("bake_atlas: " + std::to_string(m.triangles.size()) + " triangles in " +
                                std::to_string(charts.size()) + " charts do not fit a " + std::to_string(largest) +
                                "² atlas at " + std::to_string(s.min_edge_texels) + " texels a median edge");
  out.density = density;
  out.width = int(l.width), out.height = int(l.height);
  out.at = std::move(l.at);
  for (std::size_t c = 0; c < charts.size(); ++c) {
    if (l.turned[c]) {  // a quarter turn: (u, v) → (v, −u) keeps u × v
      Chart& ch = charts[c];
      const Vec3 u = ch.u_axis;
      ch.u_axis = ch.v_axis, ch.v_axis = -u;
      const Vec2 lo = ch.min, hi = ch.max;
      ch.min = Vec2(lo.y(), -hi.x()), ch.max = Vec2(hi.y(), -lo.x());
    }
    out.at[c].origin = Vec2(out.at[c].x + s.gutter, out.at[c].y + s.gutter);
  }
  return out;
}

}  // namespace blobtex::atlas_detail

// Packing a baked atlas's charts into one image (pack_charts): their rectangles on a skyline.
#include "charts.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>

namespace blobtex::atlas_detail {

namespace {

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

Packing pack_charts(const TriangleMesh& m, std::vector<Chart>& charts, const AtlasSettings& s, double bound) {
  const int largest = SceneLimits::max_texture_side;
  if (s.max_side < 16 || s.max_side > largest || s.gutter < 1 || s.gutter > 64 || !(s.min_edge_texels > 0) ||
      !(s.max_edge_texels >= s.min_edge_texels) || !(s.max_edge_texels <= largest) || !(s.texture_texels >= 0) ||
      !(s.texture_texels <= largest))
    throw std::invalid_argument("bake_atlas: settings need max_side 16…" + std::to_string(largest) +
                                ", gutter 1…64, 0 < min_edge_texels ≤ max_edge_texels ≤ " + std::to_string(largest) +
                                " and 0 ≤ texture_texels ≤ " + std::to_string(largest));
  Packing out;
  if (charts.empty()) {  // nothing to bake: the smallest image the gutter's alignment allows
    out.width = out.height = 4;
    return out;
  }
  const double edge = median_edge(m);
  const double least = s.min_edge_texels / edge;
  double most = s.max_edge_texels / edge;
  if (bound > 0 && std::isfinite(bound)) most = std::max(least, std::min(most, bound));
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

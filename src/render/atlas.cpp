// Baking blended texture layers into a per-triangle atlas (bake_atlas).
#include "blobtex/atlas.hpp"

#include "internal.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <stdexcept>

namespace blobtex {

namespace {

// One triangle's chart in its cell, in texel units from the cell's lower left corner (y up):
// corner 0 at `origin`, corners 1 and 2 `leg` texels from it along ±x and ±y (sign +1 for the
// cell's first triangle, −1 for its second, which is turned by a half turn).
struct Chart {
  Vec2 origin;
  double sign = 1, leg = 1;
  Vec2 corner(int k) const {
    return origin + sign * leg * Vec2(k == 1 ? 1 : 0, k == 2 ? 1 : 0);
  }
};

// Texels of margin between a chart and its cell's edges, beyond the half texel that bilinear
// lookups need: a viewer that minifies a dense atlas reads coarser mip levels, whose texels
// reach further (without it, hairlines of the neighbouring charts showed along the edges in
// renders of a 32-texel atlas). A twelfth of the cell, so that small cells keep their texels.
int margin(int cell) { return cell / 12; }

// With margin k, the first triangle's hypotenuse lies on x + y = s − e and the second's on
// x + y = s + 1 + e, e = 1 + 1.5k, so that bilinear lookups on or inside the first read texel
// centres with x + y ≤ s and those of the second centres with x + y ≥ s + 1: texel (i, j)
// belongs to the first when i + j + 1 ≤ s. The legs are then s − 2 − 3.5k and s − 3 − 3.5k.
Chart chart(int cell, int second) {
  const double s = cell, k = margin(cell), m = 0.5 + k, e = 1 + 1.5 * k;
  if (second == 0) return {Vec2(m, m), 1.0, s - e - 2 * m};
  return {Vec2(s - m, s - m), -1.0, s - 1 - e - 2 * m};
}

// The texture layers of one triangle: uv and weight at its corners, unwrapped as the
// rasterizer unwraps them (gather_attributes), and each layer's uv change per texel.
struct CornerLayers {
  std::vector<std::array<Vec2, 3>> uv;
  std::vector<std::array<double, 3>> weight;
  std::vector<double> footprint;
};

// `local[c]`: the triangle's corner (0…2) that sits at chart corner c.
void gather(const RasterInput& in, int t, const std::array<int, 3>& local, double leg, CornerLayers& out) {
  const Eigen::Vector3i& tri = in.mesh->triangles[size_t(t)];
  const size_t n = in.layers.size();
  out.uv.resize(n);
  out.weight.resize(n);
  out.footprint.resize(n);
  for (size_t l = 0; l < n; ++l) {
    const TextureLayer& layer = in.layers[l];
    const std::vector<Vec2>& uvs = layer.uvs ? *layer.uvs : in.mesh->uvs;
    std::array<Vec2, 3> uv{uvs[size_t(tri[0])], uvs[size_t(tri[1])], uvs[size_t(tri[2])]};
    if (layer.periodic_u) unwrap_triangle_uv(uv, layer.poles);
    for (int c = 0; c < 3; ++c) {
      const int k = local[size_t(c)];
      out.uv[l][size_t(c)] = uv[size_t(k)];
      out.weight[l][size_t(c)] = layer.weights ? double((*layer.weights)[size_t(tri[k])]) : 1.0;
    }
    const auto& u = out.uv[l];
    out.footprint[l] = std::max((u[1] - u[0]).norm(), (u[2] - u[0]).norm()) / leg;
  }
}

// The blend at barycentric (l0, l1, l2) of the triangle, as the rasterizer's fragments take it.
Color blend(const RasterInput& in, const CornerLayers& c, const double b[3]) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double total = 0;
  for (size_t l = 0; l < in.layers.size(); ++l) {
    const auto& w = c.weight[l];
    const double weight = b[0] * w[0] + b[1] * w[1] + b[2] * w[2];
    if (!(weight > 1e-12)) continue;
    const auto& uv = c.uv[l];
    const Vec2 at = b[0] * uv[0] + b[1] * uv[1] + b[2] * uv[2];
    sum += weight * in.layers[l].texture->sample(at, c.footprint[l]).cast<double>();
    total += weight;
  }
  if (!(total > 0)) return in.base_color;
  return total == 1 ? Color(sum.cast<float>()) : Color((sum / total).cast<float>());
}

// The barycentric coordinates of texel centre p in the chart, clamped onto the triangle (the
// gutter's texels repeat the edge's colors).
void barycentric(const Chart& ch, const Vec2& p, double b[3]) {
  double b1 = std::max(0.0, ch.sign * (p.x() - ch.origin.x()) / ch.leg);
  double b2 = std::max(0.0, ch.sign * (p.y() - ch.origin.y()) / ch.leg);
  if (b1 + b2 > 1) {
    const double s = b1 + b2;
    b1 /= s, b2 /= s;
  }
  b[0] = 1 - b1 - b2, b[1] = b1, b[2] = b2;
}

// One cell's triangles: `first` at the lower left and `second` (or none, −1) at the upper right;
// corners[c] is the triangle's corner at chart corner c. A pair shares an edge, which both
// charts lay along their hypotenuses end to end, so that the colors across the cell's diagonal
// are those of the same surface points.
struct Cell {
  int triangle[2] = {-1, -1};
  std::array<int, 3> corners[2] = {{0, 1, 2}, {0, 1, 2}};
};

// Interleaves the low 10 bits of x, y, z (a Morton code): nearby points get nearby codes.
std::uint32_t morton(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  const auto spread = [](std::uint32_t v) {
    v &= 0x3ff;
    v = (v | (v << 16)) & 0x030000ff;
    v = (v | (v << 8)) & 0x0300f00f;
    v = (v | (v << 4)) & 0x030c30c3;
    return (v | (v << 2)) & 0x09249249;
  };
  return spread(x) | (spread(y) << 1) | (spread(z) << 2);
}

// The triangles in the Morton order of their centroids, so that consecutive cells (which the
// Hilbert curve below keeps side by side) hold nearby surface and the coarser mip levels of a
// viewer mix nearby colors at the cells' edges.
std::vector<int> spatial_order(const TriangleMesh& m) {
  const std::size_t nt = m.triangles.size();
  Aabb box;
  for (const Vec3& p : m.positions) box.extend(p);
  const Vec3 lo = box.empty() ? Vec3::Zero() : box.min;
  const Vec3 span = box.empty() ? Vec3::Ones() : Vec3((box.max - box.min).cwiseMax(1e-300));
  std::vector<std::pair<std::uint32_t, int>> keyed(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    const Eigen::Vector3i& tri = m.triangles[t];
    const Vec3 c = (m.positions[size_t(tri[0])] + m.positions[size_t(tri[1])] + m.positions[size_t(tri[2])]) / 3;
    const Vec3 q = ((c - lo).cwiseQuotient(span) * 1023.0).cwiseMax(0.0).cwiseMin(1023.0);
    keyed[t] = {morton(std::uint32_t(q.x()), std::uint32_t(q.y()), std::uint32_t(q.z())), int(t)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<int> order(nt);
  for (std::size_t i = 0; i < nt; ++i) order[i] = keyed[i].second;
  return order;
}

// Pairs triangles that share an edge (greedily, in spatial order, each with its nearest-ranked
// free neighbour); a triangle left without one gets a cell of its own.
std::vector<Cell> pair_triangles(const TriangleMesh& m) {
  const std::size_t nt = m.triangles.size();
  const std::vector<int> order = spatial_order(m);
  std::vector<int> rank(nt);
  for (std::size_t i = 0; i < nt; ++i) rank[size_t(order[i])] = int(i);
  // Edges keyed by their two vertices; an edge of exactly two triangles joins them.
  struct Side {
    std::uint64_t key;
    int triangle, opposite;  // the triangle's corner opposite the edge
  };
  std::vector<Side> sides;
  sides.reserve(3 * nt);
  for (std::size_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      const auto a = std::uint32_t(m.triangles[t][(k + 1) % 3]), b = std::uint32_t(m.triangles[t][(k + 2) % 3]);
      sides.push_back({(std::uint64_t(std::min(a, b)) << 32) | std::max(a, b), int(t), k});
    }
  std::sort(sides.begin(), sides.end(), [](const Side& x, const Side& y) { return x.key < y.key; });
  std::vector<std::array<std::pair<int, int>, 3>> across(nt);  // (neighbour, its opposite corner) per corner
  for (auto& a : across) a.fill({-1, -1});
  for (std::size_t i = 0; i < sides.size();) {
    std::size_t j = i;
    while (j < sides.size() && sides[j].key == sides[i].key) ++j;
    if (j - i == 2 && sides[i].triangle != sides[i + 1].triangle) {
      const Side &x = sides[i], &y = sides[i + 1];
      across[size_t(x.triangle)][size_t(x.opposite)] = {y.triangle, y.opposite};
      across[size_t(y.triangle)][size_t(y.opposite)] = {x.triangle, x.opposite};
    }
    i = j;
  }
  std::vector<char> taken(nt, 0);
  std::vector<Cell> cells;
  cells.reserve(nt / 2 + 1);
  for (const int t : order) {
    if (taken[size_t(t)]) continue;
    taken[size_t(t)] = 1;
    Cell cell;
    cell.triangle[0] = t;
    int best = -1;
    for (int k = 0; k < 3; ++k) {
      const int u = across[size_t(t)][size_t(k)].first;
      if (u >= 0 && !taken[size_t(u)] && (best < 0 || rank[size_t(u)] < rank[size_t(across[size_t(t)][size_t(best)].first)]))
        best = k;
    }
    if (best >= 0) {
      const auto [u, j] = across[size_t(t)][size_t(best)];
      taken[size_t(u)] = 1;
      cell.triangle[1] = u;
      // First: its free corner at the right angle, the edge's ends P, Q at chart corners 1, 2.
      // Second: its free corner at the right angle, P at chart corner 2 and Q at 1, which puts
      // each end of the edge at the same side of the diagonal in both charts.
      const int p = m.triangles[size_t(t)][(best + 1) % 3];
      cell.corners[0] = {best, (best + 1) % 3, (best + 2) % 3};
      const int u1 = (j + 1) % 3, u2 = (j + 2) % 3;
      const bool p_first = m.triangles[size_t(u)][u1] == p;
      cell.corners[1] = {j, p_first ? u2 : u1, p_first ? u1 : u2};
    }
    cells.push_back(cell);
  }
  return cells;
}

// Cell (x, y) of the d-th step of a Hilbert curve over an n × n grid (n a power of two):
// consecutive steps are side by side.
std::pair<int, int> hilbert(int n, long long d) {
  int x = 0, y = 0;
  for (int s = 1; s < n; s *= 2) {
    const int rx = int(1 & (d / 2)), ry = int(1 & (d ^ rx));
    if (ry == 0) {
      if (rx == 1) x = s - 1 - x, y = s - 1 - y;
      std::swap(x, y);
    }
    x += s * rx, y += s * ry;
    d /= 4;
  }
  return {x, y};
}

struct Layout {
  int cell = 0, columns = 0, rows = 0;
  std::vector<std::pair<int, int>> at;  // (column, row) of each cell, along a Hilbert curve
};

Layout layout(std::size_t cells, std::size_t triangles, const AtlasSettings& s) {
  if (s.min_cell < 5 || s.max_cell < s.min_cell || s.max_side < s.min_cell)
    throw std::invalid_argument("bake_atlas: cells need min_cell ≥ 5, max_cell ≥ min_cell and max_side ≥ min_cell");
  const std::size_t n = std::max<std::size_t>(1, cells);
  Layout out;
  out.columns = int(std::ceil(std::sqrt(double(n))));
  out.rows = int((n + std::size_t(out.columns) - 1) / std::size_t(out.columns));
  const int fit = std::max(1, std::min(s.max_side, SceneLimits::max_texture_side) / out.columns);
  out.cell = std::clamp(fit, s.min_cell, s.max_cell);
  if (double(out.columns) * out.cell > SceneLimits::max_texture_side)
    throw std::invalid_argument("bake_atlas: " + std::to_string(triangles) + " triangles do not fit a " +
                                std::to_string(SceneLimits::max_texture_side) + "² atlas at " +
                                std::to_string(s.min_cell) + " texels a cell");
  int side = 1;
  while (side < out.columns) side *= 2;
  out.at.reserve(cells);
  for (long long d = 0; out.at.size() < cells; ++d) {
    const auto [x, y] = hilbert(side, d);
    if (x < out.columns && y < out.rows) out.at.emplace_back(x, y);
  }
  return out;
}

// The grid's positions that the Hilbert curve left without a cell (fewer than a row) take the
// mirror image of a neighbouring cell across their shared edge, rather than staying black, so
// that a viewer's coarser mip levels find the same colors on both sides of that edge.
void fill_unused_cells(const Layout& lay, Image& image) {
  const int s = lay.cell, cols = lay.columns, rows = lay.rows;
  std::vector<char> filled(std::size_t(cols) * std::size_t(rows), 0);
  for (const auto& [x, y] : lay.at) filled[std::size_t(y) * cols + x] = 1;
  const auto copy = [&](int x, int y, int nx, int ny) {  // cell (x, y) ← mirror of cell (nx, ny)
    for (int j = 0; j < s; ++j)
      for (int i = 0; i < s; ++i) {
        const int si = nx != x ? s - 1 - i : i, sj = ny != y ? s - 1 - j : j;
        const unsigned char* from = &image.rgb[(std::size_t(image.height - 1 - (ny * s + sj)) * image.width + nx * s + si) * 3];
        std::copy_n(from, 3, &image.rgb[(std::size_t(image.height - 1 - (y * s + j)) * image.width + x * s + i) * 3]);
      }
  };
  for (bool changed = true; changed;) {  // a position whose neighbours are all unused waits a pass
    changed = false;
    for (int y = 0; y < rows; ++y)
      for (int x = 0; x < cols; ++x) {
        if (filled[std::size_t(y) * cols + x]) continue;
        const int nbr[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
        for (const auto& [nx, ny] : nbr) {
          if (nx < 0 || ny < 0 || nx >= cols || ny >= rows || !filled[std::size_t(ny) * cols + nx]) continue;
          copy(x, y, nx, ny);
          filled[std::size_t(y) * cols + x] = 1;
          changed = true;
          break;
        }
      }
  }
}

}  // namespace

BakedAtlas bake_atlas(const RasterInput& in, const AtlasSettings& settings) {
  render_detail::check_input(in, "bake_atlas");
  const TriangleMesh& src = *in.mesh;
  const std::size_t nt = src.triangles.size();
  const std::vector<Cell> cells = pair_triangles(src);
  const Layout lay = layout(cells.size(), nt, settings);
  const int s = lay.cell;
  BakedAtlas out;
  out.cell = s;
  out.image.width = lay.columns * s;
  out.image.height = lay.rows * s;
  out.image.rgb.resize(std::size_t(out.image.width) * std::size_t(out.image.height) * 3);
  const double W = out.image.width, H = out.image.height;

  TriangleMesh& m = out.mesh;
  m.positions.resize(3 * nt);
  if (!src.normals.empty()) m.normals.resize(3 * nt);
  m.uvs.resize(3 * nt);
  m.triangles.resize(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    const Eigen::Vector3i& tri = src.triangles[t];
    for (int k = 0; k < 3; ++k) {
      m.positions[3 * t + size_t(k)] = src.positions[size_t(tri[k])];
      if (!src.normals.empty()) m.normals[3 * t + size_t(k)] = src.normals[size_t(tri[k])];
    }
    m.triangles[t] = Eigen::Vector3i(int(3 * t), int(3 * t + 1), int(3 * t + 2));
  }
  std::atomic<std::size_t> done{0};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells.size(), 64), [&](const tbb::blocked_range<std::size_t>& range) {
    settings.progress.check();
    CornerLayers corners;
    for (std::size_t c = range.begin(); c != range.end(); ++c) {
      const Cell& cell = cells[c];
      const auto [col, row] = lay.at[c];
      const Vec2 lower_left(col * s, row * s);
      const bool alone = cell.triangle[1] < 0;
      for (int second = 0; second < 2 && cell.triangle[second] >= 0; ++second) {
        const int t = cell.triangle[second];
        const Chart ch = chart(s, second);
        const auto& local = cell.corners[second];
        for (int corner = 0; corner < 3; ++corner) {
          const Vec2 at = lower_left + ch.corner(corner);
          m.uvs[3 * size_t(t) + size_t(local[size_t(corner)])] = Vec2(at.x() / W, at.y() / H);
        }
        gather(in, t, local, ch.leg, corners);
        for (int j = 0; j < s; ++j)
          for (int i = 0; i < s; ++i) {
            if (!alone && (i + j + 1 <= s) != (second == 0)) continue;  // the other triangle's texel
            double b[3];
            barycentric(ch, Vec2(i + 0.5, j + 0.5), b);
            out.image.set(col * s + i, out.image.height - 1 - (row * s + j), blend(in, corners, b));
          }
      }
    }
    settings.progress(double(done.fetch_add(range.size()) + range.size()) / double(cells.size()));
  });
  fill_unused_cells(lay, out.image);
  return out;
}

}  // namespace blobtex

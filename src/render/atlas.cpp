// Baking blended texture layers into a per-triangle atlas (bake_atlas).
#include "blobtex/atlas.hpp"

#include "internal.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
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

void gather(const RasterInput& in, int t, double leg, CornerLayers& out) {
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
    out.uv[l] = uv;
    for (int k = 0; k < 3; ++k) out.weight[l][size_t(k)] = layer.weights ? double((*layer.weights)[size_t(tri[k])]) : 1.0;
    out.footprint[l] = std::max((uv[1] - uv[0]).norm(), (uv[2] - uv[0]).norm()) / leg;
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

struct Layout {
  int cell = 0, columns = 0, rows = 0;
};

Layout layout(std::size_t triangles, const AtlasSettings& s) {
  if (s.min_cell < 5 || s.max_cell < s.min_cell || s.max_side < s.min_cell)
    throw std::invalid_argument("bake_atlas: cells need min_cell ≥ 5, max_cell ≥ min_cell and max_side ≥ min_cell");
  const std::size_t pairs = std::max<std::size_t>(1, (triangles + 1) / 2);
  Layout out;
  out.columns = int(std::ceil(std::sqrt(double(pairs))));
  out.rows = int((pairs + std::size_t(out.columns) - 1) / std::size_t(out.columns));
  const int fit = std::max(1, std::min(s.max_side, SceneLimits::max_texture_side) / out.columns);
  out.cell = std::clamp(fit, s.min_cell, s.max_cell);
  if (double(out.columns) * out.cell > SceneLimits::max_texture_side)
    throw std::invalid_argument("bake_atlas: " + std::to_string(triangles) + " triangles do not fit a " +
                                std::to_string(SceneLimits::max_texture_side) + "² atlas at " +
                                std::to_string(s.min_cell) + " texels a cell");
  return out;
}

}  // namespace

BakedAtlas bake_atlas(const RasterInput& in, const AtlasSettings& settings) {
  render_detail::check_input(in, "bake_atlas");
  const TriangleMesh& src = *in.mesh;
  const std::size_t nt = src.triangles.size();
  const Layout lay = layout(nt, settings);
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
  std::atomic<int> rows_done{0};
  tbb::parallel_for(tbb::blocked_range<int>(0, lay.rows, 1), [&](const tbb::blocked_range<int>& range) {
    CornerLayers corners;
    for (int row = range.begin(); row != range.end(); ++row) {
      settings.progress.check();
      for (int col = 0; col < lay.columns; ++col) {
        const std::size_t cell = std::size_t(row) * std::size_t(lay.columns) + std::size_t(col);
        const Vec2 lower_left(col * s, row * s);
        for (int second = 0; second < 2; ++second) {
          const std::size_t t = 2 * cell + std::size_t(second);
          if (t >= nt) break;
          const Chart ch = chart(s, second);
          const Eigen::Vector3i& tri = src.triangles[t];
          for (int k = 0; k < 3; ++k) {
            const std::size_t v = 3 * t + std::size_t(k);
            m.positions[v] = src.positions[size_t(tri[k])];
            if (!src.normals.empty()) m.normals[v] = src.normals[size_t(tri[k])];
            const Vec2 at = lower_left + ch.corner(k);
            m.uvs[v] = Vec2(at.x() / W, at.y() / H);
          }
          m.triangles[t] = Eigen::Vector3i(int(3 * t), int(3 * t + 1), int(3 * t + 2));
          gather(in, int(t), ch.leg, corners);
          for (int j = 0; j < s; ++j)
            for (int i = 0; i < s; ++i) {
              if ((i + j + 1 <= s) != (second == 0)) continue;  // the other triangle's texel
              double b[3];
              barycentric(ch, Vec2(i + 0.5, j + 0.5), b);
              out.image.set(col * s + i, out.image.height - 1 - (row * s + j), blend(in, corners, b));
            }
        }
        // A cell without a second triangle keeps zeros (black) in its upper right.
      }
      settings.progress(double(rows_done.fetch_add(1) + 1) / lay.rows);
    }
  });
  return out;
}

}  // namespace blobtex

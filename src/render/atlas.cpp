// Baking blended texture layers into an atlas of charts (bake_atlas); the charts are cut in
// charts.cpp and laid out in packing.cpp.
#include "blobtex/atlas.hpp"

#include "charts.hpp"
#include "internal.hpp"

#include <tbb/parallel_for.h>

#include <Eigen/SVD>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>

namespace blobtex {

using atlas_detail::Chart;
using atlas_detail::Packing;
using atlas_detail::Placement;

namespace {

// One texture layer at one triangle: uv and weight at its corners, unwrapped as the rasterizer
// unwraps them (gather_attributes), and the uv change per texel.
struct LayerCorners {
  const TextureLayer* layer = nullptr;
  std::array<Vec2, 3> uv;
  std::array<double, 3> weight;
  double footprint = 0;
};

// The active layers `ids` of triangle t, appended to `out`. `q`: the triangle's corners in
// texels. The footprint is the rasterizer's, max(|∂uv/∂x|, |∂uv/∂y|) per texel.
void gather(const RasterInput& in, const std::vector<int>& ids, int t, const std::array<Vec2, 3>& q,
            LayerCorners* out) {
  const Eigen::Vector3i& tri = in.mesh->triangles[size_t(t)];
  Eigen::Matrix2d texels;
  texels << q[1] - q[0], q[2] - q[0];
  const double det = texels.determinant();
  const Eigen::Matrix2d inverse = std::abs(det) > 1e-12 ? Eigen::Matrix2d(texels.inverse()) : Eigen::Matrix2d::Zero();
  for (const int l : ids) {
    const TextureLayer& layer = in.layers[size_t(l)];
    const std::vector<Vec2>& mesh_uvs = in.mesh->uvs;
    LayerCorners& c = *out++;
    c.layer = &layer;
    c.uv = {layer.uv(mesh_uvs, tri[0]), layer.uv(mesh_uvs, tri[1]), layer.uv(mesh_uvs, tri[2])};
    if (layer.periodic_u) unwrap_triangle_uv(c.uv, layer.poles, layer.periodic_v);
    for (int k = 0; k < 3; ++k) c.weight[size_t(k)] = layer.weight(tri[k]);
    Eigen::Matrix2d change;
    change << c.uv[1] - c.uv[0], c.uv[2] - c.uv[0];
    const Eigen::Matrix2d per_texel = change * inverse;
    c.footprint = std::max(per_texel.col(0).norm(), per_texel.col(1).norm());
  }
}

// The blend at barycentric (b0, b1, b2) of the triangle, as the rasterizer's fragments take it,
// over its active layers [c, end).
Color blend(const RasterInput& in, const LayerCorners* c, const LayerCorners* end, const double b[3]) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double total = 0;
  for (; c != end; ++c) {
    const auto& w = c->weight;
    const double weight = b[0] * w[0] + b[1] * w[1] + b[2] * w[2];
    if (!(weight > 1e-12)) continue;
    const auto& uv = c->uv;
    const Vec2 at = b[0] * uv[0] + b[1] * uv[1] + b[2] * uv[2];
    const TextureLayer& l = *c->layer;
    sum += weight * l.texture->sample(at, c->footprint, l.periodic_u, l.periodic_u && l.periodic_v).cast<double>();
    total += weight;
  }
  if (!(total > 0)) return in.base_color;
  return total == 1 ? Color(sum.cast<float>()) : Color((sum / total).cast<float>());
}

// The distance from p to the triangle q, with the barycentric coordinates of its nearest point.
double nearest(const std::array<Vec2, 3>& q, const Vec2& p, double b[3]) {
  const Vec2 e1 = q[1] - q[0], e2 = q[2] - q[0], d = p - q[0];
  const double det = e1.x() * e2.y() - e1.y() * e2.x();
  if (std::abs(det) > 1e-300) {
    const double b1 = (d.x() * e2.y() - d.y() * e2.x()) / det, b2 = (e1.x() * d.y() - e1.y() * d.x()) / det;
    if (b1 >= 0 && b2 >= 0 && b1 + b2 <= 1) {
      b[0] = 1 - b1 - b2, b[1] = b1, b[2] = b2;
      return 0;
    }
  }
  double best = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    const Vec2 a = q[size_t(k)], edge = q[size_t((k + 1) % 3)] - a;
    const double len2 = edge.squaredNorm();
    const double s = len2 > 0 ? std::clamp((p - a).dot(edge) / len2, 0.0, 1.0) : 0.0;
    const double dist = (p - a - s * edge).norm();
    if (dist < best) {
      best = dist;
      b[k] = 1 - s, b[(k + 1) % 3] = s, b[(k + 2) % 3] = 0;
    }
  }
  return best;
}

// Whether p lies in the triangle q, up to rounding (a texel centre on an edge shared by two
// triangles must land in one of them), with its barycentric coordinates.
bool inside(const std::array<Vec2, 3>& q, const Vec2& p, double b[3]) {
  const Vec2 e1 = q[1] - q[0], e2 = q[2] - q[0], d = p - q[0];
  const double det = e1.x() * e2.y() - e1.y() * e2.x();
  if (!(std::abs(det) > 1e-300)) return false;
  const double b1 = (d.x() * e2.y() - d.y() * e2.x()) / det, b2 = (e1.x() * d.y() - e1.y() * d.x()) / det;
  constexpr double tol = 1e-9;
  if (!(b1 >= -tol && b2 >= -tol && b1 + b2 <= 1 + tol)) return false;
  b[1] = std::max(b1, 0.0), b[2] = std::max(b2, 0.0);
  const double s = b[1] + b[2];
  if (s > 1) b[1] /= s, b[2] /= s;
  b[0] = 1 - b[1] - b[2];
  return true;
}

// The chart's triangles with an edge that no other triangle of the chart shares: only these
// can be nearest to a texel outside the chart.
std::vector<char> border_triangles(const TriangleMesh& m, const Chart& chart) {
  std::vector<std::pair<std::uint64_t, int>> sides;
  sides.reserve(3 * chart.triangles.size());
  for (std::size_t i = 0; i < chart.triangles.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      const auto a = std::uint32_t(m.triangles[size_t(chart.triangles[i])][k]);
      const auto b = std::uint32_t(m.triangles[size_t(chart.triangles[i])][(k + 1) % 3]);
      sides.emplace_back((std::uint64_t(std::min(a, b)) << 32) | std::max(a, b), int(i));
    }
  std::sort(sides.begin(), sides.end());
  std::vector<char> border(chart.triangles.size(), 0);
  for (std::size_t i = 0; i < sides.size();) {
    std::size_t j = i;
    while (j < sides.size() && sides[j].first == sides[i].first) ++j;
    if (j - i != 2)
      for (std::size_t k = i; k < j; ++k) border[size_t(sides[k].second)] = 1;
    i = j;
  }
  return border;
}

struct Box {
  int x0 = 0, y0 = 0, x1 = -1, y1 = -1;  // texels, inclusive
};

// Bakes one chart into its rectangle of the image; `filled` marks the texels written. Each
// texel goes to the triangle nearest its centre: one that holds it, else (in the gutter) the
// nearest border triangle within `gutter` texels. The rectangle is done in bands of rows, in
// parallel; each band looks at the triangles that reach it, in the chart's order, so that the
// result does not depend on the threads.
void bake_chart(const RasterInput& in, const render_detail::VertexLayers& layers_at, const Chart& chart,
                const Placement& at, double density, int gutter, Image& image, std::vector<char>& filled) {
  const TriangleMesh& m = *in.mesh;
  const std::size_t nt = chart.triangles.size();
  const int w = at.width, h = at.height;
  const std::vector<char> border = border_triangles(m, chart);
  std::vector<std::array<Vec2, 3>> q(nt);
  std::vector<Box> boxes(nt);
  std::vector<std::size_t> first(nt + 1, 0);  // triangle i's active layers: [first[i], first[i + 1])
  std::vector<int> ids;
  for (std::size_t i = 0; i < nt; ++i) {
    ids.clear();
    layers_at.of_triangle(m.triangles[size_t(chart.triangles[i])], ids);
    first[i + 1] = first[i] + ids.size();
  }
  std::vector<LayerCorners> layers(first[nt]);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nt, 256), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<int> ids;
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const int t = chart.triangles[i];
      for (int k = 0; k < 3; ++k)
        q[i][size_t(k)] = Vec2(gutter, gutter) + (chart.project(m.positions[size_t(m.triangles[size_t(t)][k])]) - chart.min) * density;
      const double reach = border[i] ? gutter : 0;
      const Vec2 lo = q[i][0].cwiseMin(q[i][1]).cwiseMin(q[i][2]), hi = q[i][0].cwiseMax(q[i][1]).cwiseMax(q[i][2]);
      // Texel x holds centre x + 0.5: those within reach of [lo, hi].
      boxes[i] = {std::max(0, int(std::ceil(lo.x() - reach - 0.5))), std::max(0, int(std::ceil(lo.y() - reach - 0.5))),
                  std::min(w - 1, int(std::floor(hi.x() + reach - 0.5))), std::min(h - 1, int(std::floor(hi.y() + reach - 0.5)))};
      ids.clear();
      layers_at.of_triangle(m.triangles[size_t(t)], ids);
      gather(in, ids, t, q[i], layers.data() + first[i]);
    }
  });
  constexpr int kBand = 16;
  const int bands = (h + kBand - 1) / kBand;
  std::vector<std::vector<int>> reaching(static_cast<std::size_t>(bands));
  for (std::size_t i = 0; i < nt; ++i)
    for (int b = std::max(0, boxes[i].y0 / kBand); b <= boxes[i].y1 / kBand && b < bands; ++b)
      reaching[size_t(b)].push_back(int(i));
  tbb::parallel_for(0, bands, [&](int band) {
    const int y_lo = band * kBand, y_hi = std::min(h, y_lo + kBand);
    const std::size_t size = std::size_t(y_hi - y_lo) * std::size_t(w);
    std::vector<float> distance(size, std::numeric_limits<float>::infinity());
    std::vector<int> owner(size, -1);
    std::vector<std::array<double, 2>> bary(size);
    for (const int i : reaching[size_t(band)]) {
      const Box& b = boxes[size_t(i)];
      for (int y = std::max(b.y0, y_lo); y <= std::min(b.y1, y_hi - 1); ++y)
        for (int x = b.x0; x <= b.x1; ++x) {
          const std::size_t k = std::size_t(y - y_lo) * w + x;
          if (distance[k] == 0) continue;  // a triangle holds it already
          double c[3];
          const Vec2 p(x + 0.5, y + 0.5);
          const double d = inside(q[size_t(i)], p, c) ? 0.0 : border[size_t(i)] ? nearest(q[size_t(i)], p, c) : HUGE_VAL;
          if (d <= gutter && float(d) < distance[k]) distance[k] = float(d), owner[k] = i, bary[k] = {c[1], c[2]};
        }
    }
    for (int y = y_lo; y < y_hi; ++y)
      for (int x = 0; x < w; ++x) {
        const std::size_t k = std::size_t(y - y_lo) * w + x;
        if (owner[k] < 0) continue;
        const double c[3] = {1 - bary[k][0] - bary[k][1], bary[k][0], bary[k][1]};
        const int ix = at.x + x, iy = image.height - 1 - (at.y + y);
        const std::size_t o = size_t(owner[k]);
        image.set(ix, iy, blend(in, layers.data() + first[o], layers.data() + first[o + 1], c));
        filled[std::size_t(iy) * image.width + ix] = 1;
      }
  });
}

// Texels outside every chart's gutter take the average color of the filled texels around them
// (push–pull: a pyramid of averages of the filled texels, read back down where a level has
// none), so that a viewer's coarse mip levels blend charts with their own colors, not black.
void fill_background(Image& image, const std::vector<char>& filled, const Color& fallback) {
  struct Level {
    int w = 0, h = 0;
    std::vector<Eigen::Vector4f> px;  // summed rgb and count; after the pull, a color and 1
    Eigen::Vector4f& at(int x, int y) { return px[std::size_t(y) * w + x]; }
  };
  const int W = image.width, H = image.height;
  std::vector<Level> levels;
  // Each coarser texel sums the (up to) four below it: no level needs clearing first.
  Level first;  // level 1, from the image itself
  first.w = (W + 1) / 2, first.h = (H + 1) / 2;
  first.px.resize(std::size_t(first.w) * std::size_t(first.h));
  tbb::parallel_for(0, first.h, [&](int y) {
    for (int x = 0; x < first.w; ++x) {
      Eigen::Vector4f sum = Eigen::Vector4f::Zero();
      for (int fy = 2 * y; fy < std::min(H, 2 * y + 2); ++fy)
        for (int fx = 2 * x; fx < std::min(W, 2 * x + 2); ++fx)
          if (filled[std::size_t(fy) * W + fx]) {
            const Color c = image.at(fx, fy);
            sum += Eigen::Vector4f(c[0], c[1], c[2], 1);
          }
      first.at(x, y) = sum;
    }
  });
  levels.push_back(std::move(first));
  while (levels.back().w > 1 || levels.back().h > 1) {
    Level& fine = levels.back();
    Level coarse;
    coarse.w = (fine.w + 1) / 2, coarse.h = (fine.h + 1) / 2;
    coarse.px.resize(std::size_t(coarse.w) * std::size_t(coarse.h));
    for (int y = 0; y < coarse.h; ++y)
      for (int x = 0; x < coarse.w; ++x) {
        Eigen::Vector4f sum = Eigen::Vector4f::Zero();
        for (int fy = 2 * y; fy < std::min(fine.h, 2 * y + 2); ++fy)
          for (int fx = 2 * x; fx < std::min(fine.w, 2 * x + 2); ++fx) sum += fine.at(fx, fy);
        coarse.at(x, y) = sum;
      }
    levels.push_back(std::move(coarse));
  }
  // Pull: every level's texels as colors, the empty ones from the level above.
  Eigen::Vector4f& top = levels.back().px[0];
  top = top[3] > 0 ? Eigen::Vector4f(top / top[3]) : Eigen::Vector4f(fallback[0], fallback[1], fallback[2], 1);
  for (std::size_t l = levels.size() - 1; l-- > 0;) {
    Level& fine = levels[l];
    Level& coarse = levels[l + 1];
    for (int y = 0; y < fine.h; ++y)
      for (int x = 0; x < fine.w; ++x) {
        Eigen::Vector4f& p = fine.at(x, y);
        p = p[3] > 0 ? Eigen::Vector4f(p / p[3]) : coarse.at(x / 2, y / 2);
      }
  }
  Level& one = levels[0];
  tbb::parallel_for(0, H, [&](int y) {
    for (int x = 0; x < W; ++x)
      if (!filled[std::size_t(y) * W + x]) {
        const Eigen::Vector4f& c = one.at(x / 2, y / 2);
        image.set(x, y, Color(c[0], c[1], c[2]));
      }
  });
}

// The linear part of a texture's placement in texels: diag(W, H) · Rot · diag(scale).
Eigen::Matrix2d texel_map(const Texture& texture) {
  const UvPlacement& p = texture.placement();
  Eigen::Matrix2d rot;
  rot << p.cos, -p.sin, p.sin, p.cos;
  return Eigen::Vector2d(texture.width(), texture.height()).asDiagonal() * rot * p.scale.asDiagonal();
}

// The layers' texel density: texels of their textures per scene unit along the surface, in the
// direction the map stretches most (the largest singular value; the densest layer of a
// triangle), at the median triangle by area, over up to ~20 000 triangles. 0 when no layer maps
// a triangle.
double texture_density(const RasterInput& in) {
  const TriangleMesh& m = *in.mesh;
  const std::size_t n = m.triangles.size(), stride = std::max<std::size_t>(1, n / 20000);
  std::vector<Eigen::Matrix2d> maps;
  for (const TextureLayer& l : in.layers) maps.push_back(texel_map(*l.texture));
  std::vector<std::pair<double, double>> at;  // (density, area)
  for (std::size_t t = 0; t < n; t += stride) {
    const Eigen::Vector3i& tri = m.triangles[t];
    const Vec3 e1 = m.positions[size_t(tri[1])] - m.positions[size_t(tri[0])];
    const Vec3 e2 = m.positions[size_t(tri[2])] - m.positions[size_t(tri[0])];
    const Vec3 normal = e1.cross(e2);
    const double length = e1.norm(), area = 0.5 * normal.norm();
    if (!(length > 0) || !(area > 0)) continue;
    const Vec3 x = e1 / length, y = normal.normalized().cross(x);
    Eigen::Matrix2d local;  // the edges in the triangle's own frame
    local << length, e2.dot(x), 0, e2.dot(y);
    const Eigen::Matrix2d to_uv = local.inverse();
    double densest = 0;
    for (std::size_t l = 0; l < in.layers.size(); ++l) {
      const TextureLayer& layer = in.layers[l];
      if (layer.weight(tri[0]) <= 0 && layer.weight(tri[1]) <= 0 && layer.weight(tri[2]) <= 0) continue;
      std::array<Vec2, 3> uv{layer.uv(m.uvs, tri[0]), layer.uv(m.uvs, tri[1]), layer.uv(m.uvs, tri[2])};
      if (layer.periodic_u) unwrap_triangle_uv(uv, layer.poles, layer.periodic_v);
      Eigen::Matrix2d change;
      change << uv[1] - uv[0], uv[2] - uv[0];
      const Eigen::Matrix2d j = maps[l] * change * to_uv;
      const double stretch = Eigen::JacobiSVD<Eigen::Matrix2d>(j).singularValues()(0);
      if (std::isfinite(stretch)) densest = std::max(densest, stretch);
    }
    if (densest > 0) at.emplace_back(densest, area);
  }
  if (at.empty()) return 0;
  std::sort(at.begin(), at.end());
  double total = 0;
  for (const auto& [d, a] : at) total += a;
  double below = 0;
  for (const auto& [d, a] : at)
    if ((below += a) >= 0.5 * total) return d;
  return at.back().first;
}

}  // namespace

BakedAtlas bake_atlas(const RasterInput& in, const AtlasSettings& settings) {
  render_detail::check_input(in, "bake_atlas");
  const TriangleMesh& src = *in.mesh;
  std::vector<Chart> charts = atlas_detail::make_charts(src);
  const double bound = settings.texture_texels > 0 ? settings.texture_texels * texture_density(in) : 0;
  const Packing pack = atlas_detail::pack_charts(src, charts, settings, bound);
  BakedAtlas out;
  out.charts = int(charts.size());
  out.density = pack.density;
  out.image.width = pack.width;
  out.image.height = pack.height;
  out.image.rgb.assign(std::size_t(pack.width) * std::size_t(pack.height) * 3, 0);
  const double W = pack.width, H = pack.height;

  // The mesh: a vertex per source vertex and chart.
  TriangleMesh& m = out.mesh;
  m.triangles.resize(src.triangles.size());
  std::vector<int> seen(src.positions.size(), -1), index(src.positions.size(), -1);
  for (std::size_t c = 0; c < charts.size(); ++c) {
    const Chart& chart = charts[c];
    for (const int t : chart.triangles) {
      for (int k = 0; k < 3; ++k) {
        const int v = src.triangles[size_t(t)][k];
        if (seen[size_t(v)] != int(c)) {
          seen[size_t(v)] = int(c);
          index[size_t(v)] = int(m.positions.size());
          const Vec3& p = src.positions[size_t(v)];
          m.positions.push_back(p);
          if (!src.normals.empty()) m.normals.push_back(src.normals[size_t(v)]);
          if (!src.sheet_normals.empty()) m.sheet_normals.push_back(src.sheet_normals[size_t(v)]);
          const Vec2 at = pack.at[c].origin + (chart.project(p) - chart.min) * pack.density;
          m.uvs.emplace_back(at.x() / W, at.y() / H);
        }
        m.triangles[size_t(t)][k] = index[size_t(v)];
      }
    }
  }

  std::vector<char> filled(std::size_t(pack.width) * std::size_t(pack.height), 0);
  const render_detail::VertexLayers layers_at = render_detail::vertex_layers(in);
  std::atomic<std::size_t> done{0};
  const std::size_t total = std::max<std::size_t>(1, src.triangles.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, charts.size(), 1), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t c = r.begin(); c != r.end(); ++c) {
      settings.progress.check();
      bake_chart(in, layers_at, charts[c], pack.at[c], pack.density, settings.gutter, out.image, filled);
      settings.progress(double(done.fetch_add(charts[c].triangles.size()) + charts[c].triangles.size()) / double(total));
    }
  });
  fill_background(out.image, filled, in.base_color);
  return out;
}

}  // namespace blobtex

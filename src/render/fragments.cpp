// Deferred shading of a tile: each visible sample is interpolated, textured and lit once.
#include "internal.hpp"

#include <algorithm>
#include <cmath>

namespace blobtex::render_detail {

namespace {

// Σ_k c_k · A[k·m + d]: a premultiplied attribute's plane through the three vertices.
double combine(const double c[3], const double* A, int m, int d) {
  return c[0] * A[d] + c[1] * A[m + d] + c[2] * A[2 * m + d];
}

// Blend of the triangle's active texture layers at the fragment; `attr` are the interpolated
// attributes.
Color albedo(const Frame& f, const Tile& tile, const ScreenTriangle& s, const double* A, const double* attr,
             double inv_q) {
  const auto& layers = f.input->layers;
  if (layers.empty()) return f.input->base_color;
  const int m = s.m;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double total = 0;
  for (int j = 0; 3 + 3 * j < m; ++j) {
    const size_t l = size_t(tile.layer_ids[s.layers + size_t(j)]);
    const int o = 3 + 3 * j;
    const double w = attr[o + 2];
    if (!(w > 1e-12)) continue;
    const double u = attr[o], v = attr[o + 1];
    // Derivative of a perspective-correct attribute: (d(a·q) − a·dq) / q.
    const double dudx = (combine(s.a, A, m, o) - u * s.dqdx) * inv_q;
    const double dvdx = (combine(s.a, A, m, o + 1) - v * s.dqdx) * inv_q;
    const double dudy = (combine(s.b, A, m, o) - u * s.dqdy) * inv_q;
    const double dvdy = (combine(s.b, A, m, o + 1) - v * s.dqdy) * inv_q;
    const double footprint = std::sqrt(std::max(dudx * dudx + dvdx * dvdx, dudy * dudy + dvdy * dvdy)) / f.grid;
    const TextureLayer& layer = layers[l];
    sum += w * layer.texture->sample(Vec2(u, v), footprint, layer.periodic_u, layer.periodic_u && layer.periodic_v).cast<double>();
    total += w;
  }
  if (!(total > 0)) return f.input->base_color;
  return total == 1 ? Color(sum.cast<float>()) : Color((sum / total).cast<float>());  // x / 1 = x
}

// Sample (sx, sy) of the tile, which lies in triangle s, as shading takes it.
ShadingSample fragment(const Frame& f, const Tile& tile, const ScreenTriangle& s, int sx, int sy, double* attr) {
  const double px = tile.sample_x(sx), py = tile.sample_y(sy);
  double l[3];
  for (int k = 0; k < 3; ++k) l[k] = s.a[k] * px + s.b[k] * py + s.c[k];
  const double q = l[0] * s.q[0] + l[1] * s.q[1] + l[2] * s.q[2];
  const double inv_q = 1.0 / q;
  const int m = s.m;
  const double* A = tile.pool.data() + s.attrs;
  for (int d = 0; d < m; ++d) attr[d] = combine(l, A, m, d) * inv_q;
  Vec3 normal = s.flat_normal;
  if (f.has_normals) {
    const Vec3 n = s.normal_sign * Vec3(attr[0], attr[1], attr[2]);
    const double len = n.norm();
    if (len > 0 && std::isfinite(len)) normal = n / len;
  }
  const Vec3 to_eye = -f.view.ray_direction(tile.plane_xs[size_t(sx)], tile.plane_ys[size_t(sy)]);
  return {albedo(f, tile, s, A, attr, inv_q), normal, to_eye};
}

}  // namespace

long long shade_tile(const Frame& f, Tile& tile) {
  std::vector<double> attr(size_t(f.attr_count));
  long long shaded = 0;
  tile.plane_xs.resize(size_t(tile.sw));
  tile.plane_ys.resize(size_t(tile.sh));
  for (int sx = 0; sx < tile.sw; ++sx) tile.plane_xs[size_t(sx)] = f.view.plane_x(tile.sample_x(sx));
  for (int sy = 0; sy < tile.sh; ++sy) tile.plane_ys[size_t(sy)] = f.view.plane_y(tile.sample_y(sy));
  // The visible samples' inputs first, then their lighting in one call (its power vectorized).
  tile.shading.clear();
  tile.shaded_at.clear();
  for (int sy = 0; sy < tile.sh; ++sy) {
    for (int sx = 0; sx < tile.sw; ++sx) {
      const int at = sy * tile.sw + sx;
      const int id = tile.id[at];
      if (id < 0) {
        tile.color[at] = f.image.background;
        continue;
      }
      tile.shading.push_back(fragment(f, tile, tile.triangles[size_t(id)], sx, sy, attr.data()));
      tile.shaded_at.push_back(at);
      ++shaded;
    }
  }
  tile.shaded.resize(tile.shading.size());
  shade_samples(tile.shading, f.shading, f.image, tile.shaded);
  for (size_t k = 0; k < tile.shaded_at.size(); ++k) tile.color[size_t(tile.shaded_at[k])] = tile.shaded[k];
  return shaded;
}

}  // namespace blobtex::render_detail

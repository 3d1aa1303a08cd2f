// Triangle clipping, setup and z-buffered coverage on a tile's sample grid.
#include "internal.hpp"

#include <algorithm>
#include <cmath>
#include <span>

namespace blobtex::render_detail {

namespace {

double orient(double ax, double ay, double bx, double by, double px, double py) {
  return (bx - ax) * (py - ay) - (by - ay) * (px - ax);
}

// Per-vertex attributes of mesh triangle t (normal, then u, v, w per layer of `ids`), uv's unwrapped.
void gather_attributes(const Frame& f, int t, std::span<const int> ids, double* out) {
  const Eigen::Vector3i& tri = f.mesh->triangles[t];
  const int m = 3 + 3 * int(ids.size());
  const auto& sheets = f.mesh->sheet_normals;
  Vec3 face = Vec3::Zero();  // oriented by the vertex normals, as facing() does
  int side[3] = {-1, -1, -1};
  if (!sheets.empty()) {
    const auto& p = f.mesh->positions;
    face = (p[tri[1]] - p[tri[0]]).cross(p[tri[2]] - p[tri[0]]);
    if (f.has_normals && face.dot(f.mesh->normals[tri[0]] + f.mesh->normals[tri[1]] + f.mesh->normals[tri[2]]) < 0)
      face = -face;
    for (int k = 0; k < 3; ++k) side[k] = corner_sheet(*f.mesh, tri, k, face);
  }
  for (int k = 0; k < 3; ++k) {
    const Vec3 n = f.has_normals ? corner_normal(*f.mesh, tri, k, face) : Vec3::Zero();
    for (int d = 0; d < 3; ++d) out[k * m + d] = n[d];
  }
  for (size_t j = 0; j < ids.size(); ++j) {
    const TextureLayer& layer = f.input->layers[size_t(ids[j])];
    const std::vector<Vec2>& mesh_uvs = f.mesh->uvs;
    std::array<Vec2, 3> uv{layer.uv(mesh_uvs, tri[0]), layer.uv(mesh_uvs, tri[1]), layer.uv(mesh_uvs, tri[2])};
    if (layer.sheet_uvs)
      for (int k = 0; k < 3; ++k)
        if (side[k] >= 0) uv[k] = (*layer.sheet_uvs)[size_t(tri[k])][size_t(side[k])];
    if (layer.periodic_u) unwrap_triangle_uv(uv, layer.poles, layer.periodic_v);
    for (int k = 0; k < 3; ++k) {
      double* a = out + k * m + 3 + 3 * j;
      a[0] = uv[k].x();
      a[1] = uv[k].y();
      a[2] = layer.weight(tri[k]);
    }
  }
}

// Geometric normal (oriented like the vertex normals when there are any) and the two-sided flip.
bool facing(const Frame& f, int t, Vec3& flat, double& sign) {
  const Eigen::Vector3i& tri = f.mesh->triangles[t];
  const auto& p = f.mesh->positions;
  Vec3 ng = (p[tri[1]] - p[tri[0]]).cross(p[tri[2]] - p[tri[0]]);
  const double len = ng.norm();
  if (!(len > 0) || !std::isfinite(len)) return false;
  ng /= len;
  if (f.has_normals) {
    const Vec3 sum = f.mesh->normals[tri[0]] + f.mesh->normals[tri[1]] + f.mesh->normals[tri[2]];
    if (ng.dot(sum) < 0) ng = -ng;
  }
  sign = ng.dot(f.view.eye - p[tri[0]]) < 0 ? -1.0 : 1.0;
  flat = sign * ng;
  return true;
}

// Plane equations of a projected triangle; false when it is degenerate on screen.
bool setup(ScreenTriangle& s) {
  const double area2 = orient(s.x[0], s.y[0], s.x[1], s.y[1], s.x[2], s.y[2]);
  if (area2 == 0 || !std::isfinite(area2)) return false;
  for (int k = 0; k < 3; ++k) {
    const int i = (k + 1) % 3, j = (k + 2) % 3;
    const double ex = s.x[j] - s.x[i], ey = s.y[j] - s.y[i];
    s.a[k] = -ey / area2;
    s.b[k] = ex / area2;
    s.c[k] = (ey * s.x[i] - ex * s.y[i]) / area2;
  }
  s.dqdx = s.a[0] * s.q[0] + s.a[1] * s.q[1] + s.a[2] * s.q[2];
  s.dqdy = s.b[0] * s.q[0] + s.b[1] * s.q[1] + s.b[2] * s.q[2];
  return true;
}

// An edge function, `scale` · orient(a, b, p), computed from the edge's lexicographically ordered
// endpoints (a first) so that two triangles sharing the edge get exactly opposite values (no
// cracks, no double hits); scale = ±1 folds that order and the triangle's winding in (exact).
struct Edge {
  double ax, ay, dx, dy, scale;
  bool top_left;
  double at(double px, double py) const { return scale * (dx * (py - ay) - dy * (px - ax)); }
  bool inside(double e) const { return (e > 0) | ((e == 0) & top_left); }  // no branches: see cover()
};

Edge make_edge(const ScreenTriangle& t, int i, int j, double sign) {
  const bool ordered = t.x[i] < t.x[j] || (t.x[i] == t.x[j] && t.y[i] < t.y[j]);
  const int a = ordered ? i : j, b = ordered ? j : i;
  Edge e{t.x[a], t.y[a], t.x[b] - t.x[a], t.y[b] - t.y[a], ordered ? sign : -sign, false};
  const double gx = -sign * (t.y[j] - t.y[i]), gy = sign * (t.x[j] - t.x[i]);
  e.top_left = gx > 0 || (gx == 0 && gy > 0);
  return e;
}

// One sample row of the triangle, in blocks of 8 samples from sx0 (the last may reach 7 past
// sx1, past the row even: the tile's arrays are padded, and such samples are masked out). A
// block vectorizes whole, with no scalar remainder, which on small triangles' short rows had
// been most of the work (blocks of 8 measured 5.7% faster renders than a plain vectorized row,
// blocks of 4 3.3%). Branch-free, with restrict pointers (see CMakeLists.txt for the flags this
// file needs). Samples outside the triangle compute a depth they do not keep.
void cover_row(const ScreenTriangle& s, const Edge (&edge)[3], double inv_area, const double* __restrict xs, double py,
               int sx0, int sx1, int index, float* __restrict depth, int* __restrict id) {
  for (int b = sx0; b <= sx1; b += 8) {
    for (int j = 0; j < 8; ++j) {
      const int sx = b + j;
      const double px = xs[sx];
      const double e0 = edge[0].at(px, py), e1 = edge[1].at(px, py), e2 = edge[2].at(px, py);
      const double q = (e0 * s.q[0] + e1 * s.q[1] + e2 * s.q[2]) * inv_area;
      const float z = float(1.0 / q);
      const bool hit = edge[0].inside(e0) & edge[1].inside(e1) & edge[2].inside(e2) & (sx <= sx1) & (z < depth[sx]);
      depth[sx] = hit ? z : depth[sx];
      id[sx] = hit ? index : id[sx];
    }
  }
}

// Z-buffers the samples the triangle covers (top-left fill rule on shared edges). The edges'
// orders are fixed before the loop: deciding them per sample was most of a render's coverage.
void cover(const ScreenTriangle& s, int index, Tile& tile) {
  const double area2 = orient(s.x[0], s.y[0], s.x[1], s.y[1], s.x[2], s.y[2]);
  const double sign = area2 > 0 ? 1.0 : -1.0;
  const Edge edge[3] = {make_edge(s, 1, 2, sign), make_edge(s, 2, 0, sign), make_edge(s, 0, 1, sign)};
  const double g = tile.grid;
  // Sample index ranges, clamped in floating point first (vertices may be far off the tile).
  auto grid_index = [&](double at, int origin, int n) { return std::clamp((at - origin) * g - 0.5, -1.0, double(n)); };
  auto first = [&](double lo, int origin, int n) { return int(std::ceil(grid_index(lo, origin, n))); };
  auto last = [&](double hi, int origin, int n) { return int(std::floor(grid_index(hi, origin, n))); };
  const int sx0 = std::max(0, first(std::min({s.x[0], s.x[1], s.x[2]}), tile.rect.x0, tile.sw));
  const int sx1 = std::min(tile.sw - 1, last(std::max({s.x[0], s.x[1], s.x[2]}), tile.rect.x0, tile.sw));
  const int sy0 = std::max(0, first(std::min({s.y[0], s.y[1], s.y[2]}), tile.rect.y0, tile.sh));
  const int sy1 = std::min(tile.sh - 1, last(std::max({s.y[0], s.y[1], s.y[2]}), tile.rect.y0, tile.sh));
  const double inv_area = 1.0 / std::abs(area2);
  for (int sy = sy0; sy <= sy1; ++sy) {
    const size_t row = size_t(sy) * tile.sw;
    cover_row(s, edge, inv_area, tile.xs.data(), tile.sample_y(sy), sx0, sx1, index, tile.depth.data() + row,
              tile.id.data() + row);
  }
}

}  // namespace

int clip_near(const Vec3 in[3], const int ids[3], const double* in_attrs, int m, double z_near, Vec3 out[4],
              double* out_attrs) {
  int n = 0;
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3;
    const bool keep_i = in[i].z() >= z_near, keep_j = in[j].z() >= z_near;
    if (keep_i) {
      out[n] = in[i];
      for (int d = 0; d < m; ++d) out_attrs[n * m + d] = in_attrs[i * m + d];
      ++n;
    }
    if (keep_i == keep_j) continue;
    const int a = ids[i] <= ids[j] ? i : j, b = a == i ? j : i;
    const double s = (z_near - in[a].z()) / (in[b].z() - in[a].z());
    out[n] = in[a] + s * (in[b] - in[a]);
    out[n].z() = z_near;
    for (int d = 0; d < m; ++d) {
      const double from = in_attrs[a * m + d], to = in_attrs[b * m + d];
      out_attrs[n * m + d] = from + s * (to - from);
    }
    ++n;
  }
  return n;
}

Rect triangle_bounds(const Frame& f, int t, bool* clipped) {
  const Eigen::Vector3i& tri = f.mesh->triangles[t];
  const Vec3 in[3] = {f.camera[tri[0]], f.camera[tri[1]], f.camera[tri[2]]};
  const int ids[3] = {tri[0], tri[1], tri[2]};
  Vec3 out[4];
  const int n = clip_near(in, ids, nullptr, 0, f.view.z_near, out, nullptr);
  *clipped = n > 0 && (in[0].z() < f.view.z_near || in[1].z() < f.view.z_near || in[2].z() < f.view.z_near);
  if (n < 3) return {};
  double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY, area2 = 0;
  Vec3 p[4];
  for (int k = 0; k < n; ++k) {
    p[k] = f.view.camera_to_pixel(out[k]);
    x0 = std::min(x0, p[k].x()), x1 = std::max(x1, p[k].x());
    y0 = std::min(y0, p[k].y()), y1 = std::max(y1, p[k].y());
  }
  for (int k = 0; k < n; ++k) area2 += p[k].x() * p[(k + 1) % n].y() - p[(k + 1) % n].x() * p[k].y();
  if (!std::isfinite(x0 + x1 + y0 + y1) || area2 == 0 || !std::isfinite(area2)) return {};
  const double w = f.view.width, h = f.view.height;
  Rect r;
  r.x0 = int(std::clamp(std::floor(x0), 0.0, w));
  r.y0 = int(std::clamp(std::floor(y0), 0.0, h));
  r.x1 = int(std::clamp(std::floor(x1) + 1, 0.0, w));
  r.y1 = int(std::clamp(std::floor(y1) + 1, 0.0, h));
  return r;
}

void rasterize_triangle(const Frame& f, int t, Tile& tile) {
  ScreenTriangle proto;
  proto.source = t;
  if (!facing(f, t, proto.flat_normal, proto.normal_sign)) return;
  proto.layers = tile.layer_ids.size();
  f.layers_at.of_triangle(f.mesh->triangles[t], tile.layer_ids);
  const std::span<const int> active(tile.layer_ids.data() + proto.layers, tile.layer_ids.size() - proto.layers);
  const int m = proto.m = 3 + 3 * int(active.size());
  tile.scratch.resize(size_t(7 * m));
  double* in_attrs = tile.scratch.data();
  double* out_attrs = in_attrs + 3 * m;
  gather_attributes(f, t, active, in_attrs);
  const Eigen::Vector3i& tri = f.mesh->triangles[t];
  const Vec3 in[3] = {f.camera[tri[0]], f.camera[tri[1]], f.camera[tri[2]]};
  const int ids[3] = {tri[0], tri[1], tri[2]};
  Vec3 out[4];
  const int n = clip_near(in, ids, in_attrs, m, f.view.z_near, out, out_attrs);
  Vec3 pix[4];
  for (int k = 0; k < n; ++k) pix[k] = f.view.camera_to_pixel(out[k]);
  for (int fan = 1; fan + 1 < n; ++fan) {  // (0, 1, 2) and (0, 2, 3)
    ScreenTriangle s = proto;
    const int v[3] = {0, fan, fan + 1};
    for (int k = 0; k < 3; ++k) {
      s.x[k] = pix[v[k]].x();
      s.y[k] = pix[v[k]].y();
      s.q[k] = 1.0 / pix[v[k]].z();
    }
    if (!setup(s)) continue;
    s.attrs = tile.pool.size();
    for (int k = 0; k < 3; ++k)
      for (int d = 0; d < m; ++d) tile.pool.push_back(out_attrs[v[k] * m + d] * s.q[k]);
    tile.triangles.push_back(s);
    cover(s, int(tile.triangles.size()) - 1, tile);
  }
}

}  // namespace blobtex::render_detail

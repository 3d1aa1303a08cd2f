// Texture layers of a mesh: per-vertex lookups in dense and sparse layers, and which layers
// weigh at each vertex.
#include "internal.hpp"

#include <algorithm>

namespace blobtex {

namespace {
// The entry of vertex v in a sparse layer's ascending `points`, or −1.
std::ptrdiff_t entry_of(const std::vector<int>& points, int v) {
  const auto it = std::lower_bound(points.begin(), points.end(), v);
  return it != points.end() && *it == v ? it - points.begin() : -1;
}
}  // namespace

Vec2 TextureLayer::uv(const std::vector<Vec2>& mesh_uvs, int v) const {
  const std::vector<Vec2>& all = uvs ? *uvs : mesh_uvs;
  if (!points) return all[size_t(v)];
  const std::ptrdiff_t e = entry_of(*points, v);
  return e < 0 ? Vec2::Zero() : all[size_t(e)];
}

double TextureLayer::weight(int v) const {
  if (!weights) return points && entry_of(*points, v) < 0 ? 0.0 : 1.0;
  if (!points) return double((*weights)[size_t(v)]);
  const std::ptrdiff_t e = entry_of(*points, v);
  return e < 0 ? 0.0 : double((*weights)[size_t(e)]);
}

namespace render_detail {

VertexLayers vertex_layers(const RasterInput& in) {
  VertexLayers out;
  const size_t nv = in.mesh->positions.size();
  // Calls `f(l, v)` for every vertex v where weighted layer l has weight > 0, layer by layer.
  const auto each = [&](const auto& f) {
    for (size_t l = 0; l < in.layers.size(); ++l) {
      const TextureLayer& layer = in.layers[l];
      if (!layer.weights) continue;
      const std::vector<float>& w = *layer.weights;
      for (size_t e = 0; e < w.size(); ++e)
        if (w[e] > 0) f(int(l), layer.points ? size_t((*layer.points)[e]) : e);
    }
  };
  for (size_t l = 0; l < in.layers.size(); ++l)
    if (!in.layers[l].weights) out.always.push_back(int(l));
  out.offsets.assign(nv + 1, 0);
  each([&](int, size_t v) { ++out.offsets[v + 1]; });
  for (size_t v = 0; v < nv; ++v) out.offsets[v + 1] += out.offsets[v];
  out.ids.resize(out.offsets[nv]);
  std::vector<std::uint32_t> next(out.offsets.begin(), out.offsets.end() - 1);
  each([&](int l, size_t v) { out.ids[next[v]++] = l; });  // layer order: each vertex's list ascends
  return out;
}

void VertexLayers::of_triangle(const Eigen::Vector3i& tri, std::vector<int>& out) const {
  const size_t start = out.size();
  out.insert(out.end(), always.begin(), always.end());
  if (ids.empty()) return;  // no weighted layers (one uv set): nothing to merge
  for (int k = 0; k < 3; ++k)
    out.insert(out.end(), ids.begin() + offsets[size_t(tri[k])], ids.begin() + offsets[size_t(tri[k]) + 1]);
  const auto first = out.begin() + std::ptrdiff_t(start);
  std::sort(first, out.end());
  out.erase(std::unique(first, out.end()), out.end());
}

}  // namespace render_detail
}  // namespace blobtex

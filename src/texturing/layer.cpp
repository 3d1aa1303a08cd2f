// UvLayer: reading dense and sparse layers alike (texturing.hpp).
#include "blobtex/texturing.hpp"

#include <algorithm>

namespace blobtex {

std::ptrdiff_t UvLayer::entry(std::size_t k) const {
  if (!sparse) return static_cast<std::ptrdiff_t>(k);
  const auto it = std::lower_bound(points.begin(), points.end(), static_cast<int>(k));
  return it != points.end() && *it == static_cast<int>(k) ? it - points.begin() : -1;
}

Vec2 UvLayer::uv_at(std::size_t k) const {
  const std::ptrdiff_t e = entry(k);
  return e < 0 ? Vec2::Zero() : uvs[static_cast<std::size_t>(e)];
}

float UvLayer::weight_at(std::size_t k) const {
  const std::ptrdiff_t e = entry(k);
  if (e < 0) return 0.0f;
  return weights.empty() ? 1.0f : weights[static_cast<std::size_t>(e)];
}

std::vector<Vec2> UvLayer::dense_uvs(std::size_t count) const {
  if (!sparse) return uvs;
  std::vector<Vec2> out(count, Vec2::Zero());
  for (std::size_t e = 0; e < points.size(); ++e) out[static_cast<std::size_t>(points[e])] = uvs[e];
  return out;
}

PointLayers point_layers(const TexturingResult& result, std::size_t points) {
  PointLayers out;
  out.offsets.assign(points + 1, 0);
  const auto each = [&](const auto& f) {  // f(layer, point, entry), layer by layer
    for (std::size_t l = 0; l < result.layers.size(); ++l) {
      const UvLayer& layer = result.layers[l];
      if (!layer.sparse) {
        for (std::size_t k = 0; k < points; ++k) f(l, k, k);
      } else {
        for (std::size_t e = 0; e < layer.points.size(); ++e) f(l, static_cast<std::size_t>(layer.points[e]), e);
      }
    }
  };
  each([&](std::size_t, std::size_t k, std::size_t) { ++out.offsets[k + 1]; });
  for (std::size_t k = 0; k < points; ++k) out.offsets[k + 1] += out.offsets[k];
  out.layer.resize(out.offsets[points]);
  out.entry.resize(out.offsets[points]);
  std::vector<std::size_t> next(out.offsets.begin(), out.offsets.end() - 1);
  each([&](std::size_t l, std::size_t k, std::size_t e) {
    out.layer[next[k]] = static_cast<int>(l);
    out.entry[next[k]++] = e;
  });
  return out;
}

}  // namespace blobtex

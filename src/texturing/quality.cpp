// The ghosting measure of color blending (DESIGN §2).
#include "blobtex/texturing.hpp"

namespace blobtex {

double ghosting(const TriangleMesh& mesh, const TexturingResult& result, const std::map<std::string, Texture>& textures) {
  if (result.layers.size() < 2 || mesh.positions.empty()) return 0;
  std::vector<double> area(mesh.positions.size(), 0.0);
  for (const auto& t : mesh.triangles) {
    const double a = 0.5 * (mesh.positions[t[1]] - mesh.positions[t[0]]).cross(mesh.positions[t[2]] - mesh.positions[t[0]]).norm();
    for (int c = 0; c < 3; ++c) area[t[c]] += a / 3;
  }
  std::vector<const Texture*> tex;
  for (const UvLayer& l : result.layers) {
    auto it = textures.find(l.texture);
    tex.push_back(it == textures.end() ? nullptr : &it->second);
  }
  double total = 0, weighted = 0;
  const PointLayers held = point_layers(result, mesh.positions.size());
  std::vector<Color> colors(result.layers.size());
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
    double wsum = 0;
    Color mean = Color::Zero();
    // The layers that hold v, ascending: those that do not weigh 0 there.
    const auto weight = [&](std::size_t j) {
      const UvLayer& l = result.layers[std::size_t(held.layer[j])];
      return l.weights.empty() ? 1.0f : l.weights[held.entry[j]];
    };
    for (std::size_t j = held.offsets[v]; j < held.offsets[v + 1]; ++j) {
      const std::size_t l = std::size_t(held.layer[j]);
      const float w = weight(j);
      if (w <= 0 || !tex[l]) continue;
      const UvLayer& layer = result.layers[l];
      colors[l] = tex[l]->sample(layer.uvs[held.entry[j]], 0, layer.periodic, layer.periodic && layer.periodic_v);
      mean += w * colors[l];
      wsum += w;
    }
    if (wsum <= 0) continue;
    mean /= static_cast<float>(wsum);
    double spread = 0;
    for (std::size_t j = held.offsets[v]; j < held.offsets[v + 1]; ++j) {
      const std::size_t l = std::size_t(held.layer[j]);
      const float w = weight(j);
      if (w <= 0 || !tex[l]) continue;
      spread += (w / wsum) * (colors[l] - mean).norm();
    }
    weighted += area[v] * spread;
    total += area[v];
  }
  return total > 0 ? weighted / total : 0;
}

}  // namespace blobtex

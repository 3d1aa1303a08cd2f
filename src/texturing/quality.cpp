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
  std::vector<Color> colors(result.layers.size());
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
    double wsum = 0;
    Color mean = Color::Zero();
    for (std::size_t l = 0; l < result.layers.size(); ++l) {
      const float w = result.layers[l].weights.empty() ? 1.0f : result.layers[l].weights[v];
      if (w <= 0 || !tex[l]) continue;
      colors[l] = tex[l]->sample(result.layers[l].uvs[v]);
      mean += w * colors[l];
      wsum += w;
    }
    if (wsum <= 0) continue;
    mean /= static_cast<float>(wsum);
    double spread = 0;
    for (std::size_t l = 0; l < result.layers.size(); ++l) {
      const float w = result.layers[l].weights.empty() ? 1.0f : result.layers[l].weights[v];
      if (w <= 0 || !tex[l]) continue;
      spread += (w / wsum) * (colors[l] - mean).norm();
    }
    weighted += area[v] * spread;
    total += area[v];
  }
  return total > 0 ? weighted / total : 0;
}

}  // namespace blobtex

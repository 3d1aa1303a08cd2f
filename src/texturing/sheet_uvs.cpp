// Crease vertices' texture coordinates, one set per side of the crease (texturing.hpp).
#include "blobtex/texturing.hpp"

#include <array>
#include <map>

namespace blobtex {

void trace_sheet_uvs(const Scene& scene, const Field& field, double time, TriangleMesh& mesh,
                     TexturingResult& texturing, const Progress& progress) {
  const std::size_t n = mesh.positions.size();
  if (mesh.sheet_normals.size() != n || texturing.layers.size() != 1) return;
  const UvLayer& layer = texturing.layers[0];
  if (layer.sparse || layer.uvs.size() != n) return;
  // (vertex, side) → its start point's index; the start lies just inside the first triangle met.
  std::map<std::pair<int, int>, int> start;
  std::vector<Vec3> points;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const auto& p = mesh.positions;
    Vec3 face = (p[t[1]] - p[t[0]]).cross(p[t[2]] - p[t[0]]);
    if (face.dot(mesh.normals[t[0]] + mesh.normals[t[1]] + mesh.normals[t[2]]) < 0) face = -face;
    const Vec3 centroid = (p[t[0]] + p[t[1]] + p[t[2]]) / 3;
    for (int k = 0; k < 3; ++k) {
      const int side = corner_sheet(mesh, t, k, face);
      if (side < 0 || !start.emplace(std::pair(t[k], side), static_cast<int>(points.size())).second) continue;
      const Vec3 inside = p[t[k]] + 1e-3 * (centroid - p[t[k]]);
      const Vec3 on = project_to_surface(field, inside, 4);
      points.push_back(on.allFinite() && (on - inside).norm() <= (centroid - p[t[k]]).norm() ? on : inside);
    }
  }
  if (points.empty()) return;
  TexturingOptions options;
  options.progress.cancel = progress.cancel;
  const TexturingResult traced = compute_texture_coordinates(scene, field, time, points, options);
  texturing.counts.add(traced.counts);
  mesh.sheet_uvs.assign(n, {Vec2::Zero(), Vec2::Zero()});
  for (std::size_t v = 0; v < n; ++v)
    if (!mesh.sheet_normals[v][0].isZero()) mesh.sheet_uvs[v] = {layer.uvs[v], layer.uvs[v]};
  for (const auto& [key, index] : start) mesh.sheet_uvs[key.first][key.second] = traced.layers.at(0).uvs[index];
}

}  // namespace blobtex

#include "mesh/edge_split.hpp"

#include <array>

namespace blobtex::mesh_detail {

std::vector<int> split_triangles(TriangleMesh& mesh, const std::vector<int>& active,
                                 const std::unordered_map<std::uint64_t, int>& mid) {
  std::vector<int> made;
  const auto& p = mesh.positions;
  auto& tris = mesh.triangles;
  const auto put = [&](int slot, int a, int b, int c) {
    if (slot >= 0) tris[slot] = Eigen::Vector3i(a, b, c);
    else tris.emplace_back(a, b, c);
    made.push_back(slot >= 0 ? slot : static_cast<int>(tris.size()) - 1);
  };
  // Only a triangle with two ends of split edges can hold one: the others are passed by cheaply.
  std::vector<char> end(mesh.positions.size(), 0);
  for (const auto& [k, v] : mid) end[key_first(k)] = end[key_second(k)] = 1;
  for (int f : active) {
    const Eigen::Vector3i t = tris[f];
    if (end[t[0]] + end[t[1]] + end[t[2]] < 2) continue;
    std::array<int, 3> m{-1, -1, -1};  // m[c]: midpoint of edge (t[c], t[c+1])
    int count = 0;
    for (int c = 0; c < 3; ++c) {
      auto it = mid.find(edge_key(t[c], t[(c + 1) % 3]));
      if (it != mid.end()) m[c] = it->second, ++count;
    }
    if (count == 0) continue;
    if (count == 3) {
      put(f, t[0], m[0], m[2]);
      put(-1, m[0], t[1], m[1]);
      put(-1, m[2], m[1], t[2]);
      put(-1, m[0], m[1], m[2]);
      continue;
    }
    // Rotate so that edge (v0, v1) is split and, with two splits, (v1, v2) is the other one.
    int r = 0;
    if (count == 1) {
      while (m[r] < 0) ++r;
    } else {
      while (!(m[r] >= 0 && m[(r + 1) % 3] >= 0)) ++r;
    }
    const int v0 = t[r], v1 = t[(r + 1) % 3], v2 = t[(r + 2) % 3];
    const int m0 = m[r], m1 = m[(r + 1) % 3];
    if (count == 1) {
      put(f, v0, m0, v2);
      put(-1, m0, v1, v2);
      continue;
    }
    put(f, m0, v1, m1);
    // The quad v0, m0, m1, v2 is cut along its shorter diagonal.
    if ((p[v0] - p[m1]).squaredNorm() <= (p[m0] - p[v2]).squaredNorm()) {
      put(-1, v0, m0, m1);
      put(-1, v0, m1, v2);
    } else {
      put(-1, v0, m0, v2);
      put(-1, m0, m1, v2);
    }
  }
  return made;
}

}  // namespace blobtex::mesh_detail

// Splitting a triangle mesh's edges at new vertices, keeping it watertight and its winding
// (fault refinement, crease refinement).
#pragma once

#include "blobtex/mesh.hpp"

#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

namespace blobtex::mesh_detail {

// An undirected edge as one key: the smaller vertex index in the high half.
inline std::uint64_t edge_key(int a, int b) {
  if (a > b) std::swap(a, b);
  return (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint32_t>(b);
}
inline int key_first(std::uint64_t k) { return static_cast<int>(k >> 32); }
inline int key_second(std::uint64_t k) { return static_cast<int>(k & 0xffffffffu); }

// Replaces each active triangle that has split edges by the 2, 3 or 4 triangles that use the
// edges' new vertices, in the same winding (the first in its slot, the others appended); `mid`
// maps an edge key to its new vertex. Returns the triangles made (a next pass's active ones).
std::vector<int> split_triangles(TriangleMesh& mesh, const std::vector<int>& active,
                                 const std::unordered_map<std::uint64_t, int>& mid);

}  // namespace blobtex::mesh_detail

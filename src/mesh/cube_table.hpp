// Marching-cubes case table, generated at start-up by tracing the surface's polygons around
// the cube (no hand-typed 256-case table).
//
// Conventions. Corner c sits at offset (c & 1, c >> 1 & 1, c >> 2 & 1). Edge e runs along axis
// a = e / 4 from its lower corner, whose coordinates on axes (a+1)%3 and (a+2)%3 are e & 1 and
// e >> 1 & 1. Face f = 2d + s is the face at coordinate s on axis d; its bilinear corners are
// taken in (u, v) = axes ((d+1)%3, (d+2)%3) order, so both cells sharing a face see the same
// four values in the same order. Bit c of a configuration is set when corner c is inside.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace blobtex::mesh_detail {

struct CubeEdge {
  int axis;
  int corner0, corner1;  // corner1 = corner0 + the unit step along axis
};

// One table entry: closed loops of crossed edges, each oriented counter-clockwise seen from
// outside (F < iso), the loops stored one after another in `edges`.
struct CubeCase {
  std::uint8_t loop_count = 0;
  std::array<std::uint8_t, 4> loop_length{};
  std::array<std::uint8_t, 12> edges{};
  // Bit k set: the fan from the loop's k-th vertex uses no diagonal between two vertices that
  // lie on a common cube face (such a diagonal could be shared with the neighbouring cell).
  // Zero for a loop of ≥ 4 vertices: triangulate it around an added centre vertex.
  std::array<std::uint16_t, 4> apex_mask{};
};

// The tables are constexpr (edges, faces) or built once (cases), and inline to look up: the
// polygonizer asks for them per crossed cell.
inline constexpr std::array<CubeEdge, 12> kCubeEdges = [] {
  std::array<CubeEdge, 12> out{};
  for (int e = 0; e < 12; ++e) {
    const int axis = e / 4;
    const int c0 = (e & 1) << (axis + 1) % 3 | (e >> 1 & 1) << (axis + 2) % 3;
    out[e] = {axis, c0, c0 | 1 << axis};
  }
  return out;
}();
inline constexpr std::array<std::array<int, 4>, 6> kFaceCorners = [] {
  std::array<std::array<int, 4>, 6> out{};
  for (int f = 0; f < 6; ++f) {
    const int d = f / 2, u = (d + 1) % 3, v = (d + 2) % 3;
    for (int k = 0; k < 4; ++k) out[f][k] = (f & 1) << d | (k & 1) << u | (k >> 1) << v;
  }
  return out;
}();

inline const std::array<CubeEdge, 12>& cube_edges() { return kCubeEdges; }
// The corners of face f in (u, v) order: (0,0), (1,0), (0,1), (1,1).
inline const std::array<std::array<int, 4>, 6>& face_corners() { return kFaceCorners; }

// Only the ambiguous faces' bits of `joined` matter: each configuration stores 2^(its
// ambiguous faces) cases, the joined bits of those faces packed in face order.
struct CubeTable {
  std::array<int, 257> offset{};
  std::array<std::uint8_t, 256> ambiguous{};
  std::vector<CubeCase> cases;

  const CubeCase& lookup(int config, int joined) const {
    const int amb = ambiguous[config];
    int packed = 0;
    for (int f = 0, b = 0; amb >> f; ++f)
      if (amb >> f & 1) packed |= (joined >> f & 1) << b++;
    return cases[offset[config] + packed];
  }
};
const CubeTable& cube_table();

// Faces of a configuration whose two inside corners are diagonal (6-bit mask).
inline int ambiguous_faces(int config) { return cube_table().ambiguous[config]; }
// The loops of `config` given, for its ambiguous faces, whether the inside corners are joined
// across the face (bit f of `joined`; other bits ignored).
inline const CubeCase& cube_case(int config, int joined) { return cube_table().lookup(config, joined); }

}  // namespace blobtex::mesh_detail

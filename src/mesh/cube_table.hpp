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

const std::array<CubeEdge, 12>& cube_edges();
// The corners of face f in (u, v) order: (0,0), (1,0), (0,1), (1,1).
const std::array<std::array<int, 4>, 6>& face_corners();
// Faces of a configuration whose two inside corners are diagonal (6-bit mask).
int ambiguous_faces(int config);
// The loops of `config` given, for its ambiguous faces, whether the inside corners are joined
// across the face (bit f of `joined`; other bits ignored).
const CubeCase& cube_case(int config, int joined);

}  // namespace blobtex::mesh_detail

#include "mesh/cube_table.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <stdexcept>
#include <utility>
#include <vector>

namespace blobtex::mesh_detail {
namespace {

int bit(int corner, int axis) { return corner >> axis & 1; }

int edge_between(int c0, int c1) {
  const int axis = __builtin_ctz(c0 ^ c1);
  const int lower = c0 < c1 ? c0 : c1;
  return 4 * axis + bit(lower, (axis + 1) % 3) + 2 * bit(lower, (axis + 2) % 3);
}

Eigen::Vector3d corner_point(int c) { return {double(bit(c, 0)), double(bit(c, 1)), double(bit(c, 2))}; }

Eigen::Vector3d edge_midpoint(int e) {
  const CubeEdge& edge = cube_edges()[e];
  return 0.5 * (corner_point(edge.corner0) + corner_point(edge.corner1));
}

// The two faces an edge lies on, as a 6-bit mask.
int edge_faces(int e) {
  const CubeEdge& edge = cube_edges()[e];
  int mask = 0;
  for (int d = 0; d < 3; ++d)
    if (d != edge.axis) mask |= 1 << (2 * d + bit(edge.corner0, d));
  return mask;
}

// Corners of face f in cyclic order around it.
std::array<int, 4> face_cycle(int f) {
  const auto& q = face_corners()[f];
  return {q[0], q[1], q[3], q[2]};
}

struct Tracer {
  int config;
  std::array<int, 12> next;

  bool inside(int c) const { return config >> c & 1; }

  // Adds the directed segment e1 → e2 on face f, oriented so that the surface's outside is on
  // the right of the segment seen from outside the cube; `ref` is a corner off the segment.
  void add(int f, int e1, int e2, int ref) {
    const int d = f / 2;
    Eigen::Vector3d n = Eigen::Vector3d::Zero();
    n[d] = (f & 1) ? 1.0 : -1.0;
    const Eigen::Vector3d m1 = edge_midpoint(e1), m2 = edge_midpoint(e2);
    const double side = n.cross(m2 - m1).dot(corner_point(ref) - 0.5 * (m1 + m2));
    if ((side < 0) != inside(ref)) std::swap(e1, e2);
    if (next[e1] != -1) throw std::logic_error("cube table: edge leaves twice");
    next[e1] = e2;
  }

  void trace_face(int f, bool joined) {
    const std::array<int, 4> c = face_cycle(f);
    std::array<int, 4> e;  // e[k] joins c[k] and c[k+1]
    int count = 0;
    for (int k = 0; k < 4; ++k) {
      e[k] = edge_between(c[k], c[(k + 1) % 4]);
      count += inside(c[k]);
    }
    const auto cut = [&](int k) { add(f, e[(k + 3) % 4], e[k], c[k]); };  // segment around c[k]
    if (count == 0 || count == 4) return;
    if (count == 1 || count == 3) {
      for (int k = 0; k < 4; ++k)
        if (inside(c[k]) == (count == 1)) cut(k);
      return;
    }
    if (inside(c[0]) == inside(c[2])) {  // ambiguous: cut off the corners not joined
      for (int k = 0; k < 4; ++k)
        if (inside(c[k]) != joined) cut(k);
      return;
    }
    std::array<int, 2> crossed;
    int n = 0;
    for (int k = 0; k < 4; ++k)
      if (inside(c[k]) != inside(c[(k + 1) % 4])) crossed[n++] = e[k];
    add(f, crossed[0], crossed[1], c[0]);
  }

  CubeCase chain() const {
    CubeCase out;
    std::array<bool, 12> used{};
    int total = 0;
    for (int start = 0; start < 12; ++start) {
      if (next[start] == -1 || used[start]) continue;
      const int first = total;
      for (int e = start; !used[e]; e = next[e]) {
        if (next[e] == -1) throw std::logic_error("cube table: open loop");
        used[e] = true;
        out.edges[total++] = static_cast<std::uint8_t>(e);
      }
      const int length = total - first;
      out.loop_length[out.loop_count] = static_cast<std::uint8_t>(length);
      out.apex_mask[out.loop_count] = apex_mask(&out.edges[first], length);
      ++out.loop_count;
    }
    return out;
  }

  static std::uint16_t apex_mask(const std::uint8_t* loop, int length) {
    std::uint16_t mask = 0;
    for (int k = 0; k < length; ++k) {
      bool ok = true;
      for (int j = 0; j < length && ok; ++j) {
        const bool neighbour = j == k || j == (k + 1) % length || (j + 1) % length == k;
        if (!neighbour && (edge_faces(loop[k]) & edge_faces(loop[j]))) ok = false;
      }
      if (ok) mask |= std::uint16_t(1u << k);
    }
    return mask;
  }
};

int face_ambiguity(int config);

CubeTable build_table() {
  CubeTable t;
  for (int config = 0; config < 256; ++config) {
    t.ambiguous[config] = static_cast<std::uint8_t>(face_ambiguity(config));
    t.offset[config + 1] = t.offset[config] + (1 << __builtin_popcount(t.ambiguous[config]));
  }
  t.cases.resize(t.offset[256]);
  for (int config = 0; config < 256; ++config) {
    const int amb = t.ambiguous[config];
    for (int packed = 0; packed < (1 << __builtin_popcount(amb)); ++packed) {
      int joined = 0;
      for (int f = 0, b = 0; f < 6; ++f)
        if (amb >> f & 1) joined |= (packed >> b++ & 1) << f;
      Tracer tracer{config, {}};
      tracer.next.fill(-1);
      for (int f = 0; f < 6; ++f) tracer.trace_face(f, joined >> f & 1);
      t.cases[t.offset[config] + packed] = tracer.chain();
    }
  }
  return t;
}

}  // namespace

namespace {
int face_ambiguity(int config) {
  int mask = 0;
  for (int f = 0; f < 6; ++f) {
    const auto& q = face_corners()[f];
    const int a = config >> q[0] & 1, b = config >> q[1] & 1, c = config >> q[2] & 1, d = config >> q[3] & 1;
    if (a == d && b == c && a != b) mask |= 1 << f;
  }
  return mask;
}
}  // namespace

const CubeTable& cube_table() {
  static const CubeTable t = build_table();
  return t;
}

}  // namespace blobtex::mesh_detail

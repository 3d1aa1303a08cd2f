// Private to the polygonizer: which fan triangulates a cell's vertex loop.
#pragma once

#include "blobtex/mesh.hpp"

#include <algorithm>
#include <array>
#include <utility>

namespace blobtex::mesh_detail {

// A triangle's quality, squared and without the constant: |(b − a)×(c − a)|² / (|ab|² + |bc|² +
// |ca|²)², which is 1/12 for an equilateral triangle and orders triangles as the quality
// 2√3 |(b − a)×(c − a)| / (|ab|² + |bc|² + |ca|²) does, with no square root. 0 when degenerate.
[[gnu::always_inline]] inline double quality_measure(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double ux = b.x() - a.x(), uy = b.y() - a.y(), uz = b.z() - a.z();
  const double vx = c.x() - a.x(), vy = c.y() - a.y(), vz = c.z() - a.z();
  const double wx = c.x() - b.x(), wy = c.y() - b.y(), wz = c.z() - b.z();
  const double l2 = (ux * ux + uy * uy + uz * uz) + (vx * vx + vy * vy + vz * vz) + (wx * wx + wy * wy + wz * wz);
  const double nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
  return l2 > 0 ? (nx * nx + ny * ny + nz * nz) / (l2 * l2) : 0.0;
}

// The apex whose fan over the loop g[0 … m−1] (3 ≤ m ≤ 12) has the best worst triangle, among
// the apexes of `mask` (not empty). Fan a is the triangles (a, a+t, a+t+1), t = 1 … m−2. Its
// first and last are the ears at a+1 and a−1, which the fans from a+2 and a−2 share, so each
// ear is measured once. A shared ear is often both fans' worst triangle: then their second
// worst decides, and on a tie of both the lowest apex.
inline int best_fan(const Vec3* g, int m, unsigned mask) {
  int best = __builtin_ctz(mask);
  if (m == 3 || !(mask & (mask - 1))) return best;
  if (m == 4) {  // two triangulations: diagonal 0–2 (fans 0 and 2) and diagonal 1–3 (fans 1 and 3)
    const unsigned even = mask & 0b0101, odd = mask & 0b1010;
    if (!even || !odd) return best;
    std::array<double, 4> e;
    for (int c = 0; c < 4; ++c) e[c] = quality_measure(g[(c + 3) & 3], g[c], g[(c + 1) & 3]);
    const double w02 = std::min(e[1], e[3]), n02 = std::max(e[1], e[3]);
    const double w13 = std::min(e[0], e[2]), n13 = std::max(e[0], e[2]);
    if (w13 == w02 && n13 == n02) return best;
    return __builtin_ctz(w13 > w02 || (w13 == w02 && n13 > n02) ? odd : even);
  }
  const auto wrap = [m](int v) { return v < m ? v : v - m; };  // v mod m, v ∈ [0, 2m)
  std::array<double, 12> ear;  // ear[c] = (c−1, c, c+1)
  for (int c = 0; c < m; ++c) ear[c] = quality_measure(g[wrap(c + m - 1)], g[c], g[wrap(c + 1)]);
  // Every fan's worst and second worst first, then the choice: its branches mispredict, and a
  // flush would throw away the divisions still in flight.
  std::array<double, 12> worst, next;
  for (unsigned rest = mask; rest; rest &= rest - 1) {
    const int a = __builtin_ctz(rest);
    const double e1 = ear[wrap(a + 1)], e2 = ear[wrap(a + m - 1)];
    double w = std::min(e1, e2), n = std::max(e1, e2);
    for (int t = 2; t + 2 < m; ++t) {
      const double q = quality_measure(g[a], g[wrap(a + t)], g[wrap(a + t + 1)]);
      n = std::min(n, std::max(w, q));
      w = std::min(w, q);
    }
    worst[a] = w, next[a] = n;
  }
  for (unsigned rest = mask & (mask - 1); rest; rest &= rest - 1) {
    const int a = __builtin_ctz(rest);
    if (worst[a] > worst[best] || (worst[a] == worst[best] && next[a] > next[best])) best = a;
  }
  return best;
}

}  // namespace blobtex::mesh_detail

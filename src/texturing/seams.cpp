// Seam splitting for export and the stretch measures of a uv map.
// GCC 12 warns (-Wmaybe-uninitialized, ~130 times) inside its AVX-512 intrinsics' headers where
// Eigen's JacobiSVD is instantiated with -march=native: false positives, silenced before any
// header is read (the warnings carry the headers' locations).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "blobtex/render.hpp"
#include "blobtex/texturing.hpp"

#include <Eigen/SVD>

#include <cmath>
#include <map>

namespace blobtex {

TriangleMesh split_seams(const TriangleMesh& mesh, bool periodic, bool poles, bool periodic_v) {
  TriangleMesh out = mesh;
  if (!periodic || mesh.uvs.empty()) return out;
  // A vertex may need several uv copies (one per distinct unwrapped value around a seam).
  std::map<std::pair<int, std::pair<double, double>>, int> copies;
  for (auto& tri : out.triangles) {
    std::array<Vec2, 3> uv = {mesh.uvs[tri[0]], mesh.uvs[tri[1]], mesh.uvs[tri[2]]};
    unwrap_triangle_uv(uv, poles, periodic_v);
    for (int k = 0; k < 3; ++k) {
      const int v = tri[k];
      if (uv[k] == mesh.uvs[v]) continue;
      auto key = std::make_pair(v, std::make_pair(uv[k].x(), uv[k].y()));
      auto it = copies.find(key);
      if (it == copies.end()) {
        const int copy = static_cast<int>(out.positions.size());
        out.positions.push_back(mesh.positions[v]);
        if (!mesh.normals.empty()) out.normals.push_back(mesh.normals[v]);
        if (!mesh.sheet_normals.empty()) out.sheet_normals.push_back(mesh.sheet_normals[v]);
        out.uvs.push_back(uv[k]);
        it = copies.emplace(key, copy).first;
      }
      tri[k] = it->second;
    }
  }
  return out;
}

namespace {

// One triangle's contribution to the stretch measures, before the degeneracy test that needs the
// whole mesh's area ratio.
struct StretchTriangle {
  double a3, a_uv, l2sq, gamma_max, conformal;
};

// The triangles' stretch terms; seam and plainly degenerate ones are counted in `m` instead.
std::vector<StretchTriangle> stretch_triangles(const TriangleMesh& mesh, bool periodic, bool poles, bool periodic_v,
                                               StretchMeasures& m) {
  std::vector<StretchTriangle> tris;
  tris.reserve(mesh.triangles.size());
  for (const auto& t : mesh.triangles) {
    const Vec3 p0 = mesh.positions[t[0]], p1 = mesh.positions[t[1]], p2 = mesh.positions[t[2]];
    std::array<Vec2, 3> uv = {mesh.uvs[t[0]], mesh.uvs[t[1]], mesh.uvs[t[2]]};
    if (periodic) {
      const std::array<Vec2, 3> before = uv;
      unwrap_triangle_uv(uv, poles, periodic_v);
      if (uv != before) { ++m.seam; continue; }
    }
    const Vec2 e1 = uv[1] - uv[0], e2 = uv[2] - uv[0];
    const double a_uv = 0.5 * (e1.x() * e2.y() - e1.y() * e2.x());
    const Vec3 n3 = (p1 - p0).cross(p2 - p0);
    const double a3 = 0.5 * n3.norm();
    if (std::abs(a_uv) < 1e-300 || a3 < 1e-300) { ++m.degenerate; continue; }
    // Jacobian of the map uv → 3D: columns ∂p/∂u, ∂p/∂v (Sander et al.).
    Eigen::Matrix<double, 3, 2> J;
    const double inv = 1 / (2 * a_uv);
    J.col(0) = ((p1 - p0) * e2.y() - (p2 - p0) * e1.y()) * inv;
    J.col(1) = ((p2 - p0) * e1.x() - (p1 - p0) * e2.x()) * inv;
    // A sliver that passed the area test may still overflow J (JacobiSVD then returns garbage)
    // or give γ = 0: degenerate too, or the means would be inf.
    if (!J.allFinite()) { ++m.degenerate; continue; }
    const Eigen::Vector2d sv = Eigen::JacobiSVD<Eigen::Matrix<double, 3, 2>>(J).singularValues();
    const double G = sv[0], g = sv[1];
    if (!(g > 0)) { ++m.degenerate; continue; }
    tris.push_back({a3, a_uv, 0.5 * (G * G + g * g), G, G / g});
  }
  return tris;
}

}  // namespace

StretchMeasures measure_stretch(const TriangleMesh& mesh, bool periodic, bool poles, bool periodic_v) {
  StretchMeasures m;
  if (mesh.uvs.empty()) return m;
  const std::vector<StretchTriangle> all = stretch_triangles(mesh, periodic, poles, periodic_v, m);
  // A uv triangle flattened to a line (marching cubes' flat cap at a capsule's tip: three vertices
  // of one v) keeps a uv area of rounding error, which stretch_triangles' absolute test lets through, and
  // whose Γ/γ then reaches 1e17. Scale-free: a triangle is degenerate when its uv/3D area ratio is
  // below StretchMeasures::kNegligibleArea times the mesh's mean ratio.
  double total3 = 0, total_uv = 0;
  for (const StretchTriangle& t : all) total3 += t.a3, total_uv += std::abs(t.a_uv);
  const double least = StretchMeasures::kNegligibleArea * (total3 > 0 ? total_uv / total3 : 0);
  double area3 = 0, area_uv = 0, sum_l2 = 0, sum_conf = 0, max_gamma = 0;
  long long positive = 0, negative = 0;
  double area_positive = 0, area_negative = 0;
  for (const StretchTriangle& t : all) {
    if (std::abs(t.a_uv) < least * t.a3) { ++m.degenerate; continue; }
    // Orientation: counted per sign; the minority (by area) are the folded-over triangles.
    (t.a_uv < 0 ? negative : positive) += 1;
    (t.a_uv < 0 ? area_negative : area_positive) += t.a3;
    area3 += t.a3;
    area_uv += std::abs(t.a_uv);
    sum_l2 += t.a3 * t.l2sq;
    sum_conf += t.a3 * t.conformal;
    max_gamma = std::max(max_gamma, t.gamma_max);
    m.conformal_max = std::max(m.conformal_max, t.conformal);
  }
  // Some supports' parametrizations are mirror images of the outward winding (the sphere's v runs
  // from the north pole down); that is a property of the map, not a fold.
  m.mirrored = area_negative > area_positive;
  m.flipped = m.mirrored ? positive : negative;
  if (area3 <= 0) return m;
  // Normalize so that a map of uniform scale (area ratio) scores 1.
  const double norm = std::sqrt(area_uv / area3);
  m.l2 = std::sqrt(sum_l2 / area3) * norm;
  m.linf = max_gamma * norm;
  m.conformal_mean = sum_conf / area3;
  return m;
}

}  // namespace blobtex

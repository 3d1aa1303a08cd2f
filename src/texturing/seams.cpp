// Seam splitting for export and the stretch measures of a uv map.
// GCC 12 warns (-Wmaybe-uninitialized, ~130 times) inside its AVX-512 intrinsics' headers where
// Eigen's JacobiSVD is instantiated with -march=native: false positives, silenced before any
// header is read (the warnings carry the headers' locations).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "blobtex/render.hpp"
#include "blobtex/texturing.hpp"

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>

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

// A uv map to measure: per-vertex uvs over the mesh's positions, on some of its triangles.
struct UvMap {
  const TriangleMesh& mesh;
  const std::vector<Vec2>& uvs;  // per vertex
  bool periodic, poles, periodic_v;
};

// Triangle t's stretch terms, or nothing when it straddles the seam or is plainly degenerate
// (counted in `m` instead).
std::optional<StretchTriangle> stretch_triangle(const UvMap& map, const Eigen::Vector3i& t, StretchMeasures& m) {
  const std::vector<Vec3>& p = map.mesh.positions;
  const Vec3 p0 = p[t[0]], p1 = p[t[1]], p2 = p[t[2]];
  std::array<Vec2, 3> uv = {map.uvs[t[0]], map.uvs[t[1]], map.uvs[t[2]]};
  if (map.periodic) {
    const std::array<Vec2, 3> before = uv;
    unwrap_triangle_uv(uv, map.poles, map.periodic_v);
    if (uv != before) { ++m.seam; return std::nullopt; }
  }
  const Vec2 e1 = uv[1] - uv[0], e2 = uv[2] - uv[0];
  const double a_uv = 0.5 * (e1.x() * e2.y() - e1.y() * e2.x());
  const double a3 = 0.5 * (p1 - p0).cross(p2 - p0).norm();
  if (std::abs(a_uv) < 1e-300 || a3 < 1e-300) { ++m.degenerate; return std::nullopt; }
  // Jacobian of the map uv → 3D: columns ∂p/∂u, ∂p/∂v (Sander et al.).
  Eigen::Matrix<double, 3, 2> J;
  const double inv = 1 / (2 * a_uv);
  J.col(0) = ((p1 - p0) * e2.y() - (p2 - p0) * e1.y()) * inv;
  J.col(1) = ((p2 - p0) * e1.x() - (p1 - p0) * e2.x()) * inv;
  // A sliver that passed the area test may still overflow J (JacobiSVD then returns garbage)
  // or give γ = 0: degenerate too, or the means would be inf.
  if (!J.allFinite()) { ++m.degenerate; return std::nullopt; }
  const Eigen::Vector2d sv = Eigen::JacobiSVD<Eigen::Matrix<double, 3, 2>>(J).singularValues();
  const double G = sv[0], g = sv[1];
  if (!(g > 0)) { ++m.degenerate; return std::nullopt; }
  return StretchTriangle{a3, a_uv, 0.5 * (G * G + g * g), G, G / g};
}

// The measures over the triangles `which` (indices into the mesh's) that are not in `fault`.
StretchMeasures measure(const UvMap& map, const std::vector<int>& which, std::span<const int> fault) {
  StretchMeasures m;
  std::vector<StretchTriangle> all;
  all.reserve(which.size());
  for (int f : which) {
    if (std::binary_search(fault.begin(), fault.end(), f)) { ++m.fault; continue; }
    if (const auto t = stretch_triangle(map, map.mesh.triangles[f], m)) all.push_back(*t);
  }
  // A uv triangle flattened to a line (marching cubes' flat cap at a capsule's tip: three vertices
  // of one v) keeps a uv area of rounding error, which stretch_triangle's absolute test lets through, and
  // whose Γ/γ then reaches 1e17. Scale-free: a triangle is degenerate when its uv/3D area ratio is
  // below StretchMeasures::kNegligibleArea times the mesh's mean ratio.
  double total3 = 0, total_uv = 0;
  for (const StretchTriangle& t : all) total3 += t.a3, total_uv += std::abs(t.a_uv);
  const double least = StretchMeasures::kNegligibleArea * (total3 > 0 ? total_uv / total3 : 0);
  double area_uv = 0, sum_l2 = 0, sum_conf = 0, max_gamma = 0;
  long long positive = 0, negative = 0;
  double area_positive = 0, area_negative = 0;
  for (const StretchTriangle& t : all) {
    if (std::abs(t.a_uv) < least * t.a3) { ++m.degenerate; continue; }
    // Orientation: counted per sign; the minority (by area) are the folded-over triangles.
    (t.a_uv < 0 ? negative : positive) += 1;
    (t.a_uv < 0 ? area_negative : area_positive) += t.a3;
    ++m.measured;
    m.area += t.a3;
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
  m.flipped_area = m.area > 0 ? (m.mirrored ? area_positive : area_negative) / m.area : 0;
  if (m.area <= 0) return m;
  // Normalize so that a map of uniform scale (area ratio) scores 1.
  const double norm = std::sqrt(area_uv / m.area);
  m.l2 = std::sqrt(sum_l2 / m.area) * norm;
  m.linf = max_gamma * norm;
  m.conformal_mean = sum_conf / m.area;
  return m;
}

}  // namespace

StretchMeasures measure_stretch(const TriangleMesh& mesh, bool periodic, bool poles, bool periodic_v,
                                std::span<const int> fault) {
  if (mesh.uvs.empty()) return {};
  std::vector<int> every(mesh.triangles.size());
  for (std::size_t f = 0; f < every.size(); ++f) every[f] = static_cast<int>(f);
  return measure(UvMap{mesh, mesh.uvs, periodic, poles, periodic_v}, every, fault);
}

std::vector<StretchMeasures> measure_layer_stretch(const TriangleMesh& mesh, const TexturingResult& texturing) {
  std::vector<StretchMeasures> out;
  for (const UvLayer& layer : texturing.layers) {
    // The triangles where the layer holds every corner and dominates (mean α ≥ ½). Where its
    // weight is small its support may map the surface badly, and the texture hardly shows there.
    std::vector<int> shown;
    for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
      const Eigen::Vector3i& t = mesh.triangles[f];
      bool held = true;
      double weight = 0;
      for (int k = 0; k < 3; ++k) {
        held = held && layer.entry(static_cast<std::size_t>(t[k])) >= 0;
        weight += layer.weight_at(static_cast<std::size_t>(t[k]));
      }
      if (held && weight >= 1.5) shown.push_back(static_cast<int>(f));
    }
    const std::vector<Vec2> uvs = layer.dense_uvs(mesh.positions.size());
    out.push_back(measure(UvMap{mesh, uvs, layer.periodic, layer.poles, layer.periodic_v}, shown, {}));
  }
  return out;
}

}  // namespace blobtex

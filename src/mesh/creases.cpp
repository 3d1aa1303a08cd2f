// Crease refinement: splitting the edges that cross a sharp crease of S at the crease (mesh.hpp).
#include "blobtex/mesh.hpp"
#include "mesh/edge_split.hpp"

#include <Eigen/LU>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <chrono>

namespace blobtex {

namespace {

using mesh_detail::edge_key;
using mesh_detail::key_first;
using mesh_detail::key_second;

struct CreasePoint {
  Vec3 position = Vec3::Zero(), normal = Vec3::Zero();
  std::array<Vec3, 2> sheets{Vec3::Zero(), Vec3::Zero()};  // each sheet's own normal
  Vec3 on_edge = Vec3::Zero();  // where the edge itself changes sheet
  bool found = false;
};

// The crease point for the edge a → b (a on `sheet_a`, b on another sheet). The sheets' own
// fields, F with the one-hot choices held as at a and as at b (Field::crease_choices), are smooth
// across the crease, which is where both equal the iso-value. From the point where the chord
// changes sheet, Gauss–Newton on those two equations (the least-norm step) reaches it. Not found
// when the sheets meet tangentially, the iteration does not settle, or the point is not on S or
// not near the edge.
CreasePoint crease_point(const Field& field, const Vec3& a, const Vec3& b, std::uint64_t sheet_a, int bisections) {
  const double length = (b - a).norm(), iso = field.iso();
  double lo = 0, hi = 1;
  for (int i = 0; i < bisections; ++i) {
    const double t = 0.5 * (lo + hi);
    (field.sheet(a + t * (b - a)) == sheet_a ? lo : hi) = t;
  }
  const Vec3 on_edge = a + 0.5 * (lo + hi) * (b - a);
  Vec3 x = on_edge;
  const std::vector<int> held_a = field.crease_choices(a), held_b = field.crease_choices(b);
  FieldSample fa, fb;
  bool settled = false;
  for (int i = 0; i < 16 && !settled; ++i) {
    fa = field.sample(x, held_a);
    fb = field.sample(x, held_b);
    Eigen::Matrix<double, 2, 3> jacobian;
    jacobian << fa.gradient.transpose(), fb.gradient.transpose();
    const Eigen::Matrix2d normal_matrix = jacobian * jacobian.transpose();
    const double scale = fa.gradient.squaredNorm() * fb.gradient.squaredNorm();
    if (!(normal_matrix.determinant() > 1e-6 * scale)) return {};  // (nearly) tangent sheets
    const Vec3 step = jacobian.transpose() * (normal_matrix.inverse() * Eigen::Vector2d(fa.value - iso, fb.value - iso));
    x -= step;
    settled = step.norm() <= 1e-12 * length;
  }
  fa = field.sample(x, held_a);
  fb = field.sample(x, held_b);
  const double tolerance = 1e-9 * length;
  const auto on_sheet = [&](const FieldSample& f) { return std::abs(f.value - iso) <= tolerance * f.gradient.norm(); };
  const FieldSample f = field.sample(x);
  const double along = std::clamp((x - a).dot(b - a) / (length * length), 0.0, 1.0);
  if (!x.allFinite() || !on_sheet(fa) || !on_sheet(fb) || !on_sheet(f) || (x - (a + along * (b - a))).norm() > length)
    return {};
  // The two sheets' normals meet at the crease: each shades its own side; their mean is the vertex's.
  const Vec3 na = -fa.gradient.normalized(), nb = -fb.gradient.normalized(), n = na + nb;
  if (!(n.norm() > 1e-9)) return {};  // sheets facing apart: a knife edge
  CreasePoint p;
  p.position = x;
  p.on_edge = on_edge;
  p.normal = n.normalized();
  p.sheets = {na, nb};
  p.found = true;
  return p;
}

// Whether triangle t winds against the normals it is shaded with (or has no area).
bool folded(const TriangleMesh& mesh, const Eigen::Vector3i& t) {
  const auto& p = mesh.positions;
  const Vec3 n = (p[t[1]] - p[t[0]]).cross(p[t[2]] - p[t[0]]);
  return !(n.dot(corner_normal(mesh, t, 0, n) + corner_normal(mesh, t, 1, n) + corner_normal(mesh, t, 2, n)) > 0);
}

// A crease vertex lifted off its edge onto the crease can fold a thin neighbour over (where a
// vertex of the mesh lies very near the crease). Such vertices are moved back towards the point
// where their edge changes sheet, halving the lift each round, and, if still folded, put there:
// on the edge, inside the triangles it split, whose winding it then keeps. Returns how many
// vertices were held back from the crease.
long long unfold(TriangleMesh& mesh, const std::vector<int>& made, std::size_t first_new,
                 const std::vector<Vec3>& on_edge) {
  std::vector<double> lift(on_edge.size(), 1.0);
  std::vector<Vec3> crease(mesh.positions.begin() + static_cast<std::ptrdiff_t>(first_new), mesh.positions.end());
  long long held = 0;
  for (int round = 0; round < 5; ++round) {
    std::vector<char> back(on_edge.size(), 0);
    for (int f : made) {
      const Eigen::Vector3i& t = mesh.triangles[f];
      if (!folded(mesh, t)) continue;
      for (int c = 0; c < 3; ++c)
        if (t[c] >= static_cast<int>(first_new)) back[t[c] - first_new] = 1;
    }
    bool any = false;
    for (std::size_t v = 0; v < back.size(); ++v) {
      if (!back[v]) continue;
      any = true;
      held += lift[v] == 1.0;
      lift[v] = round == 4 ? 0.0 : 0.5 * lift[v];
      mesh.positions[first_new + v] = on_edge[v] + lift[v] * (crease[v] - on_edge[v]);
    }
    if (!any) break;
  }
  return held;
}

}  // namespace

CreaseStats refine_creases(const Field& field, TriangleMesh& mesh, const CreaseRefinement& settings) {
  const auto start = std::chrono::steady_clock::now();
  CreaseStats stats;
  if (!field.has_sheets()) return stats;
  const std::size_t n = mesh.positions.size();
  std::vector<std::uint64_t> sheet(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t v = r.begin(); v != r.end(); ++v) sheet[v] = field.sheet(mesh.positions[v]);
  });
  std::vector<std::uint64_t> edges;
  for (const Eigen::Vector3i& t : mesh.triangles)
    for (int c = 0; c < 3; ++c)
      if (sheet[t[c]] != sheet[t[(c + 1) % 3]]) edges.push_back(edge_key(t[c], t[(c + 1) % 3]));
  if (edges.empty()) return stats;
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  settings.progress.check();

  std::vector<CreasePoint> points(edges.size());
  tbb::parallel_for(std::size_t(0), edges.size(), [&](std::size_t e) {
    const int a = key_first(edges[e]), b = key_second(edges[e]);
    points[e] = crease_point(field, mesh.positions[a], mesh.positions[b], sheet[a], settings.bisections);
  });
  settings.progress.check();
  std::unordered_map<std::uint64_t, int> mid;
  for (std::size_t e = 0; e < edges.size(); ++e) {
    if (!points[e].found) continue;
    mid.emplace(edges[e], static_cast<int>(mesh.positions.size()));
    mesh.positions.push_back(points[e].position);
    mesh.normals.push_back(points[e].normal);
    mesh.sheet_normals.resize(mesh.positions.size() - 1, {Vec3::Zero(), Vec3::Zero()});
    mesh.sheet_normals.push_back(points[e].sheets);
    if (!mesh.uvs.empty()) {  // not expected (call before texturing): the ends' mean keeps it whole
      const int a = key_first(edges[e]), b = key_second(edges[e]);
      mesh.uvs.push_back(0.5 * (mesh.uvs[a] + mesh.uvs[b]));
    }
  }
  std::vector<int> all(mesh.triangles.size());
  for (std::size_t f = 0; f < all.size(); ++f) all[f] = static_cast<int>(f);
  const std::vector<int> made = mesh_detail::split_triangles(mesh, all, mid);
  std::vector<Vec3> on_edge;
  for (std::size_t e = 0; e < edges.size(); ++e)
    if (points[e].found) on_edge.push_back(points[e].on_edge);
  stats.held_back = unfold(mesh, made, n, on_edge);
  stats.edges_split = static_cast<long long>(mid.size());
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

void split_creases(TriangleMesh& mesh) {
  if (mesh.sheet_normals.empty()) return;
  const std::size_t n = mesh.positions.size();
  const bool uvs = !mesh.uvs.empty(), sheet_uvs = uvs && mesh.sheet_uvs.size() == n;
  std::vector<int> second(n, -1);  // each crease vertex's copy for its second sheet
  std::vector<char> first(n, 0);   // whether a triangle keeps the vertex itself, for sheet 0
  for (Eigen::Vector3i& t : mesh.triangles) {
    const auto& p = mesh.positions;
    Vec3 face = (p[t[1]] - p[t[0]]).cross(p[t[2]] - p[t[0]]);  // oriented as the renderer does
    if (face.dot(mesh.normals[t[0]] + mesh.normals[t[1]] + mesh.normals[t[2]]) < 0) face = -face;
    for (int k = 0; k < 3; ++k) {
      const int v = t[k];
      if (v >= static_cast<int>(n)) continue;
      const int sheet = corner_sheet(mesh, t, k, face);
      if (sheet <= 0) {
        first[v] = 1;
        continue;
      }
      if (second[v] < 0) {
        second[v] = static_cast<int>(mesh.positions.size());
        mesh.positions.push_back(mesh.positions[v]);
        mesh.normals.push_back(mesh.sheet_normals[v][1]);
        if (uvs) mesh.uvs.push_back(sheet_uvs ? mesh.sheet_uvs[v][1] : mesh.uvs[v]);
      }
      t[k] = second[v];
    }
  }
  for (std::size_t v = 0; v < n; ++v) {
    if (mesh.sheet_normals[v][0].isZero()) continue;
    mesh.normals[v] = mesh.sheet_normals[v][0];
    if (sheet_uvs && first[v]) mesh.uvs[v] = mesh.sheet_uvs[v][0];
  }
  mesh.sheet_normals.clear();
  mesh.sheet_uvs.clear();
}

}  // namespace blobtex

// Triangle meshes of the surface: polygonization, measures, and file export.
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/field.hpp"

#include <array>
#include <filesystem>
#include <optional>
#include <vector>

namespace blobtex {

// An indexed triangle mesh; triangles wind counter-clockwise seen from outside (F_c < iso).
struct TriangleMesh {
  std::vector<Vec3> positions;
  std::vector<Vec3> normals;            // unit, outward (−∇F_c direction), per vertex
  std::vector<Eigen::Vector3i> triangles;
  std::vector<Vec2> uvs;                // per vertex texture coordinates, or empty
  // Empty, or per vertex: at a vertex on a sharp crease (refine_creases) the normals of its two
  // sheets, of which a renderer shades each triangle with the one nearer its own facing (normals
  // holds their mean, for files); zero elsewhere.
  std::vector<std::array<Vec3, 2>> sheet_normals;
  // Empty, or per vertex with sheet_normals: at a crease vertex each sheet's own texture
  // coordinates (the mapping may jump across a crease), picked per triangle as the normals are.
  std::vector<std::array<Vec2, 2>> sheet_uvs;
};

// Which sheet corner k of triangle t lies on: −1 for a vertex off the creases, else the index (0,
// 1) of the sheet normal nearer `face` (the triangle's normal, pointing out of the surface).
inline int corner_sheet(const TriangleMesh& mesh, const Eigen::Vector3i& t, int k, const Vec3& face) {
  const int v = t[k];
  if (mesh.sheet_normals.empty() || mesh.sheet_normals[v][0].isZero()) return -1;
  const auto& s = mesh.sheet_normals[v];
  return s[0].dot(face) >= s[1].dot(face) ? 0 : 1;
}
// The normal to shade corner k of triangle t with: normals[t[k]], or at a crease vertex its
// sheet's (corner_sheet).
inline Vec3 corner_normal(const TriangleMesh& mesh, const Eigen::Vector3i& t, int k, const Vec3& face) {
  const int s = corner_sheet(mesh, t, k, face);
  return s < 0 ? mesh.normals[t[k]] : mesh.sheet_normals[t[k]][s];
}

// Settings of the polygonizer.
struct PolygonizeSettings {
  int resolution = 128;                 // cells along the longest side of the box
  std::optional<Aabb> bounds;           // unset: field.bounds() padded by one cell
  int newton_steps = 4;                 // projection of vertices onto the surface
  Progress progress;
};

// What the polygonizer did (for `stats` and the benchmarks).
struct PolygonizeStats {
  long long cells_total = 0;            // cells of the full grid
  long long cells_visited = 0;          // cells whose corners were evaluated
  long long field_evaluations = 0;      // field values computed
  double seconds = 0;
};

// Extracts the surface F_c = iso as a watertight, welded, outward-oriented triangle mesh.
TriangleMesh polygonize(const Field& field, const PolygonizeSettings& settings, PolygonizeStats* stats = nullptr);

// Settings of refine_creases.
struct CreaseRefinement {
  int bisections = 24;                  // halvings of the bracket about where an edge changes sheet
  Progress progress;                    // cancel only
};

// What refine_creases did (for `stats`).
struct CreaseStats {
  long long edges_split = 0;            // edges across a crease, split at it
  long long held_back = 0;              // of their vertices, kept off the crease not to fold a triangle
  double seconds = 0;
};

// Puts the sharp creases of union, intersection and difference on the mesh. Marching cubes cuts
// across a crease and leaves it as a sawtooth; here each edge whose ends lie on different sheets
// (Field::sheet) gets a vertex at the crease, where both sheets' own fields (the one-hot choices
// held as at either end) equal iso, found by Gauss–Newton from where the edge changes sheet, and
// its triangles are split there, so consecutive crease points are joined by edges and the crease
// becomes a clean polyline. A new vertex's normal is the two sheets' mean and it keeps both in
// sheet_normals, so that shading stays sharp; one that would fold a triangle is held back towards
// its edge. Keeps the mesh watertight and oriented; call it before texturing (it adds positions
// and normals only). Does nothing for a model without one-hot operators.
CreaseStats refine_creases(const Field& field, TriangleMesh& mesh, const CreaseRefinement& settings = {});

// For files, which hold one normal per vertex: each crease vertex (sheet_normals) is split into
// one vertex per sheet, at the same place, with that sheet's normal (and uv: sheet_uvs when set),
// and each triangle takes the copy its corner_sheet picks (triangles keep their order);
// sheet_normals and sheet_uvs are then emptied. The mesh stays closed in its positions but is no
// longer welded along the creases.
void split_creases(TriangleMesh& mesh);

// Topological and geometric measures of a mesh.
struct MeshMeasures {
  long long vertices = 0, triangles = 0, edges = 0;
  long long boundary_edges = 0;         // edges in one triangle
  long long nonmanifold_edges = 0;      // edges in more than two triangles
  long long components = 0;             // connected components (by shared vertices)
  long long euler_characteristic = 0;   // V − E + F
  double area = 0;
  double volume = 0;                    // signed, positive for outward orientation
};
MeshMeasures measure(const TriangleMesh& mesh);
// MeshMeasures::boundary_edges alone (edges in one triangle), without measure()'s other passes.
long long count_boundary_edges(const TriangleMesh& mesh);

// Writes OBJ (v, vn, vt when uvs are present, f) to a temp name, then renames it.
// `material`: when set, a `mtllib`/`usemtl` pair names that MTL file (written separately).
void write_obj(const TriangleMesh& mesh, const std::filesystem::path& path,
               const std::optional<std::filesystem::path>& material = std::nullopt);
// Writes binary little-endian PLY (x y z nx ny nz [u v s t]) to a temp name, then renames it.
// The uvs are written twice, as u v and as s t, since readers differ in the names they know.
// `texture`: when set, a `comment TextureFile` line names that image (written separately), and a
// `comment TextureWrap repeat` or `clamp` line says how to sample it beyond [0, 1] (our own
// convention: PLY has none; `clamp_texture`).
void write_ply(const TriangleMesh& mesh, const std::filesystem::path& path,
               const std::optional<std::filesystem::path>& texture = std::nullopt, bool clamp_texture = false);

}  // namespace blobtex

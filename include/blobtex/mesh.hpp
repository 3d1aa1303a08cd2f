// Triangle meshes of the surface: polygonization, measures, and file export.
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/field.hpp"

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
};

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

// Writes OBJ (v, vn, vt when uvs are present, f) to a temp name, then renames it.
// `material`: when set, a `mtllib`/`usemtl` pair names that MTL file (written separately).
void write_obj(const TriangleMesh& mesh, const std::filesystem::path& path,
               const std::optional<std::filesystem::path>& material = std::nullopt);
// Writes binary little-endian PLY (x y z nx ny nz [u v s t]) to a temp name, then renames it.
// The uvs are written twice, as u v and as s t, since readers differ in the names they know.
// `texture`: when set, a `comment TextureFile` line names that image (written separately).
void write_ply(const TriangleMesh& mesh, const std::filesystem::path& path,
               const std::optional<std::filesystem::path>& texture = std::nullopt);

}  // namespace blobtex

// Warnings about the extracted surface: things the user should hear about though nothing failed.
#include "blobtex/pipeline.hpp"
#include "common/hash.hpp"

#include <cstdint>
#include <sstream>

namespace blobtex {

namespace {

std::string number(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

// The field stays below iso wherever the polygonizer looked: inside the scene's bounds when it
// gives them, else inside the primitives' own (outside which the field is 0).
std::string empty_surface(const Scene& scene, double time, bool within_bounds) {
  const std::string where = within_bounds ? "inside the mesh bounds (/iso, /mesh/bounds)"
                                          : "at any point of the mesh grid (/iso)";
  return scene.file.string() + ": the surface is empty at t = " + number(time) + ": the field does not reach iso " +
         number(scene.iso) + " " + where;
}

// False when every directed edge a → b has a twin b → a, as on a closed, consistently oriented
// mesh: then the sums of a non-symmetric hash over the edges both ways agree. One pass with no
// memory (~1 ns an edge), so that measure()'s edge count (~20 ms at 256 cells) runs only for a
// mesh that may be open.
bool maybe_open(const TriangleMesh& m) {
  std::uint64_t forward = 0, backward = 0;
  for (const Eigen::Vector3i& t : m.triangles)
    for (int k = 0; k < 3; ++k) {
      const auto a = static_cast<std::uint32_t>(t[k]), b = static_cast<std::uint32_t>(t[(k + 1) % 3]);
      forward += detail::mix64((std::uint64_t(a) << 32) | b);
      backward += detail::mix64((std::uint64_t(b) << 32) | a);
    }
  return forward != backward;
}

}  // namespace

std::string surface_warning(const Scene& scene, const TexturedMesh& mesh) {
  if (mesh.mesh.triangles.empty()) return empty_surface(scene, mesh.time, scene.mesh.bounds.has_value());
  // Only given bounds can cut the surface: the primitives' own bounds hold it whole (the field is 0
  // at their faces), so nothing is counted without them.
  if (!scene.mesh.bounds || !maybe_open(mesh.mesh)) return "";
  const long long open = measure(mesh.mesh).boundary_edges;
  if (open == 0) return "";
  return scene.file.string() + ": the surface reaches the mesh bounds at t = " + number(mesh.time) +
         " (/mesh/bounds): the mesh is open there (" + std::to_string(open) +
         " boundary edges); widen the bounds, or remove them to take them from the primitives";
}

std::string surface_warning(const Scene& scene, double time, long long hits) {
  if (hits > 0) return "";
  // No ray hit: an empty surface, or a camera looking away. The ray tracer ignores mesh.bounds, so
  // the surface is meshed within the primitives' bounds to tell which.
  PolygonizeSettings poly;
  poly.resolution = scene.mesh.resolution;
  const bool empty = polygonize(Field(scene.model, scene.iso, time), poly).triangles.empty();
  return empty ? empty_surface(scene, time, false) : "";
}

}  // namespace blobtex

// Warnings about the extracted surface: things the user should hear about though nothing failed.
#include "blobtex/pipeline.hpp"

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

}  // namespace

std::string surface_warning(const Scene& scene, const TexturedMesh& mesh) {
  if (mesh.mesh.triangles.empty()) return empty_surface(scene, mesh.time, scene.mesh.bounds.has_value());
  // Only given bounds can cut the surface: the primitives' own bounds hold it whole (the field is 0
  // at their faces), so the edge count (~5 ms at the demo's 128 cells) is skipped without them.
  if (!scene.mesh.bounds) return "";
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

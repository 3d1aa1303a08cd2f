// Texturing methods (DESIGN §2 "Composite texturing"): texture coordinates for points of S,
// plus what a textured mesh needs for rendering and export (seams, stretch).
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/field.hpp"
#include "blobtex/mesh.hpp"
#include "blobtex/particles.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/support.hpp"
#include "blobtex/texture.hpp"

#include <map>
#include <span>
#include <string>
#include <vector>

namespace blobtex {

// Options of compute_texture_coordinates.
struct TexturingOptions {
  bool record_paths = false;  // keep each particle's trajectory
  Progress progress;
};

// Texture coordinates of a set of points of S.
struct TexturingResult {
  std::vector<Vec2> uvs;                    // one per point
  std::vector<Outcome> outcomes;            // one per point (projection/solid: all reached)
  std::vector<std::vector<Vec3>> paths;     // one per point when recorded
  TraceCounts counts;
  double seconds = 0;
};

// The support of `single`, `projection` and `solid` placed at time t; throws InputError when
// the scene has none.
SupportSurface global_support(const Scene& scene, double time);

// Whether the support's u is periodic (sphere, cylinder), for seam handling.
bool periodic_u(const SupportShape& shape);

// Texture coordinates for `points` (already on S) by the scene's method at `time`.
// single: one particle per point against the global support (paper §3);
// projection: radial projection onto T from its centre/axis (no particles).
// Runs in parallel; deterministic. Throws InputError for methods this build cannot do yet.
TexturingResult compute_texture_coordinates(const Scene& scene, const Field& field, double time,
                                            std::span<const Vec3> points, const TexturingOptions& options = {});

// The scene's textures, loaded and ready for lookup.
std::map<std::string, Texture> load_textures(const Scene& scene);

// A mesh whose per-vertex uvs are made safe for export: vertices of triangles that straddle the
// u seam or touch a pole are duplicated with the triangle's unwrapped uvs (unwrap_triangle_uv).
TriangleMesh split_seams(const TriangleMesh& mesh, bool periodic);

// Stretch of the texture map (Sander et al. 2001), DESIGN §2 "Quality measures".
struct StretchMeasures {
  double l2 = 0;              // area-weighted RMS of √((Γ²+γ²)/2), normalized so 1 is ideal
  double linf = 0;            // max Γ (normalized likewise)
  double conformal_mean = 0;  // area-weighted mean of Γ/γ
  double conformal_max = 0;
  long long flipped = 0;      // folded triangles: uv orientation opposite to the map's dominant one
  bool mirrored = false;      // the dominant uv orientation is opposite to the outward winding
  long long seam = 0;         // triangles straddling the seam (unwrapped, counted apart)
  long long degenerate = 0;   // triangles with zero uv area (excluded)
};
// `mesh.uvs` per vertex; periodic: whether u wraps (seam triangles are unwrapped and counted).
StretchMeasures measure_stretch(const TriangleMesh& mesh, bool periodic);

}  // namespace blobtex

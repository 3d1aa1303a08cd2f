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
  bool record_paths = false;  // keep particle trajectories
  int path_every = 1;         // with record_paths: only those of every K-th point
  // Mesh connectivity, when the points are mesh vertices: color-blend then also traces each
  // primitive from the neighbours of its α_i > ε vertices, so that its (u_i, v_i) can be
  // interpolated across every triangle where it has weight.
  const std::vector<Eigen::Vector3i>* triangles = nullptr;
  Progress progress;
};

// One set of texture coordinates over the points: a texture, its per-point (u,v) and weights.
struct UvLayer {
  std::string texture;          // name in Scene::textures
  int primitive = -1;           // color-blend: whose support; −1 for single-layer methods
  bool periodic = true;         // u wraps (sphere, cylinder support)
  bool poles = true;            // sphere support: the pole rule applies
  std::vector<Vec2> uvs;        // per point
  std::vector<float> weights;   // per point α_i; empty: weight 1 everywhere
};

// One particle's path (when recorded).
struct Trajectory {
  int point = 0;
  int primitive = -1;  // color-blend: the primitive whose support it went to
  std::vector<Vec3> path;
};

// How the blended transforms M_c of transform-blend came out.
struct BlendStats {
  double det_min = std::numeric_limits<double>::infinity();
  double det_max = -std::numeric_limits<double>::infinity();
  long long collapsed = 0;  // particles whose linear blend collapsed (|det| < 1e-12)
};

// Texture coordinates of a set of points of S.
struct TexturingResult {
  std::vector<UvLayer> layers;              // single-layer methods: one; color-blend: one per primitive
  std::vector<Outcome> outcomes;            // per point: the worst outcome among its particles
  std::vector<Trajectory> trajectories;
  TraceCounts counts;
  std::vector<long long> primitive_particles;  // particles traced per primitive (color-blend)
  BlendStats blend;
  double seconds = 0;
};

// The support of `single`, `projection` and `solid` placed at time t; throws InputError when
// the scene has none.
SupportSurface global_support(const Scene& scene, double time);

// Whether the support's u is periodic (sphere, cylinder), for seam handling.
bool periodic_u(const SupportShape& shape);

// Where a primitive's texture comes from under color-blend (DESIGN §3): its own support and
// texture, else its nearest ancestor's, else `texturing`'s (placed in the primitive's frame).
struct PrimitiveSupport {
  const SupportSpec* support = nullptr;
  Affine placement = Affine::Identity();  // the spec's scene coordinates → world, at the time
  std::string texture;
};
// One entry per primitive (depth-first); throws InputError naming a primitive left without.
std::vector<PrimitiveSupport> primitive_supports(const Scene& scene, double time);

// Texture coordinates for `points` (already on S) by the scene's method at `time`:
// single: one particle per point against the global support (paper §3);
// projection: radial projection onto T from its centre/axis (no particles);
// solid: the point's position in the support's frame, the texture extruded along local z;
// color-blend: one particle per primitive with α_i > ε against that primitive's support (§5.1);
// transform-blend: one particle against the support moved by M_c = Σ α_i M_i (§5.2).
// α_i and M_c are taken at the start point. Runs in parallel; deterministic.
TexturingResult compute_texture_coordinates(const Scene& scene, const Field& field, double time,
                                            std::span<const Vec3> points, const TexturingOptions& options = {});

// Ghosting of a color blend (DESIGN §2): Σ_i α_i |c_i − c̄| averaged over the mesh's area, with
// c_i the layers' texture colors at the vertices. 0 for a single mapping.
double ghosting(const TriangleMesh& mesh, const TexturingResult& result, const std::map<std::string, Texture>& textures);

// A scene's textures by name, ready for lookup.
using TextureSet = std::map<std::string, Texture>;

// The scene's textures, loaded and ready for lookup.
TextureSet load_textures(const Scene& scene);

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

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
#include <set>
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
// A dense layer holds every point, by index. A sparse one (color-blend: a layer per primitive,
// each weighing at few points) holds only `points`, and its uvs and weights are per entry; the
// other points have weight 0 and uv (0, 0). Read a layer through entry, uv_at and weight_at.
struct UvLayer {
  std::string texture;          // name in Scene::textures
  int primitive = -1;           // color-blend: whose support; −1 for single-layer methods
  bool periodic = true;         // u wraps (sphere, cylinder, torus support)
  bool poles = true;            // sphere support: the pole rule applies
  bool periodic_v = false;      // v wraps too (torus support)
  bool sparse = false;          // uvs and weights are per entry of `points`
  std::vector<int> points;      // sparse: the points held, ascending (color-blend: α_i ≠ 0 or traced)
  std::vector<Vec2> uvs;        // per point (sparse: per entry)
  std::vector<float> weights;   // per point α_i (sparse: per entry); empty: weight 1 everywhere
  std::vector<Vec3> hits;       // per point: where its particle met the support (particle methods
                                // with one layer; empty otherwise); refine_faults reads them

  // Where point k is held: k in a dense layer; its index in `points` in a sparse one, −1 if absent.
  std::ptrdiff_t entry(std::size_t k) const;
  Vec2 uv_at(std::size_t k) const;       // (0, 0) where a sparse layer does not hold k
  float weight_at(std::size_t k) const;  // 1 without weights; 0 where a sparse layer does not hold k
  // Every point's uv, the absent ones (0, 0): `count` points.
  std::vector<Vec2> dense_uvs(std::size_t count) const;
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
  std::vector<long long> primitive_lost;       // of those, lost (color-blend)
  BlendStats blend;
  double seconds = 0;
};

// Per point, the layers that hold it (every dense layer; a sparse one where it has an entry),
// ascending, with the point's entry in each: point k's are [offsets[k], offsets[k + 1]).
struct PointLayers {
  std::vector<std::size_t> offsets;
  std::vector<int> layer;
  std::vector<std::size_t> entry;
};
PointLayers point_layers(const TexturingResult& result, std::size_t points);

// The support of `single`, `projection` and `solid` placed at time t; throws InputError when
// the scene has none.
SupportSurface global_support(const Scene& scene, double time);

// Whether the support's u is periodic (sphere, cylinder, torus), for seam handling.
bool periodic_u(const SupportShape& shape);
// Whether its v is periodic too (torus).
bool periodic_v(const SupportShape& shape);

// Where a primitive's texture comes from under color-blend (DESIGN §3): its own support and
// texture, else its nearest ancestor's, else `texturing`'s (placed in the primitive's frame).
struct PrimitiveSupport {
  const SupportSpec* support = nullptr;
  Affine placement = Affine::Identity();  // the spec's scene coordinates → world, at the time
  std::string texture;
  std::string pointer;                    // where the support is written in the scene file
};
// One entry per primitive (depth-first); throws InputError naming a primitive left without.
std::vector<PrimitiveSupport> primitive_supports(const Scene& scene, double time);
// transform-blend's one support as each primitive carries it (its copy moved by M_i at `time`),
// one per primitive of `field`; throws InputError when the scene has no texturing.support.
std::vector<SupportSurface> carried_supports(const Scene& scene, const Field& field, double time);

// DESIGN §5: throws InputError, naming the scene file and the support's pointer, when a support
// of the particle methods (single, color-blend, transform-blend) could be reached by no
// particle: it holds none of the `surface` points (the whole polygonized surface) and does not
// lie inside the object. Projection, solid and an empty surface pass.
void require_reachable_supports(const Scene& scene, const Field& field, double time, std::span<const Vec3> surface);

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

// The scene's textures that something uses (texturing's, or a node's), loaded and ready for
// lookup. A texture defined and used nowhere is not built: each costs its image and mip levels.
TextureSet load_textures(const Scene& scene);
// The names of the textures something uses: texturing's and the nodes'.
std::set<std::string> used_texture_names(const Scene& scene);
// The textures with their placement at `time` (TextureSpec::keys; Texture::placed): cheap copies
// that share the built pyramids. Textures without keys come back as they are.
TextureSet textures_at(const TextureSet& textures, double time);
// Whether the scene has what texturing a mesh needs: color-blend (the primitives' own supports
// and textures, checked by the loader), or a global support and texture.
bool has_texturing(const Scene& scene);
// Throws InputError naming /texturing unless has_texturing(scene) (rendering needs it), asking
// whether color-blend was meant when the primitives carry supports of their own.
void require_texturing(const Scene& scene);

// A mesh whose per-vertex uvs are made safe for export: vertices of triangles that straddle the
// u seam (and with `periodic_v`, a torus's v seam) or (with `poles`, for a sphere support) touch
// a pole are duplicated with the triangle's unwrapped uvs (unwrap_triangle_uv). A cylinder's v
// runs past 0 and 1 and has no poles: the pole rule there would leave seam triangles unsplit.
TriangleMesh split_seams(const TriangleMesh& mesh, bool periodic, bool poles, bool periodic_v = false);

// Settings of refine_faults. Neighbouring particles can part to distant points of the support
// (a fault of the mapping, where the field's flow splits); a triangle across such a fault
// interpolates (u,v) over a jump it does not have, a shard of squeezed texture.
struct FaultRefinement {
  int levels = 4;           // times an edge across a fault may be halved; 0 turns refinement off
  double screen = 2;        // an edge is tested when its support distance per unit length exceeds
                            // this many times the mesh's median
  double deviation = 0.25;  // it is split when its midpoint's particle lands farther than this
                            // fraction of the edge's support distance from the edge ends' mean
  double budget = 0.5;      // no level starts once the added vertices exceed this fraction of the
                            // mesh's own (a map that is rough everywhere must not multiply it)
  Progress progress;        // cancel only
};

// What refine_faults did (for `stats`).
struct FaultStats {
  int levels = 0;                 // levels that split something
  long long tested = 0;           // edges whose midpoint got a particle
  long long split = 0;            // edges halved
  long long vertices_added = 0;
  // Triangles left across a fault when the levels or the budget ran out (an edge the next level
  // would test: a new end, no lost end, its spread above the screen), ascending. Their uvs
  // interpolate over the jump however small they are; the stretch measures count them apart.
  std::vector<int> straddling;
  double seconds = 0;
};

// Halves the edges of a textured mesh that cross a fault, tracing a particle from each new
// vertex (the midpoint projected onto S, normal −∇F/|∇F|), level by level, so the raster and
// the export show the fault as the ray tracer does: a clean line. Splits keep the mesh
// watertight and its orientation. Acts on single-layer particle methods (a layer with hits)
// and leaves other results as they are. Vertices, uvs, hits, outcomes and counts grow together.
FaultStats refine_faults(const Scene& scene, const Field& field, double time, TriangleMesh& mesh,
                         TexturingResult& texturing, const FaultRefinement& settings);

// Each side's own texture coordinates at the crease vertices of a one-layer textured mesh
// (refine_creases): the mapping may jump across a crease (the sheets' fields differ, and so do
// transform-blend's one-hot transforms), and one uv per vertex would smear the other side's over
// the triangles next to it. One particle per side starts just inside a triangle of that side
// (a thousandth of the way to its centroid, projected onto S); the results go to
// mesh.sheet_uvs and their counts into `texturing`. Does nothing without crease vertices, or
// for several layers (color-blend).
void trace_sheet_uvs(const Scene& scene, const Field& field, double time, TriangleMesh& mesh,
                     TexturingResult& texturing, const Progress& progress = {});

// Stretch of the texture map (Sander et al. 2001), DESIGN §2 "Quality measures".
struct StretchMeasures {
  double l2 = 0;              // area-weighted RMS of √((Γ²+γ²)/2), normalized so 1 is ideal
  double linf = 0;            // max Γ (normalized likewise)
  double conformal_mean = 0;  // area-weighted mean of Γ/γ
  double conformal_max = 0;
  long long flipped = 0;      // folded triangles: uv orientation opposite to the map's dominant one
  double flipped_area = 0;    // their share of the measured area (a count grows as refinement
                              // halves the triangles along a fold; the share does not)
  bool mirrored = false;      // the dominant uv orientation is opposite to the outward winding
  long long seam = 0;         // triangles straddling the seam (unwrapped, counted apart)
  long long fault = 0;        // triangles left across a fault of the mapping (counted apart)
  long long measured = 0;     // triangles that went into the measures
  double area = 0;            // their 3D area
  long long degenerate = 0;   // triangles with zero or negligible uv area (excluded; see measure_stretch)
  // A triangle's uv area is negligible below this fraction of its 3D area times the mesh's mean
  // uv/3D area ratio (so the test is free of the scene's and the texture's scales).
  static constexpr double kNegligibleArea = 1e-6;
};
// `mesh.uvs` per vertex; periodic: whether u wraps (seam triangles are unwrapped and counted);
// poles: the sphere pole rule, as in split_seams; periodic_v: v wraps too (torus). Triangles of zero
// or negligible uv area (StretchMeasures::kNegligibleArea) are counted as degenerate and left out;
// so are those listed in `fault` (ascending triangle indices: FaultStats::straddling).
StretchMeasures measure_stretch(const TriangleMesh& mesh, bool periodic, bool poles, bool periodic_v = false,
                                std::span<const int> fault = {});
// The stretch of each layer of a color blend (texturing.layers, over mesh's positions), measured
// over the triangles where the layer holds every corner and dominates (its weights' mean ≥ ½):
// where the part shows its own texture. One entry per layer, in order.
std::vector<StretchMeasures> measure_layer_stretch(const TriangleMesh& mesh, const TexturingResult& texturing);

}  // namespace blobtex

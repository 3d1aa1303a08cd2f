// The ray tracer (paper §3.3, second rendering system): rays against the composite surface
// F_c = iso, one particle traced per hit, texture layers blended per sample, hard shadows.
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/field.hpp"
#include "blobtex/particles.hpp"
#include "blobtex/render.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/texture.hpp"

#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <vector>

namespace blobtex {

// The first crossing of F_c = iso along a ray.
struct RayHit {
  double t = 0;                  // ray parameter (distance, the direction being unit)
  Vec3 point = Vec3::Zero();
  Vec3 normal = Vec3::UnitZ();   // unit, outward (−∇F_c); −direction where ∇F_c vanishes
  bool entering = true;          // false: the ray started inside (F_c ≥ iso) and this is its exit
};

// Options of one intersection query.
struct IntersectOptions {
  double t_min = 0;              // search [t_min, t_max]
  bool any_hit = false;          // shadow rays: stop at the bracketing step, skip refinement
  long long* evaluations = nullptr;  // when set, field evaluations are added here
};

// One query of a batch: the first crossing along `ray` in [t_min, t_max].
struct RayQuery {
  Ray ray;
  double t_min = 0;
  double t_max = std::numeric_limits<double>::infinity();
};

// Ray–surface intersection of one Field, with the per-primitive data precomputed.
// Method: the ray is clipped to the primitives' support boxes (outside all of them F_c = 0 < iso),
// then sphere-traced with steps |F_c − iso| / L, where L bounds |dF_c/dt| on the step: the sum
// over the primitives whose box the step meets of weight · max|k'(q)| (over the q the ray segment
// can reach) · |∇q| bound · |L_i d| (L_i: world→local linear map). max, min, difference and
// ricci (n ≥ 1) are 1-Lipschitz in each argument, so the sum bounds every tree; with the model
// given, union/intersection/difference use the max of their children instead, and ricci with
// n < 1 (not Lipschitz) is scaled by count^(1/n − 1), its slope where the children are equal.
// Steps are at least 1e-5 × scene size (a crossing with a shorter chord can be missed). The
// bracketing step is refined (Illinois false position with bisection) to 1e-7 × scene size.
// The batched query (returning the total evaluation count) marches its rays in lockstep, one
// Field::values call per step for all of them, and culls the boxes once per 64 rays: coherent
// batches (a tile of camera rays, a light's shadow rays) are the fast ones.
// Thread-safe; keeps a reference to the field (and the model, when given).
class SurfaceIntersector {
 public:
  explicit SurfaceIntersector(const Field& field, const Node* model = nullptr);

  std::optional<RayHit> intersect(const Ray& ray, double t_max, const IntersectOptions& options = {}) const;
  // out[k] = intersect(q.ray, q.t_max, {q.t_min, any_hit}) for q = queries[k], same bits; evaluations[k] = its count.
  long long intersect(std::span<const RayQuery> queries, std::span<std::optional<RayHit>> out, bool any_hit = false,
                      std::span<long long> evaluations = {}) const;

  const Field& field() const;
  double scene_size() const;   // diagonal of field.bounds()
  double tolerance() const;    // crossing refinement, along the ray
  // Global Lipschitz bound of primitive i (no ray-specific tightening), for tests.
  double lipschitz(int primitive) const;

  struct Impl;

 private:
  std::shared_ptr<const Impl> impl_;
};

// One query without a prepared intersector (builds one: O(primitives)).
std::optional<RayHit> intersect(const Field& field, const Ray& ray, double t_max, const IntersectOptions& options = {});

// Settings of ray_trace.
struct RaySettings {
  RenderSettings render;         // image (size, samples, shadows, background, shading), lights, camera, progress
  double time = 0;               // scene time (particles trace the field at this time)
  bool texture = true;           // false: base_color everywhere (no particles)
  Color base_color{0.8f, 0.8f, 0.8f};
  bool aovs = false;             // fill RayImage::aovs
};

// Per-pixel buffers of each pixel's first sample (the pixel centre when samples = 1).
struct RayAovs {
  int width = 0, height = 0;
  std::vector<unsigned char> hit;   // 1 where the sample hit the surface
  std::vector<Vec3> position, normal;
  std::vector<double> depth;        // ray t (+inf on a miss)
  std::vector<Vec2> uv;             // texture layer 0's (u,v); (NaN, NaN) on a miss
};

// What the ray tracer did; rays/s = rays() / seconds, particles/s = particles / seconds.
struct RayStats {
  long long primary_rays = 0, shadow_rays = 0;
  long long hits = 0;                // primary rays that hit the surface
  long long shadowed = 0;            // shadow rays that hit something
  long long particles = 0;           // particles traced (one per hit and layer traced)
  long long field_evaluations = 0;   // by the ray marcher (particles' own are in `counts`)
  TraceCounts counts;                // particle outcomes
  double seconds = 0, texture_seconds = 0;
  long long rays() const { return primary_rays + shadow_rays; }
};

struct RayImage {
  Image image;
  RayStats stats;
  RayAovs aovs;                      // when RaySettings::aovs
};

// Renders the surface of `field` (built from scene.model at settings.time) by ray casting.
// Each pixel gets image.samples stratified jittered samples (a √n×√n grid when n is square,
// else n-rooks; n = 1: the pixel centre), box-filtered; jitter is a hash of pixel and sample
// index, so the same scene gives the same bytes for any thread count. Texture coordinates come
// from compute_texture_coordinates on each band of primary hits (one particle per hit, by the
// scene's method); a sample's color is Σ w_l tex_l(uv_l, footprint) / Σ w_l over the layers with
// w_l above texturing.contribution_epsilon, the footprint being the uv distance to the same
// sample of the neighbouring pixels (the smaller side, the larger axis; u wrapped for periodic
// layers) divided by √n. Shaded with shade() and, when image.shadows, one shadow ray per light.
// Throws Cancelled when settings.render.progress is cancelled, InputError for bad texturing.
RayImage ray_trace(const Scene& scene, const Field& field, const RaySettings& settings);

// Camera, lights and image for a width × height ray-traced render, framed exactly as
// render_textured_mesh frames the rasterized one: the scene camera, else frame_bounds of the
// vertex box of the mesh polygonized at mesh.resolution (computed here only in that case).
RenderSettings ray_render_settings(const Scene& scene, const Field& field, int width, int height);

// The whole job: field at `time`, settings as above, ray_trace.
RayImage render_ray_traced(const Scene& scene, double time, int width, int height, const Progress& progress = {});

}  // namespace blobtex

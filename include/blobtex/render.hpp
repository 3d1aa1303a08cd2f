// Software rasterizer: a pinhole camera, shading, and a tiled z-buffer renderer of textured
// triangle meshes with per-fragment blending of texture layers (DESIGN §2, paper §3.3).
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/mesh.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/texture.hpp"

#include <array>
#include <span>
#include <vector>

namespace blobtex {

// A ray; `direction` is unit length.
struct Ray {
  Vec3 origin = Vec3::Zero();
  Vec3 direction = Vec3::UnitZ();
  Vec3 at(double t) const { return origin + t * direction; }
};

// A pinhole camera for an image of width × height pixels.
// Camera space: x right, y up, z = depth along the viewing direction (positive in front).
// Pixel space: x right, y down; pixel (i, j) covers [i, i+1) × [j, j+1), the image centre is
// (width/2, height/2) and the top edge of the vertical field of view is y = 0.
struct View {
  int width = 0, height = 0;
  Vec3 eye = Vec3::Zero();
  Vec3 right = Vec3::UnitX(), up = Vec3::UnitY(), forward = -Vec3::UnitZ();  // orthonormal
  double focal = 1;       // pixels per unit of x/z (half height / tan(fov/2))
  double z_near = 1e-3;   // geometry closer than this (camera z) is clipped

  Vec3 to_camera(const Vec3& world) const;
  // Camera space → (pixel x, pixel y, depth z); z must be positive.
  Vec3 camera_to_pixel(const Vec3& camera) const;
  // World → (pixel x, pixel y, depth z). Points behind the eye give z ≤ 0 (x, y meaningless).
  Vec3 project(const Vec3& world) const { return camera_to_pixel(to_camera(world)); }
  // The ray from the eye through pixel position (x, y) (pixel centres are at i + 0.5).
  Ray primary_ray(double x, double y) const;
  // Its unit direction from the view-plane offsets a = (x − width/2)/focal, b = (y − height/2)/focal
  // (the same bits): a renderer that tables a per column and b per row saves two divisions a sample.
  Vec3 ray_direction(double a, double b) const;
  double plane_x(double x) const { return (x - 0.5 * width) / focal; }   // a of pixel position x
  double plane_y(double y) const { return (y - 0.5 * height) / focal; }  // b of pixel position y
};

// `up` is orthogonalized against the viewing direction (a parallel `up` is replaced by another
// axis). z_near ≤ 0: 1e-3 × |eye − target| (at least 1e-9).
View make_view(const Camera& camera, int width, int height, double z_near = 0);

// A camera looking at `box` from the direction (0, −1, 0.35) with +z up, at the distance where
// the box's projected corners fill 80% of the view (of its smaller side). aspect = width/height.
Camera frame_bounds(const Aabb& box, double aspect = 4.0 / 3.0, double fov = 40);

// The light used when a scene has none: from above-left behind the camera.
Light default_light(const Camera& camera);

// Lambert + ambient + optional Blinn-Phong (image.specular, image.shininess) on colors as stored
// (sRGB-encoded values, no linearization), clamped to [0,1].
// normal: unit, already facing the viewer; to_eye: unit; visibility[l] ∈ [0,1] scales light l
// (shadows, for the ray tracer); empty = all lit.
Color shade(const Color& albedo, const Vec3& normal, const Vec3& to_eye, std::span<const Light> lights,
            const ImageSettings& image, std::span<const float> visibility = {});

// A light as shade() uses it, its constants taken once per frame rather than once a sample.
struct ShadingLight {
  bool lit = false;                 // false for a zero direction: such a light adds nothing
  Vec3 to_light = Vec3::Zero();     // unit, towards the light (the lit side faces −direction)
  double intensity = 0;
  Vec3 color = Vec3::Zero();
};
std::vector<ShadingLight> shading_lights(std::span<const Light> lights);
// shade() on prepared lights: the same bits.
Color shade(const Color& albedo, const Vec3& normal, const Vec3& to_eye, std::span<const ShadingLight> lights,
            const ImageSettings& image, std::span<const float> visibility = {});
// One sample for shade_samples: what shade() takes of it.
struct ShadingSample {
  Color albedo = Color::Zero();
  Vec3 normal = Vec3::UnitZ(), to_eye = Vec3::UnitZ();
};
// shade() of every sample, all lit (no visibility), into out[0 … samples.size()): the same but
// for the specular power, taken eight samples to a vector as exp(shininess · log cos) (within
// ~1e-14 of std::pow, which was 13% of a Figure 10 frame).
void shade_samples(std::span<const ShadingSample> samples, std::span<const ShadingLight> lights,
                   const ImageSettings& image, std::span<Color> out);

// Per-triangle (u,v) fix-up for periodic u (sphere, cylinder, torus supports):
// - seam: when the u's span more than 0.5, whole turns are added to some of them so that the
//   triangle spans the seam the short way (the texture's repeat wrap does the rest);
// - poles (when `poles`): a vertex with v within 1e-6 of 0 or 1 takes the mean u of the other,
//   non-pole vertices (u is meaningless at a sphere pole);
// - with `periodic_v` (torus), v's seam the same way as u's (and no poles).
void unwrap_triangle_uv(std::array<Vec2, 3>& uv, bool poles = true, bool periodic_v = false);

// One texture layer of a mesh: per-vertex (u,v), optional per-vertex weight, and the texture.
struct TextureLayer {
  const std::vector<Vec2>* uvs = nullptr;       // nullptr: the mesh's own uvs
  const std::vector<float>* weights = nullptr;  // nullptr: weight 1 everywhere
  const Texture* texture = nullptr;
  bool periodic_u = true;  // apply unwrap_triangle_uv (false for plane supports)
  bool poles = true;       // with periodic_u: the sphere pole rule
  // A sparse layer (color-blend): the vertices that `uvs` and `weights` hold, one entry each,
  // ascending; the other vertices weigh 0. nullptr: one entry per vertex.
  const std::vector<int>* points = nullptr;
  bool periodic_v = false;  // with periodic_u: v wraps too (torus supports)
  // A one-layer mesh's crease vertices' uvs per side (TriangleMesh::sheet_uvs), picked per
  // triangle by corner_sheet; nullptr: none.
  const std::vector<std::array<Vec2, 2>>* sheet_uvs = nullptr;

  // Vertex v's (u,v), from `mesh_uvs` when `uvs` is nullptr; (0, 0) where a sparse layer has none.
  Vec2 uv(const std::vector<Vec2>& mesh_uvs, int v) const;
  // Vertex v's weight: 1 without weights, 0 where a sparse layer has no entry.
  double weight(int v) const;
};

// A line drawn over the surface (e.g. a particle trajectory).
struct Polyline3 {
  std::vector<Vec3> points;  // world space
  Color color{1, 1, 0};
  double width = 1.5;        // pixels
  bool depth_test = true;    // false: drawn on top of everything
};

// What to draw. Color of a fragment = Σ_l w_l · texture_l(uv_l) / Σ_l w_l, with uv and w
// interpolated perspective-correctly; base_color when there are no layers (or all w_l = 0).
// A layer's uv at a vertex of weight 0 still enters the interpolation: give it a sensible value.
struct RasterInput {
  const TriangleMesh* mesh = nullptr;
  std::vector<TextureLayer> layers;
  Color base_color{0.8f, 0.8f, 0.8f};
  std::vector<Polyline3> overlays;  // drawn after the surface, in order
};

struct RenderSettings {
  ImageSettings image;              // size, background, samples, ambient, specular
  std::vector<Light> lights;        // empty: default_light(camera)
  Camera camera;
  Progress progress;
  double z_near = 0;                // ≤ 0: automatic (see make_view)
  double line_depth_bias = 2e-3;    // overlays pass the depth test up to this fraction behind the surface
};

// Camera (or frame_bounds(bounds) when the scene has none), image and lights of a scene.
RenderSettings render_settings(const Scene& scene, const Aabb& bounds);

struct RenderStats {
  long long triangles_drawn = 0;    // triangles with a non-empty on-screen part after clipping
  long long triangles_clipped = 0;  // of those, triangles that crossed the near plane
  long long fragments_shaded = 0;   // visible samples shaded (each sample once)
  long long line_fragments = 0;     // samples written by overlays
  double seconds = 0;
};

// Renders the mesh with a z-buffer and image.samples samples per pixel (a regular
// ceil(√samples)² grid, at most 16², box-filtered), in 64×64 tiles in parallel; the result is
// the same bytes for any thread count. Textures are sampled per sample with a footprint of
// max(|∂uv/∂x|, |∂uv/∂y|) per sample spacing, from the exact derivatives of the perspective-
// correct interpolant. Throws Cancelled when settings.progress is cancelled, std::invalid_argument
// for inconsistent input (no mesh, attribute arrays of the wrong size, bad indices).
Image rasterize(const RasterInput& input, const RenderSettings& settings, RenderStats* stats = nullptr);

}  // namespace blobtex

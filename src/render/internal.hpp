// Internals of the rasterizer shared by its source files (not part of the public API).
#pragma once

#include "blobtex/render.hpp"

#include <cstdint>
#include <vector>

namespace blobtex::render_detail {

constexpr int tile_size = 64;

// A rectangle of pixels [x0, x1) × [y0, y1).
struct Rect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool empty() const { return x1 <= x0 || y1 <= y0; }
};

// Which layers weigh at each vertex (TextureLayer weight > 0), so that a triangle of a surface
// with many layers visits only its own few.
struct VertexLayers {
  std::vector<int> always;             // layers without weights: weight 1 everywhere
  std::vector<std::uint32_t> offsets;  // vertex v's layers: ids[offsets[v], offsets[v + 1]), ascending
  std::vector<int> ids;
  // Appends the layers with weight at a corner of `tri` to `out`, ascending. A layer with no
  // weight at any corner interpolates to 0 all over the triangle, which shading skips.
  void of_triangle(const Eigen::Vector3i& tri, std::vector<int>& out) const;
};
VertexLayers vertex_layers(const RasterInput& in);

// Everything constant over one rasterize() call.
struct Frame {
  const RasterInput* input = nullptr;
  const TriangleMesh* mesh = nullptr;
  View view;
  ImageSettings image;
  std::vector<Light> lights;
  std::vector<ShadingLight> shading;  // the lights as shade() takes them
  int grid = 1;                // sub-samples per pixel side
  int attr_count = 3;          // at most per vertex: normal (3), then (u, v, weight) per layer
  bool has_normals = false;
  double line_bias = 0;
  std::vector<Vec3> camera;    // vertex positions in camera space
  VertexLayers layers_at;      // the layers each vertex sees
};

// A near-clipped, projected triangle ready for sampling.
struct ScreenTriangle {
  int source = 0;              // mesh triangle
  double x[3]{}, y[3]{};       // pixel coordinates
  double q[3]{};               // 1/z
  double a[3]{}, b[3]{}, c[3]{};  // barycentric l_k = a_k x + b_k y + c_k
  double dqdx = 0, dqdy = 0;   // screen derivatives of 1/z
  size_t attrs = 0;            // offset in the tile's pool: 3 × m values, each × q_k
  int m = 3;                   // attributes per vertex: normal (3), then (u, v, weight) per active layer
  size_t layers = 0;           // offset in the tile's layer_ids: the (m − 3) / 3 active layers, ascending
  Vec3 flat_normal = Vec3::UnitZ();  // geometric normal, facing the viewer
  double normal_sign = 1;      // applied to interpolated vertex normals (two-sided)
};

// An overlay segment in screen space.
struct ScreenSegment {
  double x0, y0, q0, x1, y1, q1;
  double half_width;
  Color color;
  bool depth_test;
};

// Sample buffers of one tile and its triangles.
struct Tile {
  Rect rect;
  int grid = 1, sw = 0, sh = 0;  // sample grid size
  // Samples past the last one in depth, id and xs: a row's last block of 8 (cover) may reach them.
  static constexpr int row_pad = 7;
  std::vector<float> depth;      // camera z, +inf where empty (+ row_pad)
  std::vector<int> id;           // index in `triangles`, −1 where empty (+ row_pad)
  std::vector<Color> color;
  std::vector<ScreenTriangle> triangles;
  std::vector<double> pool;      // triangle attributes
  // Per triangle, the layers with weight at a corner (only those are stored and sampled: a
  // color-blend surface of K primitives has K layers, of which a triangle sees a few).
  std::vector<int> layer_ids;
  std::vector<double> scratch;   // clipping work space
  std::vector<double> xs, ys;    // the samples' pixel coordinates (a division each, made once)
  std::vector<double> plane_xs, plane_ys;  // View::plane_x / plane_y of the samples (shading)
  std::vector<ShadingSample> shading;      // the visible samples' shading inputs (shade_tile)
  std::vector<int> shaded_at;              // their indices in color
  std::vector<Color> shaded;               // their colors
  bool cleared = false;          // depth and id are +inf and −1 throughout (resolve() did it)

  void reset(const Rect& r, int grid_side);
  double sample_x(int sx) const { return xs[size_t(sx)]; }  // rect.x0 + (sx + 0.5) / grid
  double sample_y(int sy) const { return ys[size_t(sy)]; }
};

// Throws std::invalid_argument, naming `caller`, for a RasterInput whose arrays disagree: no
// mesh, a layer without a texture, attribute arrays of the wrong size, indices out of range.
void check_input(const RasterInput& in, const char* caller);
// The pixels the near-clipped triangle may cover (clamped to the image); empty when it is
// off screen, behind the eye or degenerate. `clipped` tells whether it crossed the near plane.
Rect triangle_bounds(const Frame& frame, int t, bool* clipped);
// Clips, unwraps, sets up and z-buffers mesh triangle t within the tile.
void rasterize_triangle(const Frame& frame, int t, Tile& tile);
// Shades every covered sample and fills the others with the background; returns how many were shaded.
long long shade_tile(const Frame& frame, Tile& tile);

// The overlay segments in screen space (near-clipped), in drawing order.
std::vector<ScreenSegment> prepare_segments(const Frame& frame);
Rect segment_bounds(const Frame& frame, const ScreenSegment& s);
// Draws one segment into the tile's samples; returns how many samples it wrote.
long long draw_segment(const Frame& frame, const ScreenSegment& s, Tile& tile);

// Clips a polygon given in camera space against z ≥ z_near (Sutherland–Hodgman), carrying
// `m` attributes per vertex. `ids` order each edge's endpoints so that an edge shared by two
// triangles is cut at bitwise the same point. Returns the vertex count (0, or 3…4).
int clip_near(const Vec3 in[3], const int ids[3], const double* in_attrs, int m, double z_near, Vec3 out[4],
              double* out_attrs);

}  // namespace blobtex::render_detail

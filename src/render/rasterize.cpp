// The rasterizer's pipeline: vertices to camera space, triangles and overlay segments binned to
// 64×64 tiles (in mesh order), then every tile z-buffers, shades, draws lines and box-filters
// its samples on its own, in parallel. Tiles share nothing, so the bytes never depend on threads.
#include "internal.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <stdexcept>

namespace blobtex {

namespace render_detail {

void Tile::reset(const Rect& r, int grid_side) {
  // A thread keeps its tile from render to render; after one with many samples a pixel (up to
  // 16², some 20 MB a tile), a render with far fewer gives the memory back.
  const size_t full = size_t(tile_size * grid_side) * size_t(tile_size * grid_side);
  if (color.capacity() > 4 * full) *this = Tile{};
  rect = r;
  grid = grid_side;
  sw = (r.x1 - r.x0) * grid;
  sh = (r.y1 - r.y0) * grid;
  const size_t n = size_t(sw) * size_t(sh);
  if (!cleared || depth.size() != n + row_pad) {  // else resolve() left them as they start
    depth.assign(n + row_pad, std::numeric_limits<float>::infinity());
    id.assign(n + row_pad, -1);
  }
  cleared = false;
  color.resize(n);
  triangles.clear();
  pool.clear();
  layer_ids.clear();
  xs.resize(size_t(sw) + row_pad);
  ys.resize(size_t(sh));
  for (int i = 0; i < sw + row_pad; ++i) xs[size_t(i)] = rect.x0 + (i + 0.5) / grid;
  for (int j = 0; j < sh; ++j) ys[size_t(j)] = rect.y0 + (j + 0.5) / grid;
}

namespace {
void check_size(const char* caller, size_t n, size_t expected, const char* what) {
  if (n != expected)
    throw std::invalid_argument(std::string(caller) + ": " + what + " has " + std::to_string(n) +
                                " entries, expected " + std::to_string(expected));
}
}  // namespace

void check_input(const RasterInput& in, const char* caller) {
  const std::string who(caller);
  if (!in.mesh) throw std::invalid_argument(who + ": no mesh");
  const TriangleMesh& mesh = *in.mesh;
  const size_t nv = mesh.positions.size();
  if (!mesh.normals.empty()) check_size(caller, mesh.normals.size(), nv, "mesh normals");
  if (!mesh.sheet_normals.empty()) check_size(caller, mesh.sheet_normals.size(), nv, "mesh sheet normals");
  for (const TextureLayer& layer : in.layers) {
    if (!layer.texture) throw std::invalid_argument(who + ": texture layer without a texture");
    const size_t entries = layer.points ? layer.points->size() : nv;
    if (layer.points && !layer.uvs) throw std::invalid_argument(who + ": a sparse layer without its own uvs");
    check_size(caller, layer.uvs ? layer.uvs->size() : mesh.uvs.size(), entries, "layer uvs");
    if (layer.weights) check_size(caller, layer.weights->size(), entries, "layer weights");
    if (layer.points) {
      const std::vector<int>& p = *layer.points;
      for (size_t e = 0; e < p.size(); ++e)
        if (p[e] < 0 || size_t(p[e]) >= nv || (e > 0 && p[e] <= p[e - 1]))
          throw std::invalid_argument(who + ": a sparse layer's points must ascend within the mesh's vertices");
    }
  }
  for (const Eigen::Vector3i& t : mesh.triangles)
    if ((t.array() < 0).any() || (t.array() >= int(nv)).any())
      throw std::invalid_argument(who + ": triangle index out of range");
}

}  // namespace render_detail

namespace {

using namespace render_detail;

constexpr int max_grid = 16;

void validate(const RasterInput& in, const RenderSettings& s) {
  check_input(in, "rasterize");
  if (s.image.width < 1 || s.image.height < 1) throw std::invalid_argument("rasterize: image size must be positive");
}

Frame make_frame(const RasterInput& in, const RenderSettings& s) {
  Frame f;
  f.input = &in;
  f.mesh = in.mesh;
  f.view = make_view(s.camera, s.image.width, s.image.height, s.z_near);
  f.image = s.image;
  f.lights = s.lights.empty() ? std::vector<Light>{default_light(s.camera)} : s.lights;
  f.shading = shading_lights(f.lights);
  // ceil(√samples)² samples on a regular grid, at most 16² (a tile's buffers stay small).
  f.grid = std::clamp(int(std::ceil(std::sqrt(double(std::max(1, s.image.samples))) - 1e-9)), 1, max_grid);
  f.attr_count = 3 + 3 * int(in.layers.size());
  f.has_normals = !in.mesh->normals.empty();
  f.layers_at = vertex_layers(in);
  f.line_bias = std::max(0.0, s.line_depth_bias);
  const auto& p = in.mesh->positions;
  f.camera.resize(p.size());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, p.size(), 4096), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t i = r.begin(); i != r.end(); ++i) f.camera[i] = f.view.to_camera(p[i]);
  });
  return f;
}

// Which triangles and segments touch each tile, in drawing order.
struct Bins {
  int cols = 0, rows = 0;
  std::vector<std::vector<int>> triangles, segments;

  Bins(int width, int height)
      : cols((width + tile_size - 1) / tile_size), rows((height + tile_size - 1) / tile_size),
        triangles(size_t(cols) * rows), segments(size_t(cols) * rows) {}
  void add(std::vector<std::vector<int>>& lists, const Rect& r, int item) {
    for (int ty = r.y0 / tile_size; ty <= (r.y1 - 1) / tile_size; ++ty)
      for (int tx = r.x0 / tile_size; tx <= (r.x1 - 1) / tile_size; ++tx) lists[size_t(ty) * cols + tx].push_back(item);
  }
  Rect tile_rect(int index, int width, int height) const {
    const int tx = index % cols, ty = index / cols;
    return {tx * tile_size, ty * tile_size, std::min(width, (tx + 1) * tile_size),
            std::min(height, (ty + 1) * tile_size)};
  }
};

void bin_triangles(const Frame& f, Bins& bins, RenderStats& stats) {
  const size_t n = f.mesh->triangles.size();
  std::vector<Rect> rects(n);
  std::vector<char> clipped(n, 0);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 1024), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t t = r.begin(); t != r.end(); ++t) {
      bool c = false;
      rects[t] = triangle_bounds(f, int(t), &c);
      clipped[t] = c;
    }
  });
  for (size_t t = 0; t < n; ++t) {
    if (rects[t].empty()) continue;
    ++stats.triangles_drawn;
    stats.triangles_clipped += clipped[t];
    bins.add(bins.triangles, rects[t], int(t));
  }
}

// std::lround of v in [0, 255] (NaN → 0, as lround's error value casts), without its call (2%
// of a render): v + 0.5 is exact in double for a float v ≥ 0, so its floor is lround's answer.
unsigned char to_byte(float v) { return v > 0 ? static_cast<unsigned char>(std::floor(double(v) + 0.5)) : 0; }

// Box filter of the tile's samples into the image's pixels. The samples' depths and ids are
// cleared on the way, for the next tile of the same size: a separate clear of the whole tile
// was 5% of a render.
void resolve(Tile& tile, Image& image) {
  const int g = tile.grid;
  const float scale = 1.0f / float(g * g);
  for (int y = tile.rect.y0; y < tile.rect.y1; ++y) {
    for (int x = tile.rect.x0; x < tile.rect.x1; ++x) {
      Color sum = Color::Zero();
      const int sx0 = (x - tile.rect.x0) * g, sy0 = (y - tile.rect.y0) * g;
      for (int j = 0; j < g; ++j)
        for (int i = 0; i < g; ++i) {
          const size_t at = size_t(sy0 + j) * tile.sw + sx0 + i;
          sum += tile.color[at];
          tile.depth[at] = std::numeric_limits<float>::infinity();
          tile.id[at] = -1;
        }
      unsigned char* px = &image.rgb[(size_t(y) * image.width + x) * 3];
      for (int c = 0; c < 3; ++c) px[c] = to_byte(std::clamp(sum[c] * scale, 0.0f, 1.0f) * 255.0f);
    }
  }
  tile.cleared = true;
}

}  // namespace

Image rasterize(const RasterInput& input, const RenderSettings& settings, RenderStats* stats_out) {
  const auto start = std::chrono::steady_clock::now();
  validate(input, settings);
  settings.progress.check();
  const Frame frame = make_frame(input, settings);
  RenderStats stats;
  Bins bins(settings.image.width, settings.image.height);
  bin_triangles(frame, bins, stats);
  const std::vector<ScreenSegment> segments = prepare_segments(frame);
  for (size_t k = 0; k < segments.size(); ++k) {
    const Rect r = segment_bounds(frame, segments[k]);
    if (!r.empty()) bins.add(bins.segments, r, int(k));
  }
  settings.progress.check();

  Image image;
  image.width = settings.image.width;
  image.height = settings.image.height;
  image.rgb.assign(size_t(image.width) * image.height * 3, 0);
  const int tiles = bins.cols * bins.rows;
  std::atomic<long long> shaded{0}, line_samples{0};
  std::atomic<int> done{0};
  tbb::parallel_for(tbb::blocked_range<int>(0, tiles, 1), [&](const tbb::blocked_range<int>& r) {
    // Kept by each thread from render to render (an animation's frames): fresh buffers cost
    // their page faults every frame.
    thread_local Tile tile;
    for (int i = r.begin(); i != r.end(); ++i) {
      settings.progress.check();
      tile.reset(bins.tile_rect(i, image.width, image.height), frame.grid);
      for (int t : bins.triangles[size_t(i)]) rasterize_triangle(frame, t, tile);
      shaded += shade_tile(frame, tile);
      for (int k : bins.segments[size_t(i)]) line_samples += draw_segment(frame, segments[size_t(k)], tile);
      resolve(tile, image);
      settings.progress(double(++done) / tiles);
    }
  });

  stats.fragments_shaded = shaded;
  stats.line_fragments = line_samples;
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats_out) *stats_out = stats;
  return image;
}

}  // namespace blobtex

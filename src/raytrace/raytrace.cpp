// The ray-traced renderer: primary hits per band of rows, one particle per hit, per-sample
// texture blending with ray-differential-like footprints, shadow rays, box filter.
#include "blobtex/raytrace.hpp"

#include "blobtex/mesh.hpp"
#include "blobtex/texturing.hpp"
#include "common/hash.hpp"

#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>

namespace blobtex {

namespace {

constexpr double inf = std::numeric_limits<double>::infinity();

using detail::hash01;
using detail::mix64;

// Where sample k of a pixel lies in it: a jittered √n×√n grid when n is square, else n-rooks
// (x stratum k, y stratum perm(k)); the pixel centre when n = 1.
struct Pattern {
  int n = 1, grid = 0, stride = 1;  // grid: √n when square; stride: n-rooks permutation k ↦ k·stride mod n

  explicit Pattern(int samples) : n(std::max(1, samples)) {
    const int g = int(std::lround(std::sqrt(double(n))));
    if (g * g == n) {
      grid = g;
      return;
    }
    stride = std::max(1, int(std::lround(0.618 * n)));
    while (std::gcd(stride, n) != 1) ++stride;
  }
  Vec2 offset(int px, int py, int k) const {
    if (n == 1) return {0.5, 0.5};
    const std::uint64_t key = mix64((std::uint64_t(std::uint32_t(py)) << 32) | std::uint32_t(px)) ^ std::uint64_t(k);
    const double jx = hash01(2 * key), jy = hash01(2 * key + 1);
    if (grid) return {(k % grid + jx) / grid, (k / grid + jy) / grid};
    return {(k + jx) / n, ((std::int64_t(k) * stride) % n + jy) / n};
  }
};

// Everything constant over one render.
struct Context {
  const Scene* scene = nullptr;
  const Field* field = nullptr;
  const RaySettings* settings = nullptr;
  SurfaceIntersector isect;
  View view;
  std::vector<Light> lights;
  std::vector<ShadingLight> shading;  // the lights as shade() takes them
  Pattern pattern;
  double shadow_offset = 0;
  double epsilon = 0;  // layers weighted at most this were not traced

  Context(const Scene& s, const Field& f, const RaySettings& rs)
      : scene(&s), field(&f), settings(&rs), isect(f, &s.model), pattern(rs.render.image.samples) {
    const ImageSettings& im = rs.render.image;
    view = make_view(rs.render.camera, im.width, im.height, rs.render.z_near);
    lights = rs.render.lights;
    if (lights.empty()) lights.push_back(default_light(rs.render.camera));
    shading = shading_lights(lights);
    shadow_offset = 1e-4 * isect.scene_size();
    epsilon = s.texturing.contribution_epsilon;
  }
  Vec2 sample_position(int px, int py, int k) const { return Vec2(px, py) + pattern.offset(px, py, k); }
};

// One primary sample of a band.
struct Sample {
  Vec3 point = Vec3::Zero(), normal = Vec3::Zero(), direction = Vec3::Zero();
  double t = inf;
  int point_index = -1;  // into the band's hit points; −1: a miss
};

struct Counters {
  std::atomic<long long> primary{0}, shadow{0}, hits{0}, shadowed{0}, evaluations{0};
};

// Rows [y0, y1) of the image, all samples.
struct Band {
  int y0 = 0, y1 = 0, width = 0, n = 1;
  std::vector<Sample> samples;  // ((y − y0)·width + x)·n + k
  std::vector<Vec3> points;     // hit points, in sample order
  TexturingResult texturing;
  PointLayers held;  // per point, the layers that hold it
  std::vector<const Texture*> layer_textures;
  size_t index(int x, int y, int k) const { return (size_t(y - y0) * size_t(width) + size_t(x)) * size_t(n) + size_t(k); }
};

// The band in tiles of up to 8 × 32 pixels, in parallel: body(rows, cols).
template <class Body>
void for_tiles(const Band& band, const Progress& progress, Body&& body) {
  tbb::parallel_for(tbb::blocked_range2d<int>(band.y0, band.y1, 8, 0, band.width, 32), [&](const auto& r) {
    progress.check();
    body(r.rows(), r.cols());
  });
}

// A tile's pixels in a fixed order: columns of `width` pixels, row by row within a column, so
// that a batch's 64-point chunks (Field::values) hold neighbouring rays: 8 × 8 pixels at 1
// sample, 4 × 4 at 4.
template <class Range, class Fn>
void for_tile_pixels(const Range& rows, const Range& cols, int samples, Fn&& fn) {
  const int width = std::max(1, int(std::lround(8 / std::sqrt(double(samples)))));
  for (int x0 = cols.begin(); x0 < cols.end(); x0 += width)
    for (int y = rows.begin(); y != rows.end(); ++y)
      for (int x = x0; x < std::min(x0 + width, cols.end()); ++x) fn(x, y);
}

// Per thread: one tile's rays and answers.
struct TileRays {
  std::vector<RayQuery> queries;
  std::vector<std::optional<RayHit>> hits;
  void run(const SurfaceIntersector& isect, bool any_hit, Counters& counters, std::atomic<long long>& rays) {
    hits.resize(queries.size());
    counters.evaluations += isect.intersect(queries, hits, any_hit);
    rays += (long long)queries.size();
  }
};

// The primary ray of every sample of the tile, in for_tile_pixels order.
template <class Range>
void queue_primary(const Context& c, Band& band, const Range& rows, const Range& cols, TileRays& tile) {
  tile.queries.clear();
  for_tile_pixels(rows, cols, band.n, [&](int x, int y) {
    for (int k = 0; k < band.n; ++k) {
      const Vec2 p = c.sample_position(x, y, k);
      const Ray ray = c.view.primary_ray(p.x(), p.y());
      Sample& s = band.samples[band.index(x, y, k)];
      s = Sample{};
      s.direction = ray.direction;
      // t_min: the raster's near plane
      tile.queries.push_back({ray, c.view.z_near / std::max(ray.direction.dot(c.view.forward), 1e-12), inf});
    }
  });
}

// Each tile's primary rays go to the intersector as one batch.
void trace_primary(const Context& c, Band& band, Counters& counters) {
  for_tiles(band, c.settings->render.progress, [&](const auto& rows, const auto& cols) {
    thread_local TileRays tile;
    queue_primary(c, band, rows, cols, tile);
    tile.run(c.isect, false, counters, counters.primary);
    size_t q = 0;
    long long hits = 0;
    for_tile_pixels(rows, cols, band.n, [&](int x, int y) {
      for (int k = 0; k < band.n; ++k, ++q) {
        const auto& hit = tile.hits[q];
        if (!hit) continue;
        Sample& s = band.samples[band.index(x, y, k)];
        s.point = hit->point;
        s.normal = hit->normal;
        s.t = hit->t;
        s.point_index = 0;  // numbered in gather_points
        ++hits;
      }
    });
    counters.hits += hits;
  });
}

Progress sub_progress(const Progress& p, double from, double to) {
  Progress s;
  s.cancel = p.cancel;
  if (p.report) s.report = [p, from, to](double f) { p.report(from + (to - from) * f); };
  return s;
}

// Numbers the band's hits in sample order and lists their points, rows in parallel (a band's
// 2^18 samples are ~23 MB to walk).
void gather_points(Band& band) {
  const int rows = band.y1 - band.y0;
  const size_t row_samples = size_t(band.width) * size_t(band.n);
  std::vector<int> first(size_t(rows) + 1, 0);  // first[r]: the number of hits before row r
  tbb::parallel_for(0, rows, [&](int r) {
    int hits = 0;
    for (size_t i = size_t(r) * row_samples; i < size_t(r + 1) * row_samples; ++i) hits += band.samples[i].point_index >= 0;
    first[size_t(r) + 1] = hits;
  });
  std::partial_sum(first.begin(), first.end(), first.begin());
  band.points.resize(size_t(first.back()));
  tbb::parallel_for(0, rows, [&](int r) {
    int at = first[size_t(r)];
    for (size_t i = size_t(r) * row_samples; i < size_t(r + 1) * row_samples; ++i)
      if (Sample& s = band.samples[i]; s.point_index >= 0) {
        s.point_index = at;
        band.points[size_t(at++)] = s.point;
      }
  });
}

void texture_band(const Context& c, Band& band, const std::map<std::string, Texture>& textures, const Progress& progress) {
  band.texturing = TexturingResult{};
  band.held = PointLayers{};
  band.layer_textures.clear();
  band.points.clear();
  if (!c.settings->texture) return;  // untextured: a hit's point_index only says it hit
  gather_points(band);
  if (band.points.empty()) return;
  TexturingOptions options;
  options.progress = progress;
  band.texturing = compute_texture_coordinates(*c.scene, *c.field, c.settings->time, band.points, options);
  band.held = point_layers(band.texturing, band.points.size());
  for (const UvLayer& l : band.texturing.layers) {
    auto it = textures.find(l.texture);
    if (it == textures.end())
      throw InputError(c.scene->file.string() + ": texture '" + l.texture + "' is not defined");
    band.layer_textures.push_back(&it->second);
  }
}

double layer_weight(const UvLayer& l, int point) { return double(l.weight_at(size_t(point))); }

// |Δuv| per pixel from the same sample of the neighbouring pixels: the smaller of the two sides
// (a silhouette or seam on one side does not blur), the larger of the two axes.
double pixel_footprint(const Context& c, const Band& band, const UvLayer& l, int x, int y, int k) {
  const int self = band.samples[band.index(x, y, k)].point_index;
  const Vec2 uv = l.uv_at(size_t(self));
  const Vec2 at = c.sample_position(x, y, k);
  auto derivative = [&](int nx, int ny) {
    if (nx < 0 || nx >= band.width || ny < band.y0 || ny >= band.y1) return inf;
    const int other = band.samples[band.index(nx, ny, k)].point_index;
    if (other < 0 || !(layer_weight(l, other) > c.epsilon)) return inf;
    Vec2 d = l.uv_at(size_t(other)) - uv;
    if (l.periodic) d.x() -= std::round(d.x());
    if (l.periodic_v) d.y() -= std::round(d.y());
    return d.norm() / (c.sample_position(nx, ny, k) - at).norm();
  };
  const double dx = std::min(derivative(x - 1, y), derivative(x + 1, y));
  const double dy = std::min(derivative(x, y - 1), derivative(x, y + 1));
  const double fx = std::isfinite(dx) ? dx : 0.0, fy = std::isfinite(dy) ? dy : 0.0;
  return std::max(fx, fy);
}

Color albedo(const Context& c, const Band& band, int x, int y, int k, int point) {
  const auto& layers = band.texturing.layers;
  if (layers.empty()) return c.settings->base_color;
  const double per_sample = 1 / std::sqrt(double(band.n));
  Vec3 sum = Vec3::Zero();
  double total = 0;
  const PointLayers& held = band.held;
  for (size_t j = held.offsets[size_t(point)]; j < held.offsets[size_t(point) + 1]; ++j) {
    const size_t i = size_t(held.layer[j]), e = held.entry[j];
    const UvLayer& l = layers[i];
    const double w = l.weights.empty() ? 1.0 : double(l.weights[e]);
    if (!(w > c.epsilon) && !l.weights.empty()) continue;  // not traced
    const double footprint = pixel_footprint(c, band, l, x, y, k) * per_sample;
    sum += w * band.layer_textures[i]->sample(l.uvs[e], footprint, l.periodic, l.periodic && l.periodic_v).cast<double>();
    total += w;
  }
  return total > 0 ? Color((sum / total).cast<float>()) : c.settings->base_color;
}

Vec3 facing_normal(const Sample& s) { return s.normal.dot(s.direction) > 0 ? Vec3(-s.normal) : s.normal; }  // two-sided

// One shadow ray per hit sample and light that faces it, the tile's in one any-hit batch, light
// by light (a packet of one direction culls well); query[sample · lights + l] is the ray's index,
// −1 where the light is not tested (visible).
struct TileShadows {
  TileRays rays;
  std::vector<int> query;

  template <class Rows, class Cols>
  void trace(const Context& c, const Band& band, const Rows& rows, const Cols& cols, Counters& counters) {
    const size_t lights = c.lights.size();
    rays.queries.clear();
    query.assign(size_t(rows.size()) * size_t(cols.size()) * size_t(band.n) * lights, -1);
    if (!c.settings->render.image.shadows) return;
    for (size_t l = 0; l < lights; ++l) {
      const double len = c.lights[l].direction.norm();
      if (!(len > 0)) continue;
      const Vec3 to_light = -c.lights[l].direction / len;
      size_t at = l;
      for_tile_pixels(rows, cols, band.n, [&](int x, int y) {
        for (int k = 0; k < band.n; ++k, at += lights) add(c, band.samples[band.index(x, y, k)], to_light, at);
      });
    }
    rays.run(c.isect, true, counters, counters.shadow);
    long long blocked = 0;
    for (const auto& hit : rays.hits) blocked += hit ? 1 : 0;
    counters.shadowed += blocked;
  }
  void add(const Context& c, const Sample& s, const Vec3& to_light, size_t at) {
    if (s.point_index < 0) return;
    const Vec3 normal = facing_normal(s);
    if (normal.dot(to_light) <= 0) return;  // unlit anyway
    query[at] = int(rays.queries.size());
    rays.queries.push_back({Ray{s.point + c.shadow_offset * normal, to_light}, 0, inf});
  }
};

// The first sample's buffers of pixel (x, y).
void store_aovs(const Band& band, int x, int y, int width, RayAovs& aovs) {
  const Sample& s = band.samples[band.index(x, y, 0)];
  const size_t at = size_t(y) * size_t(width) + size_t(x);
  if (s.point_index < 0) return;
  aovs.hit[at] = 1;
  aovs.position[at] = s.point;
  aovs.normal[at] = s.normal;
  aovs.depth[at] = s.t;
  if (!band.texturing.layers.empty()) aovs.uv[at] = band.texturing.layers[0].uv_at(size_t(s.point_index));
}

// Pixel (x, y): its samples shaded, lights blocked where their shadow ray hit; `at` is the
// pixel's first entry in shadows.query.
Color shade_pixel(const Context& c, const Band& band, const TileShadows& shadows, int x, int y, size_t at, std::vector<float>& vis) {
  const ImageSettings& im = c.settings->render.image;
  Vec3 sum = Vec3::Zero();
  for (int k = 0; k < band.n; ++k, at += c.lights.size()) {
    const Sample& s = band.samples[band.index(x, y, k)];
    if (s.point_index < 0) {
      sum += im.background.cast<double>();
      continue;
    }
    vis.assign(c.lights.size(), 1.0f);
    for (size_t l = 0; l < c.lights.size(); ++l)
      if (const int q = shadows.query[at + l]; q >= 0 && shadows.rays.hits[size_t(q)]) vis[l] = 0.0f;
    const Color a = albedo(c, band, x, y, k, s.point_index);
    sum += shade(a, facing_normal(s), -s.direction, c.shading, im, vis).cast<double>();
  }
  return Color((sum / band.n).cast<float>());
}

void shade_band(const Context& c, const Band& band, Image& image, RayAovs* aovs, Counters& counters) {
  for_tiles(band, c.settings->render.progress, [&](const auto& rows, const auto& cols) {
    thread_local TileShadows shadows;
    shadows.trace(c, band, rows, cols, counters);
    std::vector<float> vis;
    size_t at = 0;
    for_tile_pixels(rows, cols, band.n, [&](int x, int y) {
      image.set(x, y, shade_pixel(c, band, shadows, x, y, at, vis));
      at += size_t(band.n) * c.lights.size();
      if (aovs) store_aovs(band, x, y, c.settings->render.image.width, *aovs);
    });
  });
}

RayAovs empty_aovs(int w, int h) {
  RayAovs a;
  a.width = w;
  a.height = h;
  const size_t n = size_t(w) * size_t(h);
  a.hit.assign(n, 0);
  a.position.assign(n, Vec3::Zero());
  a.normal.assign(n, Vec3::Zero());
  a.depth.assign(n, inf);
  a.uv.assign(n, Vec2::Constant(std::numeric_limits<double>::quiet_NaN()));
  return a;
}

}  // namespace

RayImage ray_trace(const Scene& scene, const Field& field, const RaySettings& settings) {
  const auto start = std::chrono::steady_clock::now();
  const ImageSettings& im = settings.render.image;
  if (im.width <= 0 || im.height <= 0) throw std::invalid_argument("ray_trace: the image has no pixels");
  const Context c(scene, field, settings);
  if (settings.texture) {  // a support no particle can reach is bad input, as for the mesh (a coarse one here)
    PolygonizeSettings coarse;
    coarse.resolution = 32;
    coarse.bounds = scene.mesh.bounds;
    require_reachable_supports(scene, field, settings.time, polygonize(field, coarse).positions);
  }
  const auto textures = settings.texture ? textures_at(load_textures(scene), settings.time) : TextureSet{};
  RayImage out;
  out.image = Image::filled(im.width, im.height, im.background);
  if (settings.aovs) out.aovs = empty_aovs(im.width, im.height);
  Counters counters;
  const Progress& progress = settings.render.progress;
  const int n = c.pattern.n;
  // Bands of up to 64 rows, about 2^18 samples each: memory stays bounded, the textured batches large.
  // A color-blend band holds a (u,v) and weight for every sample in each primitive's layer, so
  // with more than 16 layers the band shrinks to keep about 2^22 of those (80 MB).
  const int layers = settings.texture && scene.texturing.method == Method::color_blend ? field.primitive_count() : 1;
  const long long budget = layers > 16 ? (1LL << 22) / layers : (1LL << 18);
  const int rows = int(std::clamp<long long>(budget / (std::max(1, im.width) * n), 1, 64));
  const int bands = (im.height + rows - 1) / rows;
  Band band;
  band.width = im.width;
  band.n = n;
  for (int b = 0; b < bands; ++b) {
    band.y0 = b * rows;
    band.y1 = std::min(im.height, band.y0 + rows);
    band.samples.resize(size_t(band.y1 - band.y0) * size_t(im.width) * size_t(n));  // queue_primary resets each
    trace_primary(c, band, counters);
    progress((b + 0.25) / bands);
    texture_band(c, band, textures, sub_progress(progress, (b + 0.25) / bands, (b + 0.85) / bands));
    out.stats.counts.add(band.texturing.counts);
    out.stats.particles += band.texturing.counts.particles();
    out.stats.texture_seconds += band.texturing.seconds;
    shade_band(c, band, out.image, settings.aovs ? &out.aovs : nullptr, counters);
    progress(double(b + 1) / bands);
  }
  out.stats.primary_rays = counters.primary;
  out.stats.shadow_rays = counters.shadow;
  out.stats.hits = counters.hits;
  out.stats.shadowed = counters.shadowed;
  out.stats.field_evaluations = counters.evaluations;
  out.stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

RenderSettings ray_render_settings(const Scene& scene, const Field& field, int width, int height) {
  Aabb box;
  if (!scene.camera) {  // frame the same vertex box as render_textured_mesh
    PolygonizeSettings poly;
    poly.resolution = scene.mesh.resolution;
    poly.bounds = scene.mesh.bounds;
    for (const Vec3& p : polygonize(field, poly).positions) box.extend(p);
    if (box.empty()) box = poly.bounds ? *poly.bounds : field.bounds();
  }
  RenderSettings s = render_settings(scene, box);
  s.image.width = width;
  s.image.height = height;
  if (!scene.camera) s.camera = frame_bounds(box, double(width) / height, s.camera.fov);
  return s;
}

RayImage render_ray_traced(const Scene& scene, double time, int width, int height, const Progress& progress) {
  const Field field(scene.model, scene.iso, time);
  RaySettings settings;
  settings.render = ray_render_settings(scene, field, width, height);
  settings.render.progress = progress;
  settings.time = time;
  return ray_trace(scene, field, settings);
}

}  // namespace blobtex

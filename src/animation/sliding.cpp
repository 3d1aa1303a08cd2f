// The sliding measure of DESIGN §2: how far the texture moves on the surface over an animation.
#include "blobtex/animation.hpp"

#include "blobtex/field.hpp"
#include "blobtex/mesh.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace blobtex {

namespace {

const AnimationSettings& require_animation(const Scene& scene) {
  if (!scene.animation)
    throw InputError(scene.file.string() + ": /animation: the sliding measure needs an animation");
  return *scene.animation;
}

// Indices of the frames compared with `first`: all later ones, or at most `max` evenly spaced
// (the last frame included).
std::vector<int> compared_frames(int first, int frames, int max) {
  std::vector<int> out;
  const int later = frames - 1 - first;
  if (later <= 0) return out;
  const int n = max > 0 ? std::min(max, later) : later;
  for (int k = 1; k <= n; ++k) out.push_back(first + static_cast<int>(std::lround(double(k) * later / n)));
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

// The (u,v) that the method gives each point, the layer it came from, and whether it is valid.
struct PointUv {
  Vec2 uv = Vec2::Zero();
  int layer = 0;
  bool valid = true;
};

std::vector<PointUv> uvs_at(const Scene& scene, const Field& field, double time, std::span<const Vec3> points,
                            std::span<const int> primitive, TexturingResult& result) {
  result = compute_texture_coordinates(scene, field, time, points);
  const bool per_primitive = scene.texturing.method == Method::color_blend;
  const double eps = scene.texturing.contribution_epsilon;
  std::vector<PointUv> out(points.size());
  for (std::size_t k = 0; k < points.size(); ++k) {
    const int l = per_primitive ? primitive[k] : 0;
    const UvLayer& layer = result.layers[l];
    out[k].layer = l;
    out[k].uv = layer.uv_at(k);
    // color-blend traces primitive i only where α_i > ε: elsewhere its layer has no answer.
    out[k].valid = layer.weights.empty() || layer.weight_at(k) > eps;
    out[k].valid = out[k].valid && out[k].uv.allFinite();
  }
  return out;
}

// Texels between a layer's (u,v) a at the reference time and b at a later one: b − a plus, for a
// texture with keys, the placement's own motion at a (P_now(a) − P_then(a), taken back to the
// support's (u,v) through P_now), u (and a torus's v) wrapped when periodic and u shortened to the length of its
// parallel on a sphere, then the texture's scale and rotation now, then its size.
struct TexelMetric {
  UvPlacement now, then;  // the texture's placement at the two times
  double width = 1, height = 1;
  bool periodic = true;
  bool poles = false;  // sphere: a parallel's length is sin(πv), and u means nothing at a pole
  bool periodic_v = false;  // torus: v wraps too

  // P_now⁻¹'s linear part applied to a texture-space change x: rotated back, then unscaled.
  Vec2 unplace(const Vec2& x) const {
    const Vec2 r(now.cos * x.x() + now.sin * x.y(), -now.sin * x.x() + now.cos * x.y());
    return r.cwiseQuotient(now.scale);
  }

  double operator()(const Vec2& a, const Vec2& b) const {
    Vec2 d = b - a + unplace(now(a) - then(a));
    if (periodic) d.x() -= std::round(d.x());
    if (periodic_v) d.y() -= std::round(d.y());
    if (poles) d.x() *= std::sin(std::numbers::pi * std::clamp(0.5 * (a.y() + b.y()), 0.0, 1.0));
    d = d.cwiseProduct(now.scale);
    const Vec2 r(now.cos * d.x() - now.sin * d.y(), now.sin * d.x() + now.cos * d.y());
    return std::hypot(r.x() * width, r.y() * height);
  }
};

// Each layer's metric between the reference time `then` and `now` (texture keys: its placement
// at each).
std::vector<TexelMetric> metrics(const Scene& scene, const TexturingResult& result, const TextureSet& textures,
                                 double then, double now) {
  std::vector<TexelMetric> out;
  for (const UvLayer& layer : result.layers) {
    TexelMetric m;
    m.periodic = layer.periodic;
    m.poles = layer.periodic && layer.poles;
    m.periodic_v = layer.periodic_v;
    auto spec = scene.textures.find(layer.texture);
    auto tex = textures.find(layer.texture);
    if (spec != scene.textures.end() && tex != textures.end()) {
      m.now = UvPlacement(spec->second.at(now));
      m.then = UvPlacement(spec->second.at(then));
      m.width = tex->second.width();
      m.height = tex->second.height();
    }
    out.push_back(m);
  }
  return out;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(q * double(v.size()))) - 1);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

}  // namespace

SlidingSamples sliding_samples(const Scene& scene, const SlidingSettings& settings) {
  const AnimationSettings& anim = require_animation(scene);
  SlidingSamples out;
  PolygonizeSettings poly;
  poly.resolution = settings.resolution.value_or(std::min(scene.mesh.resolution, 64));
  poly.bounds = scene.mesh.bounds;
  for (int f = 0; f < anim.frames; ++f) {
    settings.progress.check();
    const double t = anim.time_of_frame(f);
    const Field field(scene.model, scene.iso, t);
    const TriangleMesh mesh = polygonize(field, poly);
    std::vector<double> alpha(field.primitive_count());
    std::vector<Vec3> points;
    std::vector<int> primitive;
    for (const Vec3& p : mesh.positions) {
      field.contributions(p, alpha);
      const auto best = std::max_element(alpha.begin(), alpha.end());
      if (best != alpha.end() && *best > settings.dominance) {
        points.push_back(p);
        primitive.push_back(static_cast<int>(best - alpha.begin()));
      }
    }
    if (points.empty()) continue;
    const std::size_t keep = std::min<std::size_t>(points.size(), std::max(1, settings.max_points));
    for (std::size_t k = 0; k < keep; ++k) {  // an even stride, so every part is represented
      const std::size_t i = k * points.size() / keep;
      out.points.push_back(points[i]);
      out.primitive.push_back(primitive[i]);
    }
    out.first_frame = f;
    out.first_time = t;
    return out;
  }
  return out;
}

SlidingMeasure measure_sliding(const Scene& scene, const SlidingSamples& samples, const SlidingSettings& settings) {
  const AnimationSettings& anim = require_animation(scene);
  SlidingMeasure m;
  m.first_frame = samples.first_frame;
  m.first_time = samples.first_time;
  m.points = static_cast<int>(samples.points.size());
  if (samples.first_frame < 0 || samples.points.empty()) return m;

  const Field field0(scene.model, scene.iso, samples.first_time);
  TexturingResult result;
  const std::vector<PointUv> reference =
      uvs_at(scene, field0, samples.first_time, samples.points, samples.primitive, result);
  m.counts.add(result.counts);
  const TextureSet textures = load_textures(scene);  // for their sizes

  const std::vector<int> frames = compared_frames(samples.first_frame, anim.frames, settings.max_frames);
  m.frames = static_cast<int>(frames.size());
  std::vector<double> distances;
  std::vector<Vec3> carried(samples.points.size());
  for (std::size_t f = 0; f < frames.size(); ++f) {
    settings.progress.check();
    const double t = anim.time_of_frame(frames[f]);
    const Field field(scene.model, scene.iso, t);
    for (std::size_t k = 0; k < carried.size(); ++k) {
      const int i = samples.primitive[k];
      const Affine motion = field.primitive_to_world(i) * field0.primitive_to_world(i).inverse();
      carried[k] = project_to_surface(field, motion * samples.points[k]);
    }
    const std::vector<PointUv> now = uvs_at(scene, field, t, carried, samples.primitive, result);
    m.counts.add(result.counts);
    // The frame's layers name the same textures as the reference's, in the same order.
    const std::vector<TexelMetric> metric = metrics(scene, result, textures, samples.first_time, t);
    for (std::size_t k = 0; k < now.size(); ++k) {
      if (!reference[k].valid || !now[k].valid) {
        ++m.skipped;
        continue;
      }
      distances.push_back(metric[now[k].layer](reference[k].uv, now[k].uv));
    }
    settings.progress(double(f + 1) / double(frames.size()));
  }
  m.samples = static_cast<long long>(distances.size());
  if (distances.empty()) return m;
  double sum = 0;
  for (double d : distances) sum += d;
  m.mean = sum / double(distances.size());
  m.max = *std::max_element(distances.begin(), distances.end());
  m.p95 = percentile(std::move(distances), 0.95);
  return m;
}

SlidingMeasure measure_sliding(const Scene& scene, const SlidingSettings& settings) {
  return measure_sliding(scene, sliding_samples(scene, settings), settings);
}

}  // namespace blobtex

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

namespace {

// The surface points of `mesh` that one primitive dominates (α > dominance), with that primitive.
void dominated_points(const Field& field, const TriangleMesh& mesh, double dominance, std::vector<Vec3>& points,
                      std::vector<int>& primitive) {
  std::vector<double> alpha(field.primitive_count());
  for (const Vec3& p : mesh.positions) {
    field.contributions(p, alpha);
    const auto best = std::max_element(alpha.begin(), alpha.end());
    if (best != alpha.end() && *best > dominance) {
      points.push_back(p);
      primitive.push_back(static_cast<int>(best - alpha.begin()));
    }
  }
}

// Frame f's points of the primitives not yet sampled, thinned by `stride` (an even stride, so
// every part is represented by its area), appended to `out`.
void take_newcomers(const std::vector<Vec3>& points, const std::vector<int>& primitive, std::vector<char>& sampled,
                    double stride, int f, SlidingSamples& out) {
  std::vector<std::size_t> fresh;
  for (std::size_t k = 0; k < points.size(); ++k)
    if (!sampled[static_cast<std::size_t>(primitive[k])]) fresh.push_back(k);
  const std::size_t keep = std::max<std::size_t>(1, static_cast<std::size_t>(std::ceil(double(fresh.size()) / stride)));
  for (std::size_t j = 0; j < keep && j < fresh.size(); ++j) {
    const std::size_t k = fresh[j * fresh.size() / keep];
    out.points.push_back(points[k]);
    out.primitive.push_back(primitive[k]);
    out.frame.push_back(f);
  }
  for (std::size_t k : fresh) sampled[static_cast<std::size_t>(primitive[k])] = 1;
}

}  // namespace

SlidingSamples sliding_samples(const Scene& scene, const SlidingSettings& settings) {
  const AnimationSettings& anim = require_animation(scene);
  SlidingSamples out;
  PolygonizeSettings poly;
  poly.resolution = settings.resolution.value_or(std::min(scene.mesh.resolution, 64));
  poly.bounds = scene.mesh.bounds;
  std::vector<char> sampled;
  int left = -1;      // primitives not yet sampled
  double stride = 0;  // candidates per kept point, set by the first frame with any
  // With max_frames, the frames looked at are as many, evenly spaced (a part that first dominates
  // between two of them is taken at the next).
  std::vector<int> scanned = {0};
  for (int f : compared_frames(0, anim.frames, settings.max_frames)) scanned.push_back(f);
  for (int f : scanned) {
    if (left == 0) break;
    settings.progress.check();
    const double t = anim.time_of_frame(f);
    const Field field(scene.model, scene.iso, t);
    if (left < 0) sampled.assign(static_cast<std::size_t>(field.primitive_count()), 0), left = field.primitive_count();
    std::vector<Vec3> points;
    std::vector<int> primitive;
    dominated_points(field, polygonize(field, poly), settings.dominance, points, primitive);
    if (points.empty()) continue;
    if (out.first_frame < 0) {
      out.first_frame = f;
      out.first_time = t;
      stride = std::max(1.0, double(points.size()) / std::max(1, settings.max_points));
    }
    take_newcomers(points, primitive, sampled, stride, f, out);
    left = static_cast<int>(std::count(sampled.begin(), sampled.end(), 0));
  }
  for (std::size_t i = 0; i < sampled.size(); ++i)
    if (!sampled[i]) out.unsampled.push_back(static_cast<int>(i));
  return out;
}

namespace {

// The samples [begin, end) of one reference frame, measured against every later frame compared.
void measure_group(const Scene& scene, const SlidingSamples& samples, std::size_t begin, std::size_t end,
                   const SlidingSettings& settings, const TextureSet& textures, SlidingMeasure& m,
                   std::vector<double>& distances) {
  const AnimationSettings& anim = *scene.animation;
  const int first = samples.frame[begin];
  const double t0 = anim.time_of_frame(first);
  const std::span<const Vec3> points(samples.points.data() + begin, end - begin);
  const std::span<const int> primitive(samples.primitive.data() + begin, end - begin);
  const Field field0(scene.model, scene.iso, t0);
  TexturingResult result;
  const std::vector<PointUv> reference = uvs_at(scene, field0, t0, points, primitive, result);
  m.counts.add(result.counts);
  const std::vector<int> frames = compared_frames(first, anim.frames, settings.max_frames);
  if (first == samples.first_frame) m.frames = static_cast<int>(frames.size());
  std::vector<Vec3> carried(points.size());
  for (std::size_t f = 0; f < frames.size(); ++f) {
    settings.progress.check();
    const double t = anim.time_of_frame(frames[f]);
    const Field field(scene.model, scene.iso, t);
    for (std::size_t k = 0; k < carried.size(); ++k) {
      const int i = primitive[k];
      const Affine motion = field.primitive_to_world(i) * field0.primitive_to_world(i).inverse();
      carried[k] = project_to_surface(field, motion * points[k]);
    }
    const std::vector<PointUv> now = uvs_at(scene, field, t, carried, primitive, result);
    m.counts.add(result.counts);
    // The frame's layers name the same textures as the reference's, in the same order.
    const std::vector<TexelMetric> metric = metrics(scene, result, textures, t0, t);
    for (std::size_t k = 0; k < now.size(); ++k) {
      if (!reference[k].valid || !now[k].valid) {
        ++m.skipped;
        continue;
      }
      distances.push_back(metric[now[k].layer](reference[k].uv, now[k].uv));
    }
    const double n = double(samples.points.size());
    settings.progress((double(begin) + double(end - begin) * double(f + 1) / double(frames.size())) / n);
  }
}

}  // namespace

SlidingMeasure measure_sliding(const Scene& scene, const SlidingSamples& samples, const SlidingSettings& settings) {
  require_animation(scene);
  SlidingMeasure m;
  m.first_frame = samples.first_frame;
  m.first_time = samples.first_time;
  m.points = static_cast<int>(samples.points.size());
  m.unsampled = samples.unsampled;
  if (samples.first_frame < 0 || samples.points.empty()) return m;
  const TextureSet textures = load_textures(scene);  // for their sizes
  std::vector<double> distances;
  const std::size_t n = samples.points.size();
  for (std::size_t begin = 0, end = 0; begin < n; begin = end) {
    end = begin;
    while (end < n && samples.frame[end] == samples.frame[begin]) ++end;
    m.reference_frames.emplace_back(samples.frame[begin], static_cast<int>(end - begin));
    measure_group(scene, samples, begin, end, settings, textures, m, distances);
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

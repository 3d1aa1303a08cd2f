// The ray tracer: exact ray–surface hits, thin parts and silhouettes, per-pixel particle (u,v),
// agreement with the rasterizer, determinism, shadows, anti-aliasing and mip footprints.
#include "blobtex/raytrace.hpp"

#include "blobtex/pipeline.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <numbers>
#include <mutex>
#include <random>

using namespace blobtex;

namespace {

constexpr double pi = std::numbers::pi;
constexpr double inf = std::numeric_limits<double>::infinity();

// q at which kernel k equals c (k decreasing on [0, reach]).
double iso_q(Kernel k, double c, double blobbiness = 3) {
  double lo = 0, hi = kernel_reach(k, blobbiness);
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (kernel_value(k, mid, blobbiness) > c ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

// First t ≥ 0 where the ray meets the sphere (c, r); nullopt on a miss.
std::optional<double> ray_sphere(const Vec3& o, const Vec3& d, const Vec3& c, double r) {
  const Vec3 w = o - c;
  const double b = w.dot(d), disc = b * b - (w.squaredNorm() - r * r);
  if (disc < 0) return std::nullopt;
  return -b - std::sqrt(disc);
}

Scene scene_from(const std::string& body) { return parse_scene("{\"blobtex\": 1, " + body + "}", "test.json"); }

std::string kernel_name(Kernel k) { return k == Kernel::wyvill ? "wyvill" : k == Kernel::metaball ? "metaball" : "blinn"; }

double wrap_distance(double a, double b) {
  const double d = std::abs(a - b) - std::floor(std::abs(a - b));
  return std::min(d, 1 - d);
}

Color pixel(const Image& im, int x, int y) { return im.at(x, y); }
bool is_background(const Image& im, int x, int y, const Color& bg) {
  const unsigned char* p = &im.rgb[(size_t(y) * im.width + x) * 3];
  for (int c = 0; c < 3; ++c)
    if (p[c] != (unsigned char)std::lround(bg[c] * 255)) return false;
  return true;
}

// Flat lighting: color = albedo (ambient 1, one light of intensity 0), no shadows.
RaySettings flat_settings(const Camera& cam, int w, int h, int samples) {
  RaySettings s;
  s.render.camera = cam;
  s.render.image.width = w;
  s.render.image.height = h;
  s.render.image.samples = samples;
  s.render.image.ambient = 1;
  s.render.image.shadows = false;
  s.render.image.background = Color(0, 0, 0);
  Light off;
  off.intensity = 0;
  s.render.lights = {off};
  return s;
}

}  // namespace

// Hits of a lone point blob (any kernel, under a rotation and non-uniform scale) are the
// analytic ray–ellipsoid hits: the sphere of radius q_iso·R mapped by the transform.
TEST(Intersect, LoneBlobMatchesAnalyticSphereForEveryKernelAndTransform) {
  const Vec3 c(0.3, -0.2, 0.1);
  const double R = 1.3;
  for (Kernel k : {Kernel::wyvill, Kernel::metaball, Kernel::blinn})
    for (bool transformed : {false, true}) {
      const std::string transform =
          transformed ? R"(, "transform": {"rotate": {"axis": [1, 2, 3], "degrees": 40}, "scale": [1.5, 0.7, 1.1], "translate": [0.2, 0, -0.3]})" : "";
      const Scene scene = scene_from(R"("model": {"point": {"center": [0.3, -0.2, 0.1], "radius": 1.3}, "kernel": ")" +
                                     kernel_name(k) + "\"" + transform + "}");
      const Field field(scene.model, scene.iso);
      const SurfaceIntersector isect(field, &scene.model);
      const double r = iso_q(k, 0.5) * R;
      const Affine M = field.primitive_to_world(0), inv = M.inverse();
      std::mt19937 rng(7);
      std::uniform_real_distribution<double> u01(0, 1);
      std::normal_distribution<double> g;
      int hits = 0, grazing = 0;
      for (int n = 0; n < 2000; ++n) {
        // Aim at the local sphere with impact parameter b; a quarter of the rays graze it.
        Vec3 dir(g(rng), g(rng), g(rng));
        dir.normalize();
        const Vec3 side = dir.unitOrthogonal();
        const double b = n % 4 == 0 ? r * (1 - std::pow(10.0, -2 - 5 * u01(rng))) : 1.1 * r * u01(rng);
        const Vec3 local_origin = c - 6 * dir + b * Eigen::AngleAxisd(2 * pi * u01(rng), dir).toRotationMatrix() * side;
        const Vec3 o = M * local_origin;
        const Vec3 d = (M.linear() * dir).normalized();
        // Analytic: intersect in the local frame, map back, measure along the world ray.
        const Vec3 lo = inv * o, ld = inv.linear() * d;
        const double scale = ld.norm();
        const auto lt = ray_sphere(lo, ld / scale, c, r);
        const auto hit = isect.intersect(Ray{o, d}, inf);
        if (!lt) {
          EXPECT_FALSE(hit) << kernel_name(k) << " b/r=" << b / r;
          continue;
        }
        ASSERT_TRUE(hit) << kernel_name(k) << " b/r=" << b / r;
        const double t = *lt / scale;
        EXPECT_NEAR(hit->t, t, 1e-6) << kernel_name(k) << " b/r=" << b / r;
        EXPECT_LT((hit->point - (o + t * d)).norm(), 1e-6);
        // Outward normal: the local sphere normal through the inverse transpose.
        const Vec3 ln = (lo + *lt / scale * ld - c).normalized();
        const Vec3 wn = (inv.linear().transpose() * ln).normalized();
        EXPECT_LT((hit->normal - wn).norm(), 1e-5);
        EXPECT_TRUE(hit->entering);
        ++hits;
        grazing += b > 0.99 * r;
      }
      EXPECT_GT(hits, 1000);
      EXPECT_GT(grazing, 300);
    }
}

// A ray starting inside reports the exit; t_min and t_max bound the search.
TEST(Intersect, InsideStartAndRangeLimits) {
  const Scene scene = scene_from(R"("model": {"point": {"center": [0, 0, 0], "radius": 1}})");
  const Field field(scene.model, scene.iso);
  const double r = iso_q(Kernel::wyvill, 0.5);
  const auto exit = intersect(field, Ray{Vec3::Zero(), Vec3::UnitX()}, inf);
  ASSERT_TRUE(exit);
  EXPECT_FALSE(exit->entering);
  EXPECT_NEAR(exit->t, r, 1e-7);
  EXPECT_NEAR(exit->normal.x(), 1, 1e-9);
  const Ray ray{Vec3(-3, 0, 0), Vec3::UnitX()};
  EXPECT_FALSE(intersect(field, ray, 3 - r - 1e-3));
  IntersectOptions past;
  past.t_min = 3;  // starts at the centre: the exit
  const auto far = intersect(field, ray, inf, past);
  ASSERT_TRUE(far);
  EXPECT_NEAR(far->t, 3 + r, 1e-7);
  EXPECT_FALSE(intersect(field, Ray{Vec3(-3, 2, 0), Vec3::UnitX()}, inf));
}

// Every operator (and a ricci with n < 1): the first crossing agrees with a brute-force scan
// along the ray (5·10⁴ samples, then bisection).
TEST(Intersect, OperatorsMatchDenseScan) {
  for (const char* file : {"blend", "union", "intersection", "difference", "ricci"}) {
    const Scene scene = load_scene(std::string(BLOBTEX_SOURCE_DIR) + "/scenes/operators/" + file + ".json");
    const Field field(scene.model, scene.iso);
    const SurfaceIntersector isect(field, &scene.model);
    const Aabb box = field.bounds();
    std::mt19937 rng(3);
    std::normal_distribution<double> g;
    int hits = 0;
    for (int n = 0; n < 150; ++n) {
      Vec3 d(g(rng), g(rng), g(rng));
      d.normalize();
      const Vec3 target = box.center() + 0.3 * box.size().cwiseProduct(Vec3(g(rng), g(rng), g(rng)));
      const Vec3 o = target - box.diagonal() * d;
      const double span = 2 * box.diagonal();
      const int N = 50000;
      std::optional<double> scan;
      double prev = field.value(o);
      for (int i = 1; i <= N && !scan; ++i) {
        const double t = span * i / N, f = field.value(o + t * d);
        if (f >= scene.iso && prev < scene.iso) {
          double a = span * (i - 1) / N, b = t;
          for (int k = 0; k < 60; ++k) {
            const double m = 0.5 * (a + b);
            (field.value(o + m * d) >= scene.iso ? b : a) = m;
          }
          scan = 0.5 * (a + b);
        }
        prev = f;
      }
      const auto hit = isect.intersect(Ray{o, d}, span);
      ASSERT_EQ(bool(hit), bool(scan)) << file << " ray " << n;
      if (!hit) continue;
      EXPECT_NEAR(hit->t, *scan, 1e-6 * box.diagonal()) << file << " ray " << n;
      ++hits;
    }
    EXPECT_GT(hits, 30) << file;
  }
}

// The per-primitive Lipschitz bound holds (and is not loose by more than 3.5×: tapers and the blinn reach loosen it) for each kernel
// and skeleton under a non-uniform transform, checked by finite differences.
TEST(Intersect, LipschitzBoundsHold) {
  const char* skeletons[] = {R"("point": {"center": [0, 0, 0], "radius": 0.8})",
                             R"("segment": {"a": [-1, 0, 0], "b": [1, 0.5, 0], "radius": 0.3, "radius_b": 0.6})",
                             R"("polyline": {"points": [[0,0,0], [1,0,0], [1,1,0]], "radii": [0.3, 0.5, 0.2]})",
                             R"("ring": {"center": [0, 0, 0], "normal": [0, 0, 1], "major": 1, "radius": 0.3})"};
  for (const char* skel : skeletons)
    for (Kernel k : {Kernel::wyvill, Kernel::metaball, Kernel::blinn}) {
      const Scene scene = scene_from(std::string("\"model\": {") + skel + ", \"kernel\": \"" + kernel_name(k) +
                                     R"(", "weight": 1.7, "transform": {"scale": [2, 0.5, 1], "rotate": {"axis": [1, 1, 0], "degrees": 30}}})");
      const Field field(scene.model, scene.iso);
      const SurfaceIntersector isect(field);
      const Aabb box = field.primitive_bounds(0);
      std::mt19937 rng(5);
      std::uniform_real_distribution<double> u(0, 1);
      double worst = 0;
      for (int n = 0; n < 20000; ++n) {
        const Vec3 x = box.min + box.size().cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
        worst = std::max(worst, field.sample(x).gradient.norm());
      }
      const double L = isect.lipschitz(0);
      EXPECT_LE(worst, L) << skel << " " << kernel_name(k);
      EXPECT_GT(worst, L / 3.5) << skel << " " << kernel_name(k);
    }
}

namespace {
// Distance from the line o + t·d (unit d) to the segment a–b: the squared distance to the line
// is a quadratic in the segment parameter.
double line_segment_distance(const Vec3& o, const Vec3& d, const Vec3& a, const Vec3& b) {
  auto dist2 = [&](double s) {
    const Vec3 w = a + s * (b - a) - o;
    return (w - w.dot(d) * d).squaredNorm();
  };
  const Vec3 e = b - a, w0 = a - o;
  const Vec3 ep = e - e.dot(d) * d, wp = w0 - w0.dot(d) * d;
  const double s = ep.squaredNorm() > 0 ? std::clamp(-wp.dot(ep) / ep.squaredNorm(), 0.0, 1.0) : 0.0;
  return std::sqrt(std::min({dist2(s), dist2(0), dist2(1)}));
}
}  // namespace

// A thin tilted segment (radius 0.05, ≈ 2.6 px thick) seen side-on: the hit mask is exactly
// the pixels whose centre ray passes within the analytic capsule radius, so every column it
// crosses has hits; grazing rays hit exactly inside the tube.
TEST(RayTrace, ThinSegmentHitsEveryColumn) {
  const Vec3 a(-1, 0, -0.3), b(1, 0, 0.3);
  const Scene scene = scene_from(R"("model": {"segment": {"a": [-1, 0, -0.3], "b": [1, 0, 0.3], "radius": 0.05}})");
  const Field field(scene.model, scene.iso);
  Camera cam;
  cam.eye = Vec3(0, -4, 0.3);
  cam.target = Vec3(0, 0, 0);
  RaySettings s = flat_settings(cam, 200, 150, 1);
  s.texture = false;
  s.aovs = true;
  const RayImage r = ray_trace(scene, field, s);
  const View view = make_view(cam, 200, 150);
  const double radius = 0.05 * iso_q(Kernel::wyvill, 0.5);
  const int x0 = int(std::ceil(view.project(a).x())), x1 = int(view.project(b).x());
  ASSERT_GT(x1 - x0, 100);
  int mismatches = 0, total = 0;
  for (int x = 0; x < 200; ++x) {
    int column = 0;
    for (int y = 0; y < 150; ++y) {
      const Ray ray = view.primary_ray(x + 0.5, y + 0.5);
      const double dist = line_segment_distance(ray.origin, ray.direction, a, b);
      const bool hit = r.aovs.hit[size_t(y) * 200 + x];
      if (std::abs(dist - radius) > 1e-9) mismatches += hit != (dist < radius);
      column += hit;
    }
    if (x >= x0 && x < x1) {
      EXPECT_GE(column, 2) << "column " << x;
    }
    total += column;
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(total, 250);
  // Grazing rays parallel to the page at offsets just inside/outside the tube.
  const Scene straight = scene_from(R"("model": {"segment": {"a": [-1, 0, 0], "b": [1, 0, 0], "radius": 0.05}})");
  const Field thin(straight.model, straight.iso);
  for (double f : {0.9, 0.99, 0.999, 0.9999, 0.99999, 1.00001, 1.001})
    for (double x : {-0.6, 0.0, 0.37}) {
      const auto hit = intersect(thin, Ray{Vec3(x, -2, f * radius), Vec3::UnitY()}, inf);
      EXPECT_EQ(bool(hit), f < 1) << f;
      if (hit) {
        EXPECT_NEAR(hit->t, 2 - radius * std::sqrt(1 - f * f), 1e-7);
      }
    }
}

// No holes or speckles: with one sample per pixel the hit mask of a lone blob is exactly the
// set of pixels whose centre ray meets the analytic sphere.
TEST(RayTrace, SilhouetteIsExact) {
  const Scene scene = scene_from(R"("model": {"point": {"center": [0.1, 0, 0.05], "radius": 1}})");
  const Field field(scene.model, scene.iso);
  Camera cam;
  cam.eye = Vec3(0.4, -3, 0.8);
  cam.target = Vec3(0, 0, 0);
  RaySettings s = flat_settings(cam, 160, 120, 1);
  s.texture = false;
  s.aovs = true;
  const RayImage r = ray_trace(scene, field, s);
  const View view = make_view(cam, 160, 120);
  const double radius = iso_q(Kernel::wyvill, 0.5);
  int mismatches = 0, hits = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) {
      const Ray ray = view.primary_ray(x + 0.5, y + 0.5);
      const bool expected = bool(ray_sphere(ray.origin, ray.direction, Vec3(0.1, 0, 0.05), radius));
      mismatches += expected != bool(r.aovs.hit[size_t(y) * 160 + x]);
      hits += expected;
      if (expected) {
        EXPECT_NEAR(r.aovs.depth[size_t(y) * 160 + x], *ray_sphere(ray.origin, ray.direction, Vec3(0.1, 0, 0.05), radius), 1e-6);
      }
    }
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(hits, 2000);
  EXPECT_EQ(r.stats.hits, hits);
  EXPECT_EQ(r.stats.primary_rays, 160 * 120);
}

// Lone blob + concentric sphere support, method single, kinematic: each pixel's (u,v) is the
// analytic spherical coordinate of its hit point (field lines are radial).
TEST(RayTrace, PerPixelUvIsSphericalCoordinates) {
  const Scene scene = scene_from(R"(
    "model": {"point": {"center": [0.2, -0.1, 0.3], "radius": 1.2}},
    "textures": {"c": {"checker": {"cells": [8, 4]}}},
    "texturing": {"method": "single", "motion": "kinematic", "support": {"sphere": {"center": [0.2, -0.1, 0.3], "radius": 2}},
                  "texture": "c", "tolerance": 1e-9},
    "camera": {"eye": [1, -4, 1.5], "target": [0.2, -0.1, 0.3]},
    "image": {"width": 160, "height": 120, "samples": 1})");
  const Field field(scene.model, scene.iso);
  RaySettings s;
  s.render = ray_render_settings(scene, field, 160, 120);
  s.aovs = true;
  const RayImage r = ray_trace(scene, field, s);
  int checked = 0;
  for (size_t i = 0; i < r.aovs.hit.size(); ++i) {
    if (!r.aovs.hit[i]) continue;
    const Vec3 d = (r.aovs.position[i] - Vec3(0.2, -0.1, 0.3)).normalized();
    if (std::hypot(d.x(), d.y()) < 1e-3) continue;  // u is undefined at the poles
    const double u = std::atan2(d.y(), d.x()) / (2 * pi) + 0.5, v = std::acos(d.z()) / pi;
    EXPECT_LT(wrap_distance(r.aovs.uv[i].x(), u), 1e-6);
    EXPECT_NEAR(r.aovs.uv[i].y(), v, 1e-6);
    ++checked;
  }
  EXPECT_GT(checked, 1000);
  EXPECT_EQ(r.stats.particles, r.stats.hits);
  EXPECT_EQ(r.stats.counts.lost, 0);
}

namespace {

struct Agreement {
  double silhouette_fraction = 0;  // pixels covered in one image only / all pixels
  double mean_difference = 0;      // mean |Δ| per channel over the pixels covered in both
  long long common = 0;
};

Agreement compare(const Image& a, const Image& b, const Color& background) {
  Agreement out;
  long long differ = 0;
  double sum = 0;
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x) {
      const bool ia = !is_background(a, x, y, background), ib = !is_background(b, x, y, background);
      if (ia != ib) ++differ;
      if (!(ia && ib)) continue;
      sum += (pixel(a, x, y) - pixel(b, x, y)).cwiseAbs().sum() / 3;
      ++out.common;
    }
  out.silhouette_fraction = double(differ) / (double(a.width) * a.height);
  out.mean_difference = out.common ? sum / double(out.common) : 0;
  return out;
}

Scene demo() { return load_scene(std::string(BLOBTEX_SOURCE_DIR) + "/scenes/demo.json"); }

}  // namespace

// Same scene and camera → same silhouette and texture placement as the rasterizer (the demo's
// lights cast no visible shadows; they are off here so that only placement is compared).
// Measured at 256×256, 4 samples: silhouettes differ in 0.10% of the pixels (anti-aliased edge
// pixels: regular vs jittered samples, mesh chords vs the exact surface); mean color difference
// inside 0.0065 (checker edges: per-pixel particles vs uv interpolated across triangles). Bounds:
// 1% (the issue's) and 0.015 (about twice the measured value).
TEST(RayTrace, AgreesWithRasterizerOnDemo) {
  Scene scene = demo();
  scene.image.shadows = false;
  const TexturedMesh mesh = build_textured_mesh(scene, {});
  const Image raster = render_textured_mesh(scene, mesh, 256, 256);
  const RayImage ray = render_ray_traced(scene, 0, 256, 256);
  const Agreement a = compare(raster, ray.image, scene.image.background);
  std::printf("raster vs ray: silhouette %.4f%% of pixels, mean |Δcolor| %.4f over %lld pixels\n",
              100 * a.silhouette_fraction, a.mean_difference, a.common);
  EXPECT_GT(a.common, 10000);
  EXPECT_LT(a.silhouette_fraction, 0.01);
  EXPECT_LT(a.mean_difference, 0.015);
  EXPECT_EQ(ray.stats.counts.lost, 0);
  EXPECT_EQ(ray.stats.particles, ray.stats.hits);
  EXPECT_EQ(ray.stats.primary_rays, 256LL * 256 * scene.image.samples);
}

// Without a camera both renderers frame the same box (the mesh's vertex box), so the
// silhouettes still agree (measured: 0.05% of the pixels differ, mean |Δcolor| 0.005).
TEST(RayTrace, FramesLikeTheRasterizerWithoutACamera) {
  const Scene scene = scene_from(R"(
    "model": {"blend": [{"segment": {"a": [-1, 0, 0], "b": [1, 0.3, 0], "radius": 0.6}}, {"point": {"center": [1.2, 0, 0.5], "radius": 0.8}}]},
    "textures": {"c": {"checker": {"cells": [8, 4]}}},
    "texturing": {"method": "projection", "support": {"sphere": {"center": [0, 0, 0], "radius": 3}}, "texture": "c"},
    "mesh": {"resolution": 64},
    "image": {"width": 160, "height": 120, "samples": 1, "shadows": false})");
  ASSERT_FALSE(scene.camera);
  const TexturedMesh mesh = build_textured_mesh(scene, {});
  const Image raster = render_textured_mesh(scene, mesh, 160, 120);
  const RayImage ray = render_ray_traced(scene, 0, 160, 120);
  const Agreement a = compare(raster, ray.image, scene.image.background);
  std::printf("no camera: silhouette %.3f%%, mean |Δcolor| %.4f over %lld pixels\n", 100 * a.silhouette_fraction, a.mean_difference, a.common);
  EXPECT_GT(a.common, 2000);
  EXPECT_LT(a.silhouette_fraction, 0.01);
  EXPECT_LT(a.mean_difference, 0.03);
}

// The same scene gives the same bytes on every run and for any thread count (the demo, and a
// color-blend scene: one texture layer per primitive).
TEST(RayTrace, DeterministicAcrossRunsAndThreads) {
  for (const char* file : {"/scenes/demo.json", "/scenes/operators/blend.json"}) {
    const Scene scene = load_scene(std::string(BLOBTEX_SOURCE_DIR) + file);
    auto render = [&] { return render_ray_traced(scene, 0.5, 96, 72).image.rgb; };
    const auto first = render();
    EXPECT_EQ(first, render()) << file;
    std::vector<unsigned char> one, two;
    {
      tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
      one = render();
    }
    {
      tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
      two = render();
    }
    EXPECT_EQ(one, first) << file;
    EXPECT_EQ(two, first) << file;
  }
}

// A small blob above a wide flat one, light straight down: the floor under the blob is lit by
// ambient only with shadows on, and lit like its surroundings with shadows off.
TEST(RayTrace, ShadowsDarkenOnlyUnderTheOccluder) {
  const Scene scene = scene_from(R"("model": {"blend": [
      {"point": {"center": [0, 0, 0], "radius": 1}, "transform": {"scale": [5, 5, 0.4]}},
      {"point": {"center": [0, 0, 1.6], "radius": 0.8}}]},
    "camera": {"eye": [0, -5, 6], "target": [0, 0, 0]},
    "lights": [{"direction": [0, 0, -1], "intensity": 0.8}],
    "image": {"width": 120, "height": 90, "samples": 1, "ambient": 0.2})");
  const Field field(scene.model, scene.iso);
  RaySettings s;
  s.render = ray_render_settings(scene, field, 120, 90);
  s.texture = false;
  s.aovs = true;
  const RayImage lit = ray_trace(scene, field, s);
  s.render.image.shadows = false;
  const RayImage flat = ray_trace(scene, field, s);
  const double r_small = 0.8 * iso_q(Kernel::wyvill, 0.5);
  int under = 0, around = 0;
  for (int y = 0; y < 90; ++y)
    for (int x = 0; x < 120; ++x) {
      const size_t i = size_t(y) * 120 + x;
      if (!lit.aovs.hit[i] || lit.aovs.position[i].z() > 0.5) continue;  // the floor only
      const double rho = lit.aovs.position[i].head<2>().norm();
      const float a = lit.image.at(x, y)[0], b = flat.image.at(x, y)[0];
      if (rho < 0.8 * r_small) {  // in the umbra: ambient only, 0.8 · 0.2
        EXPECT_NEAR(a, 0.8f * 0.2f, 1.5 / 255) << x << "," << y;
        EXPECT_GT(b, 0.5f);
        ++under;
      } else if (rho > 1.3 * r_small) {
        EXPECT_EQ(a, b) << x << "," << y;
        ++around;
      }
    }
  EXPECT_GT(under, 20);
  EXPECT_GT(around, 500);
  EXPECT_GT(lit.stats.shadowed, 20);
  EXPECT_EQ(flat.stats.shadow_rays, 0);
}

// Anti-aliasing: with flat shading a pixel's value is its covered fraction; summed over the
// image it is the sphere's projected area (a circle of radius f·tan(asin(r/D)) on the axis).
// Square (16) and non-square (6) sample counts both converge; the background fills misses.
TEST(RayTrace, StratifiedSamplesMeasureCoverage) {
  const Scene scene = scene_from(R"("model": {"point": {"center": [0, 0, 0], "radius": 1}})");
  const Field field(scene.model, scene.iso);
  Camera cam;
  cam.eye = Vec3(0, -5, 0);
  cam.target = Vec3::Zero();
  cam.fov = 20;
  const double r = iso_q(Kernel::wyvill, 0.5);
  for (int samples : {16, 6}) {
    RaySettings s = flat_settings(cam, 64, 48, samples);
    s.texture = false;
    s.base_color = Color(1, 1, 1);
    const RayImage out = ray_trace(scene, field, s);
    const View view = make_view(cam, 64, 48);
    const double radius_px = view.focal * std::tan(std::asin(r / 5));
    double coverage = 0;
    int partial = 0;
    for (int y = 0; y < 48; ++y)
      for (int x = 0; x < 64; ++x) {
        const float c = out.image.at(x, y)[1];
        coverage += c;
        partial += c > 0.02f && c < 0.98f;
      }
    EXPECT_NEAR(coverage, pi * radius_px * radius_px, 0.01 * pi * radius_px * radius_px) << samples;
    EXPECT_GT(partial, 40) << samples;
    EXPECT_EQ(out.image.at(0, 0), Color(0, 0, 0));
    EXPECT_EQ(out.stats.primary_rays, 64LL * 48 * samples);
  }
}

// Mip footprints: a fine checker (512×256 cells) seen from afar filters to its mean color
// instead of aliasing into random cells.
TEST(RayTrace, DistantCheckerDoesNotAlias) {
  const Scene scene = scene_from(R"(
    "model": {"point": {"center": [0, 0, 0], "radius": 1}},
    "textures": {"c": {"checker": {"cells": [512, 256], "colors": ["#ffffff", "#000000"]}}},
    "texturing": {"method": "projection", "support": {"sphere": {"center": [0, 0, 0], "radius": 2}}, "texture": "c"})");
  const Field field(scene.model, scene.iso);
  Camera cam;
  cam.eye = Vec3(0, -2.5, 0);
  cam.target = Vec3::Zero();
  RaySettings s = flat_settings(cam, 80, 80, 1);  // the sphere is ≈ 46 px wide: ≈ 5 cells per pixel
  s.aovs = true;
  const RayImage out = ray_trace(scene, field, s);
  const Texture checker(scene.textures.at("c"));
  auto stats = [&](auto value) {
    double sum = 0, sum2 = 0;
    int n = 0;
    for (int y = 32; y < 48; ++y)
      for (int x = 32; x < 48; ++x) {
        const double v = value(x, y);
        sum += v;
        sum2 += v * v;
        ++n;
      }
    const double mean = sum / n;
    return std::pair{mean, std::sqrt(std::max(0.0, sum2 / n - mean * mean))};
  };
  const auto [mean, sd] = stats([&](int x, int y) { return out.image.at(x, y)[0]; });
  EXPECT_NEAR(mean, 0.5, 0.05);
  EXPECT_LT(sd, 0.05);
  // The same pixels' (u,v) point-sampled: black or white at random.
  const auto [point_mean, point_sd] = stats([&](int x, int y) { return checker.sample(out.aovs.uv[size_t(y) * 80 + x])[0]; });
  EXPECT_GT(point_sd, 0.3);
  std::printf("filtered: mean %.3f sd %.3f; point-sampled: mean %.3f sd %.3f\n", mean, sd, point_mean, point_sd);
}

// Progress runs up to 1; a raised cancel flag stops the render with Cancelled.
TEST(RayTrace, ProgressAndCancel) {
  const Scene scene = demo();
  const Field field(scene.model, scene.iso);
  RaySettings s;
  s.render = ray_render_settings(scene, field, 48, 36);
  std::vector<double> seen;
  std::mutex m;
  s.render.progress.report = [&](double f) {
    std::lock_guard lock(m);
    seen.push_back(f);
  };
  ray_trace(scene, field, s);
  ASSERT_FALSE(seen.empty());
  EXPECT_DOUBLE_EQ(seen.back(), 1.0);
  std::atomic<bool> cancel{true};
  s.render.progress.report = nullptr;
  s.render.progress.cancel = &cancel;
  EXPECT_THROW(ray_trace(scene, field, s), Cancelled);
}

// The CLI renders with --renderer ray, and refuses --trajectories with it (exit code 2).
TEST(RayTrace, CommandLine) {
  const std::string out = (std::filesystem::temp_directory_path() / "blobtex_ray_cli.png").string();
  std::filesystem::remove(out);
  const std::string base = std::string(BLOBTEX_CLI) + " render " + BLOBTEX_SOURCE_DIR + "/scenes/demo.json --renderer ray --quiet";
  EXPECT_EQ(std::system((base + " --width 40 --height 30 -o " + out).c_str()), 0);
  const Image image = read_image(out);
  EXPECT_EQ(image.width, 40);
  EXPECT_EQ(image.height, 30);
  const int status = std::system((base + " --trajectories -o " + out + " 2>/dev/null").c_str());
  EXPECT_EQ(WEXITSTATUS(status), 2);
  std::filesystem::remove(out);
}

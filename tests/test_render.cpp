// Tests of the software rasterizer: camera, unwrap, shading, z-buffer, perspective, supersampling,
// clipping, overlays, determinism and cancellation.
#include "blobtex/atlas.hpp"
#include "blobtex/render.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <numbers>
#include <random>

using namespace blobtex;

namespace {

constexpr double pi = std::numbers::pi;
constexpr double tol8 = 2.0 / 255;

// Quad o, o+du, o+du+dv, o+dv with uv running linearly from uv0 to uv1 and normal du × dv.
TriangleMesh quad(const Vec3& o, const Vec3& du, const Vec3& dv, Vec2 uv0 = {0, 0}, Vec2 uv1 = {1, 1}) {
  TriangleMesh m;
  m.positions = {o, o + du, o + du + dv, o + dv};
  const Vec3 n = du.cross(dv).normalized();
  m.normals.assign(4, n);
  m.uvs = {uv0, {uv1.x(), uv0.y()}, uv1, {uv0.x(), uv1.y()}};
  m.triangles = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

void append(TriangleMesh& dst, const TriangleMesh& src) {
  const int base = int(dst.positions.size());
  for (size_t i = 0; i < src.positions.size(); ++i) {
    dst.positions.push_back(src.positions[i]);
    dst.normals.push_back(src.normals[i]);
    dst.uvs.push_back(src.uvs[i]);
  }
  for (const auto& t : src.triangles) dst.triangles.push_back(t + Eigen::Vector3i::Constant(base));
}

Color pixel(const Image& im, int x, int y) {
  const unsigned char* p = &im.rgb[(size_t(y) * im.width + x) * 3];
  return Color(p[0], p[1], p[2]) / 255.0f;
}

// Where a channel crosses `level` along a row (dx = 1) or column (dx = 0) of pixels from `from`
// to `to` (exclusive), in pixel coordinates (centres at i + 0.5), interpolating between centres.
std::vector<double> crossings(const Image& im, int channel, bool along_x, int fixed, int from, int to, double level) {
  std::vector<double> out;
  auto value = [&](int i) { return double(along_x ? pixel(im, i, fixed)[channel] : pixel(im, fixed, i)[channel]); };
  for (int i = from; i + 1 < to; ++i) {
    const double a = value(i) - level, b = value(i + 1) - level;
    if ((a < 0) != (b < 0)) out.push_back(i + 0.5 + a / (a - b));
  }
  return out;
}

Camera front_camera(double distance = 4) {
  Camera c;
  c.eye = Vec3(0, -distance, 0);
  c.target = Vec3::Zero();
  c.up = Vec3::UnitZ();
  c.fov = 40;
  return c;
}

// Settings with one light travelling `light` (lit side faces −light) and ambient + intensity = 1.
RenderSettings settings_for(const Camera& cam, int w = 200, int h = 150, int samples = 1,
                            const Vec3& light = Vec3(0, 1, 0), double ambient = 0.2, double intensity = 0.8) {
  RenderSettings s;
  s.camera = cam;
  s.image.width = w;
  s.image.height = h;
  s.image.samples = samples;
  s.image.ambient = ambient;
  s.image.background = Color(0, 0, 0);
  Light l;
  l.direction = light;
  l.intensity = intensity;
  s.lights = {l};
  return s;
}

TextureSpec checker(int cu, int cv) {
  TextureSpec spec;
  spec.pattern = CheckerPattern{cu, cv};
  return spec;
}

void expect_color_near(const Color& a, const Color& b, double tol) {
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(a[c], b[c], tol) << "channel " << c;
}

// A UV sphere (for whole-pipeline tests): u around z, v from the pole, seams and poles included.
TriangleMesh uv_sphere(int nu, int nv, double r) {
  TriangleMesh m;
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i <= nu; ++i) {
      const double u = double(i % nu) / nu, v = double(j) / nv;
      const double phi = 2 * pi * (u - 0.5), theta = pi * v;
      const Vec3 n(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta));
      m.positions.push_back(r * n);
      m.normals.push_back(n);
      m.uvs.emplace_back(u, v);
    }
  auto id = [&](int i, int j) { return j * (nu + 1) + i; };
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      m.triangles.emplace_back(id(i, j), id(i, j + 1), id(i + 1, j + 1));
      m.triangles.emplace_back(id(i, j), id(i + 1, j + 1), id(i + 1, j));
    }
  return m;
}

// A mesh with one texture layer on its own uvs.
RasterInput textured(const TriangleMesh& mesh, const Texture& tex) {
  RasterInput in;
  in.mesh = &mesh;
  in.layers.push_back({nullptr, nullptr, &tex});
  return in;
}

}  // namespace

// The tile shader's batch (its specular power vectorized) against shade() sample by sample:
// two lights, samples lit, unlit and exactly at the highlight's edge, shininess from 0 to 1e4.
TEST(RenderShading, SamplesInABatchShadeAsOneByOne) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  const auto unit = [&] { return Vec3(u(rng), u(rng), u(rng)).normalized(); };
  std::vector<Light> lights(2);
  lights[1].direction = Vec3(1, 0.5, 0.2);
  lights[1].color = Color(1, 0.8f, 0.6f);
  const std::vector<ShadingLight> prepared = shading_lights(lights);
  std::vector<ShadingSample> samples(500);
  for (ShadingSample& s : samples) {
    s.albedo = Color(float(0.5 + 0.5 * u(rng)), float(0.5 + 0.5 * u(rng)), float(0.5 + 0.5 * u(rng)));
    s.normal = unit();
    s.to_eye = unit();
  }
  samples[0].normal = prepared[0].to_light, samples[0].to_eye = prepared[0].to_light;  // cos_h = 1
  samples[1].normal = Vec3(0, 0, 1), samples[1].to_eye = Vec3(0, 0, -1);               // half ⟂ normal
  for (double shininess : {0.0, 1.0, 32.0, 40.0, 1e4}) {
    ImageSettings im;
    im.specular = 0.5;
    im.shininess = shininess;
    std::vector<Color> batch(samples.size());
    shade_samples(samples, prepared, im, batch);
    double worst = 0;
    int lit = 0;
    for (size_t k = 0; k < samples.size(); ++k) {
      const Color one = shade(samples[k].albedo, samples[k].normal, samples[k].to_eye, prepared, im);
      worst = std::max(worst, double((batch[k] - one).cwiseAbs().maxCoeff()));
      lit += one.maxCoeff() > 0.2f * float(samples[k].albedo.maxCoeff()) + 1e-3f;
    }
    EXPECT_LE(worst, 2e-7) << "shininess " << shininess;  // a float ulp or so at 1
    EXPECT_GT(lit, 100) << shininess;                      // the lights reach most samples
  }
}

TEST(RenderCamera, AxisPointAtCentreAndFovTopEdgeAtRowZero) {
  Camera cam;
  cam.eye = Vec3(1, 2, 3);
  cam.target = Vec3(4, -1, 0.5);
  cam.up = Vec3(0.1, 0.2, 1);  // not orthogonal: gets orthogonalized
  cam.fov = 50;
  const View view = make_view(cam, 640, 480);
  const Vec3 axis = view.project(cam.eye + 7 * (cam.target - cam.eye));
  EXPECT_NEAR(axis.x(), 320, 1e-9);
  EXPECT_NEAR(axis.y(), 240, 1e-9);
  EXPECT_NEAR(std::abs(view.forward.dot(view.up)), 0, 1e-12);
  EXPECT_NEAR(view.right.cross(view.up).dot(view.forward), -1, 1e-12);  // right-handed, looking down −z
  const double d = 3.5, t = std::tan(25 * pi / 180);
  const Vec3 top = view.project(view.eye + d * view.forward + d * t * view.up);
  EXPECT_NEAR(top.x(), 320, 1e-9);
  EXPECT_NEAR(top.y(), 0, 1e-9);
  EXPECT_NEAR(top.z(), d, 1e-12);
  // The primary ray through a projected point passes through it.
  const Vec3 p(2, -3, 1.5);
  const Vec3 px = view.project(p);
  const Ray ray = view.primary_ray(px.x(), px.y());
  EXPECT_NEAR((p - ray.origin).normalized().dot(ray.direction), 1, 1e-12);
}

TEST(RenderCamera, WorldRightIsImageRightAndUpIsUp) {
  const View view = make_view(front_camera(), 200, 100);
  EXPECT_GT(view.project(Vec3(1, 0, 0)).x(), 100);
  EXPECT_LT(view.project(Vec3(0, 0, 1)).y(), 50);
  EXPECT_NEAR(view.z_near, 4e-3, 1e-15);
}

TEST(RenderCamera, FrameBoundsFillsEightyPercent) {
  Aabb box;
  box.extend(Vec3(-3, -2, -1));
  box.extend(Vec3(3, 2, 2));
  const Camera cam = frame_bounds(box, 800.0 / 600.0, 40);
  EXPECT_NEAR((cam.target - box.center()).norm(), 0, 1e-12);
  const Vec3 dir = (cam.eye - cam.target).normalized();
  EXPECT_NEAR(dir.dot(Vec3(0, -1, 0.35).normalized()), 1, 1e-12);
  const View view = make_view(cam, 800, 600);
  double extent = 0;
  for (int i = 0; i < 8; ++i) {
    const Vec3 c((i & 1) ? 3 : -3, (i & 2) ? 2 : -2, (i & 4) ? 2 : -1);
    const Vec3 p = view.project(c);
    extent = std::max({extent, std::abs(p.x() - 400) / 400, std::abs(p.y() - 300) / 300});
  }
  EXPECT_NEAR(extent, 0.8, 1e-9);
}

TEST(RenderUnwrap, SeamTriangleSpansTheShortWay) {
  std::array<Vec2, 3> uv{Vec2(0.95, 0.4), Vec2(0.05, 0.5), Vec2(0.0, 0.45)};
  unwrap_triangle_uv(uv);
  const double lo = std::min({uv[0].x(), uv[1].x(), uv[2].x()}), hi = std::max({uv[0].x(), uv[1].x(), uv[2].x()});
  EXPECT_LE(hi - lo, 0.5);
  EXPECT_DOUBLE_EQ(uv[0].x(), 0.95);
  EXPECT_DOUBLE_EQ(uv[1].x(), 1.05);
  EXPECT_DOUBLE_EQ(uv[2].x(), 1.0);
  EXPECT_DOUBLE_EQ(uv[1].y(), 0.5);  // v untouched
  // A triangle that does not cross the seam is left alone, even when wide.
  std::array<Vec2, 3> wide{Vec2(0.3, 0.5), Vec2(0.6, 0.5), Vec2(0.9, 0.6)};
  unwrap_triangle_uv(wide);
  EXPECT_DOUBLE_EQ(wide[0].x(), 0.3);
  EXPECT_DOUBLE_EQ(wide[1].x(), 0.6);
  EXPECT_DOUBLE_EQ(wide[2].x(), 0.9);
}

TEST(RenderUnwrap, PoleVertexTakesMeanOfOthers) {
  std::array<Vec2, 3> uv{Vec2(0.7, 0.0), Vec2(0.1, 0.2), Vec2(0.3, 0.2)};
  unwrap_triangle_uv(uv);
  EXPECT_DOUBLE_EQ(uv[0].x(), 0.2);
  EXPECT_DOUBLE_EQ(uv[0].y(), 0.0);
  // Pole at v = 1 next to the seam: the others are unwrapped first, the pole takes their mean.
  std::array<Vec2, 3> seam{Vec2(0.5, 1.0 - 1e-8), Vec2(0.96, 0.9), Vec2(0.02, 0.9)};
  unwrap_triangle_uv(seam);
  EXPECT_DOUBLE_EQ(seam[1].x(), 0.96);
  EXPECT_DOUBLE_EQ(seam[2].x(), 1.02);
  EXPECT_DOUBLE_EQ(seam[0].x(), 0.99);
  // Without the pole rule the pole's u counts like any other.
  std::array<Vec2, 3> plain{Vec2(0.8, 0.0), Vec2(0.1, 0.2), Vec2(0.3, 0.2)};
  unwrap_triangle_uv(plain, false);
  EXPECT_DOUBLE_EQ(plain[0].x(), 0.8);
  EXPECT_DOUBLE_EQ(plain[1].x(), 1.1);
  EXPECT_DOUBLE_EQ(plain[2].x(), 1.3);
}

// A torus support's v wraps too: its seam is cut like u's, and no vertex is taken for a pole.
TEST(RenderUnwrap, PeriodicVSpansTheShortWayToo) {
  std::array<Vec2, 3> uv{Vec2(0.95, 0.97), Vec2(0.05, 0.02), Vec2(0.0, 0.1)};
  unwrap_triangle_uv(uv, true, true);
  EXPECT_DOUBLE_EQ(uv[0].x(), 0.95);
  EXPECT_DOUBLE_EQ(uv[1].x(), 1.05);
  EXPECT_DOUBLE_EQ(uv[2].x(), 1.0);
  EXPECT_DOUBLE_EQ(uv[0].y(), 0.97);
  EXPECT_DOUBLE_EQ(uv[1].y(), 1.02);
  EXPECT_DOUBLE_EQ(uv[2].y(), 1.1);
  // Without periodic_v, v stays and v = 1 − 1e-7 counts as a pole (its u the others' mean).
  std::array<Vec2, 3> sphere{Vec2(0.2, 0.97), Vec2(0.9, 1 - 1e-7), Vec2(0.4, 0.1)};
  std::array<Vec2, 3> torus = sphere;
  unwrap_triangle_uv(sphere, true, false);
  unwrap_triangle_uv(torus, true, true);
  EXPECT_DOUBLE_EQ(sphere[1].y(), 1 - 1e-7);
  EXPECT_DOUBLE_EQ(sphere[1].x(), 0.5 * (0.2 + 0.4));
  EXPECT_DOUBLE_EQ(torus[1].x(), 0.9);  // no poles on a torus: u is cut at its seam instead
  EXPECT_DOUBLE_EQ(torus[0].x(), 1.2);
  EXPECT_DOUBLE_EQ(torus[2].y(), 1.1);
  EXPECT_DOUBLE_EQ(torus[0].y(), 0.97);
}

TEST(RenderShade, LambertAmbientAndSpecular) {
  ImageSettings image;
  image.ambient = 0.2;
  Light l;
  l.direction = Vec3(0, 0, -2);
  l.intensity = 0.6;
  const std::vector<Light> lights{l};
  const Vec3 n = Vec3::UnitZ();
  EXPECT_NEAR(shade(Color(1, 1, 1), n, n, lights, image)[0], 0.8, 1e-6);
  const Vec3 n60(std::sin(pi / 3), 0, std::cos(pi / 3));
  EXPECT_NEAR(shade(Color(1, 1, 1), n60, n, lights, image)[1], 0.5, 1e-6);
  EXPECT_NEAR(shade(Color(1, 1, 1), -n, n, lights, image)[2], 0.2, 1e-6);  // unlit side: ambient only
  const float vis[1] = {0.5f};
  EXPECT_NEAR(shade(Color(1, 1, 1), n, n, lights, image, vis)[0], 0.5, 1e-6);
  image.specular = 0.5;
  image.shininess = 8;
  // Half vector = normal: highlight = specular · intensity, added uncolored.
  EXPECT_NEAR(shade(Color(0.5f, 0.5f, 0.5f), n, n, lights, image)[0], 0.5 * 0.8 + 0.5 * 0.6, 1e-6);
}

TEST(RenderRaster, CheckerQuadQuadrantsMatchTexture) {
  const Texture tex(checker(2, 2));
  const TriangleMesh mesh = quad(Vec3(-1, 0, -1), Vec3(2, 0, 0), Vec3(0, 0, 2));  // normal −y: faces the camera
  RasterInput in;
  in.mesh = &mesh;
  in.layers.push_back({nullptr, nullptr, &tex});
  const RenderSettings s = settings_for(front_camera());
  RenderStats stats;
  const Image im = rasterize(in, s, &stats);
  ASSERT_EQ(im.width, 200);
  ASSERT_EQ(im.height, 150);
  EXPECT_EQ(stats.triangles_drawn, 2);
  const View view = make_view(s.camera, 200, 150);
  for (double x : {-0.5, 0.5})
    for (double z : {-0.5, 0.5}) {
      const Vec3 p = view.project(Vec3(x, 0, z));
      const Color expected = tex.sample(Vec2((x + 1) / 2, (z + 1) / 2));
      expect_color_near(pixel(im, int(p.x()), int(p.y())), expected, tol8);
    }
  // The two checker colors really differ (the test is not vacuous).
  EXPECT_GT((tex.sample(Vec2(0.25, 0.25)) - tex.sample(Vec2(0.75, 0.25))).norm(), 0.3);
}

TEST(RenderRaster, PerspectiveCorrectCheckerBoundaryOnTiltedQuad) {
  const Texture tex(checker(2, 2));
  const double a = 60 * pi / 180;
  const Vec3 up(0, std::sin(a), std::cos(a));  // tilted 60° away from the camera
  const TriangleMesh mesh = quad(Vec3(-1, 0, 0) - up, Vec3(2, 0, 0), 2 * up);
  RasterInput in;
  in.mesh = &mesh;
  in.layers.push_back({nullptr, nullptr, &tex});
  const Camera cam = front_camera(2.5);
  const RenderSettings s = settings_for(cam, 400, 300);
  const Image im = rasterize(in, s);
  const View view = make_view(cam, 400, 300);
  const int col = int(view.project(Vec3(0.5, 0, 0)).x());
  const double top = view.project(up + Vec3(0.5, 0, 0)).y(), bottom = view.project(-up + Vec3(0.5, 0, 0)).y();
  const double mid3d = view.project(Vec3(0.5, 0, 0)).y();
  const double mid_screen = 0.5 * (top + bottom);
  ASSERT_GT(std::abs(mid3d - mid_screen), 5);  // the two candidates are far apart
  const double level = 0.5 * (tex.sample(Vec2(0.75, 0.25))[1] + tex.sample(Vec2(0.75, 0.75))[1]);
  // Shading is uniform on the plane: scale the level by it (measured well inside a cell).
  const double shading = pixel(im, col, int(mid3d) + 10)[1] / tex.sample(Vec2(0.75, 0.25))[1];
  const auto found = crossings(im, 1, false, col, int(top) + 3, int(bottom) - 3, level * shading);
  ASSERT_EQ(found.size(), 1u);
  EXPECT_NEAR(found[0], mid3d, 1.0);
}

TEST(RenderRaster, SeamQuadIsUnwrappedPerTriangle) {
  const Texture tex(checker(2, 1));
  // u runs 0.8 → 1.1 across the seam (stored as 0.8 → 0.1): the cell boundary u = 1 sits at 2/3.
  TriangleMesh mesh = quad(Vec3(-1, 0, -1), Vec3(2, 0, 0), Vec3(0, 0, 2), Vec2(0.8, 0.2), Vec2(0.1, 0.8));
  RasterInput in;
  in.mesh = &mesh;
  in.layers.push_back({nullptr, nullptr, &tex});
  const Camera cam = front_camera();
  const RenderSettings s = settings_for(cam, 400, 300);
  const Image im = rasterize(in, s);
  const View view = make_view(cam, 400, 300);
  const int row = 150;
  const double left = view.project(Vec3(-1, 0, 0)).x(), right = view.project(Vec3(1, 0, 0)).x();
  const double level = 0.5 * (tex.sample(Vec2(0.25, 0.5))[1] + tex.sample(Vec2(0.75, 0.5))[1]);
  const auto found = crossings(im, 1, true, row, int(left) + 3, int(right) - 3, level);
  ASSERT_EQ(found.size(), 1u);
  EXPECT_NEAR(found[0], left + (right - left) * 2.0 / 3.0, 1.0);
  // Without unwrapping the boundary would be where u = 0.5, at 3/7 of the width.
  in.layers[0].periodic_u = false;
  const Image raw = rasterize(in, s);
  const auto raw_found = crossings(raw, 1, true, row, int(left) + 3, int(right) - 3, level);
  ASSERT_EQ(raw_found.size(), 1u);
  EXPECT_NEAR(raw_found[0], left + (right - left) * 3.0 / 7.0, 1.0);
}

TEST(RenderRaster, NearerQuadWinsRegardlessOfOrder) {
  const Texture tex(checker(2, 1));
  // Constant uv per quad picks one checker cell each: near = cell at u 0.25, far = u 0.75.
  const TriangleMesh near_quad = quad(Vec3(-1, -1, -1), Vec3(2, 0, 0), Vec3(0, 0, 2), Vec2(0.25, 0.5), Vec2(0.25, 0.5));
  const TriangleMesh far_quad =
      quad(Vec3(-0.5, 1, -1.5), Vec3(3, 0, 0), Vec3(0, 0, 3), Vec2(0.75, 0.5), Vec2(0.75, 0.5));
  const Color near_color = tex.sample(Vec2(0.25, 0.5)), far_color = tex.sample(Vec2(0.75, 0.5));
  const Camera cam = front_camera(5);
  const RenderSettings s = settings_for(cam);
  const View view = make_view(cam, 200, 150);
  for (int order = 0; order < 2; ++order) {
    TriangleMesh mesh;
    append(mesh, order ? far_quad : near_quad);
    append(mesh, order ? near_quad : far_quad);
    RasterInput in;
    in.mesh = &mesh;
    in.layers.push_back({nullptr, nullptr, &tex});
    const Image im = rasterize(in, s);
    const Vec3 overlap = view.project(Vec3(0, -1, 0));
    expect_color_near(pixel(im, int(overlap.x()), int(overlap.y())), near_color, tol8);
    const Vec3 far_only = view.project(Vec3(1.8, 1, 0));
    expect_color_near(pixel(im, int(far_only.x()), int(far_only.y())), far_color, tol8);
  }
}

TEST(RenderRaster, LambertOnQuadsFacingAndAtSixtyDegrees) {
  TriangleMesh mesh = quad(Vec3(-1, 0, -1), Vec3(2, 0, 0), Vec3(0, 0, 2));  // normal −y
  RasterInput in;
  in.mesh = &mesh;
  in.base_color = Color(1, 1, 1);
  const Camera cam = front_camera();
  // Light travels +y: the quad faces it.
  const Image lit = rasterize(in, settings_for(cam, 200, 150, 1, Vec3(0, 1, 0), 0.2, 0.6));
  EXPECT_NEAR(pixel(lit, 100, 75)[0], 0.8, tol8);
  // Light at 60° to the normal.
  const Vec3 dir(std::sin(pi / 3), std::cos(pi / 3), 0);
  const Image tilted = rasterize(in, settings_for(cam, 200, 150, 1, dir, 0.2, 0.6));
  EXPECT_NEAR(pixel(tilted, 100, 75)[1], 0.5, tol8);
  // Two-sided: with the normals (and winding) pointing away from the viewer it is still lit.
  TriangleMesh back = quad(Vec3(-1, 0, -1), Vec3(0, 0, 2), Vec3(2, 0, 0));  // normal +y
  in.mesh = &back;
  const Image flipped = rasterize(in, settings_for(cam, 200, 150, 1, Vec3(0, 1, 0), 0.2, 0.6));
  EXPECT_NEAR(pixel(flipped, 100, 75)[2], 0.8, tol8);
  // Light colour and the default light (when none is given something is lit beyond ambient).
  RenderSettings s = settings_for(cam, 200, 150, 1, Vec3(0, 1, 0), 0.2, 0.6);
  s.lights[0].color = Color(1, 0.5f, 0);
  const Image colored = rasterize(in, s);
  expect_color_near(pixel(colored, 100, 75), Color(0.8f, 0.5f, 0.2f), tol8);
  s.lights.clear();
  EXPECT_GT(pixel(rasterize(in, s), 100, 75)[0], 0.2 + 0.1);
}

TEST(RenderRaster, SupersamplingBlendsEdgePixels) {
  const Camera cam = front_camera();
  const View view = make_view(cam, 200, 150);
  // A vertical edge through the centre of pixel column 120 (x = 120.5).
  const double depth = 4;
  const double edge_x = (120.5 - 100) / view.focal * depth;
  TriangleMesh mesh = quad(Vec3(edge_x, 0, -1), Vec3(2, 0, 0), Vec3(0, 0, 2));
  RasterInput in;
  in.mesh = &mesh;
  in.base_color = Color(1, 1, 1);
  const Image one = rasterize(in, settings_for(cam, 200, 150, 1));
  const float v1 = pixel(one, 120, 75)[0];
  EXPECT_TRUE(v1 == 0.0f || v1 == 1.0f) << v1;
  EXPECT_EQ(pixel(one, 119, 75)[0], 0.0f);
  EXPECT_EQ(pixel(one, 121, 75)[0], 1.0f);
  const Image four = rasterize(in, settings_for(cam, 200, 150, 4));
  EXPECT_NEAR(pixel(four, 120, 75)[0], 0.5, tol8);
  EXPECT_EQ(pixel(four, 119, 75)[0], 0.0f);
  EXPECT_EQ(pixel(four, 121, 75)[0], 1.0f);
}

TEST(RenderRaster, NearPlaneClippingKeepsTheVisiblePart) {
  // A floor at z = −1 from behind the eye (y = −10) to y = 10, in front of a camera at y = −4.
  TriangleMesh mesh = quad(Vec3(-5, -10, -1), Vec3(10, 0, 0), Vec3(0, 20, 0));
  RasterInput in;
  in.mesh = &mesh;
  in.base_color = Color(1, 1, 1);
  const Camera cam = front_camera();
  RenderStats stats;
  const int w = 200, h = 150;
  const Image im = rasterize(in, settings_for(cam, w, h, 1, Vec3(0, 0, -1)), &stats);
  EXPECT_EQ(stats.triangles_clipped, 2);
  const View view = make_view(cam, w, h);
  long long rendered = 0, expected = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      rendered += pixel(im, x, y)[0] > 0.5f;
      // Where the ray through the pixel centre hits the floor, analytically.
      const Ray r = view.primary_ray(x + 0.5, y + 0.5);
      if (r.direction.z() >= 0) continue;
      const Vec3 hit = r.at((-1 - r.origin.z()) / r.direction.z());
      expected += std::abs(hit.x()) <= 5 && hit.y() <= 10;
    }
  EXPECT_GT(expected, w * h / 3);
  EXPECT_NEAR(double(rendered), double(expected), 0.005 * expected);
  // The whole bottom row is floor.
  for (int x = 0; x < w; ++x) EXPECT_GT(pixel(im, x, h - 1)[0], 0.5f) << x;
  // Entirely behind the eye: nothing drawn.
  TriangleMesh behind = quad(Vec3(-5, -10, -1), Vec3(10, 0, 0), Vec3(0, 5, 0));
  in.mesh = &behind;
  rasterize(in, settings_for(cam, w, h), &stats);
  EXPECT_EQ(stats.triangles_drawn, 0);
  EXPECT_EQ(stats.fragments_shaded, 0);
}

TEST(RenderRaster, MipFootprintAveragesMinifiedChecker) {
  // 32×32 cells in 16×16 pixels: each pixel covers 2×2 cells → the mean of the colors.
  const Texture tex(checker(32, 32));
  const Camera cam = front_camera();
  const View view = make_view(cam, 200, 150);
  const double half = 8 / view.focal * 4;  // a 16-pixel quad
  TriangleMesh mesh = quad(Vec3(-half, 0, -half), Vec3(2 * half, 0, 0), Vec3(0, 0, 2 * half));
  RasterInput in;
  in.mesh = &mesh;
  in.layers.push_back({nullptr, nullptr, &tex});
  const Image im = rasterize(in, settings_for(cam, 200, 150, 1));
  const Color mean = 0.5f * (tex.sample(Vec2(0.5 / 32, 0.5 / 32)) + tex.sample(Vec2(1.5 / 32, 0.5 / 32)));
  for (int y = 69; y < 81; ++y)
    for (int x = 94; x < 106; ++x) expect_color_near(pixel(im, x, y), mean, 0.06);
}

TEST(RenderRaster, WeightedLayersBlendPerFragment) {
  TextureSpec red, blue;
  red.pattern = CheckerPattern{1, 1, Color(1, 0, 0), Color(1, 0, 0)};
  blue.pattern = CheckerPattern{1, 1, Color(0, 0, 1), Color(0, 0, 1)};
  const Texture tr(red), tb(blue);
  TriangleMesh mesh = quad(Vec3(-1, 0, -1), Vec3(2, 0, 0), Vec3(0, 0, 2));
  // Weights 3 at the left, 1 at the right for red; blue the reverse: renormalized to 0.75 / 0.25 …
  const std::vector<float> wr{3, 1, 1, 3}, wb{1, 3, 3, 1};
  RasterInput in;
  in.mesh = &mesh;
  in.layers.push_back({nullptr, &wr, &tr});
  in.layers.push_back({nullptr, &wb, &tb});
  const Camera cam = front_camera();
  const Image im = rasterize(in, settings_for(cam));
  const View view = make_view(cam, 200, 150);
  const Vec3 mid = view.project(Vec3(0, 0, 0));
  expect_color_near(pixel(im, int(mid.x()), int(mid.y())), Color(0.5f, 0, 0.5f), tol8);
  const Vec3 left = view.project(Vec3(-0.9, 0, 0));  // u ≈ 0.05: red ≈ (3·0.95 + 0.05)/4
  const float r = float((3 * 0.95 + 1 * 0.05) / 4);
  expect_color_near(pixel(im, int(left.x()), int(left.y())), Color(r, 0, 1 - r), 0.02);
}

// A triangle samples only the layers with weight at one of its corners (a color-blend surface of
// many primitives has a layer each): layers of zero weight change no byte, and a layer weighted
// at a single corner still blends into that corner's triangle, and into no other.
TEST(RenderRaster, LayersWithoutWeightAtATrianglesCornersChangeNothing) {
  TextureSpec red, green, blue;
  red.pattern = CheckerPattern{1, 1, Color(1, 0, 0), Color(1, 0, 0)};
  green.pattern = CheckerPattern{1, 1, Color(0, 1, 0), Color(0, 1, 0)};
  blue.pattern = CheckerPattern{1, 1, Color(0, 0, 1), Color(0, 0, 1)};
  const Texture tr(red), tg(green), tb(blue);
  const TriangleMesh mesh = quad(Vec3(-1, 0, -1), Vec3(2, 0, 0), Vec3(0, 0, 2));  // triangles {0,1,2}, {0,2,3}
  const std::vector<float> ones{1, 1, 1, 1}, zeros{0, 0, 0, 0}, corner{0, 1, 0, 0};  // vertex 1: (1, -1)
  RasterInput two, many;
  two.mesh = many.mesh = &mesh;
  two.layers = {{nullptr, &ones, &tr}, {nullptr, &corner, &tg}};
  many.layers.push_back({nullptr, &ones, &tr});
  for (int k = 0; k < 38; ++k) many.layers.push_back({nullptr, &zeros, &tb});
  many.layers.push_back({nullptr, &corner, &tg});
  const Camera cam = front_camera();
  const Image a = rasterize(two, settings_for(cam)), b = rasterize(many, settings_for(cam));
  EXPECT_EQ(a.rgb, b.rgb);
  const View view = make_view(cam, 200, 150);
  // (0.6, -0.6) lies in triangle {0,1,2} with barycentric 0.6 on vertex 1: (red + 0.6 green) / 1.6.
  const Vec3 near_corner = view.project(Vec3(0.6, 0, -0.6));
  expect_color_near(pixel(b, int(near_corner.x()), int(near_corner.y())), Color(0.625f, 0.375f, 0), 0.02);
  const Vec3 other = view.project(Vec3(-0.5, 0, 0.5));  // triangle {0,2,3}: no green at its corners
  expect_color_near(pixel(b, int(other.x()), int(other.y())), Color(1, 0, 0), tol8);
}

// A sparse layer (TextureLayer::points: color-blend's layer a primitive) holds only the vertices
// where it weighs; the others weigh 0. It renders and bakes as the dense layer with those zeros
// does, byte for byte; a sparse layer without entries changes nothing.
TEST(RenderRaster, SparseLayersRenderAsTheirDenseSelves) {
  TextureSpec red, green;
  red.pattern = CheckerPattern{4, 2, Color(1, 0, 0), Color(0.5f, 0, 0)};
  green.pattern = CheckerPattern{3, 3, Color(0, 1, 0), Color(0, 0.4f, 0.2f)};
  const Texture tr(red), tg(green);
  // Two quads side by side: vertices 0–3 on the left, 4–7 on the right.
  TriangleMesh mesh = quad(Vec3(-1, 0, -1), Vec3(1, 0, 0), Vec3(0, 0, 2));
  append(mesh, quad(Vec3(0, 0, -1), Vec3(1, 0, 0), Vec3(0, 0, 2)));
  // Dense: green weighs 0.7 at vertex 5 and 0.4 at vertex 6, both on the right; its uvs
  // elsewhere (0, 0).
  std::vector<Vec2> green_uvs(8, Vec2::Zero());
  green_uvs[5] = Vec2(0.9, 0.1);
  green_uvs[6] = Vec2(0.8, 0.7);
  const std::vector<float> green_w{0, 0, 0, 0, 0, 0.7f, 0.4f, 0}, red_w{1, 1, 0.5f, 1, 1, 1, 0.5f, 1};
  const std::vector<int> held{5, 6}, none{};
  const std::vector<Vec2> held_uvs{green_uvs[5], green_uvs[6]}, no_uvs{};
  const std::vector<float> held_w{0.7f, 0.4f}, no_w{};
  RasterInput dense, sparse;
  dense.mesh = sparse.mesh = &mesh;
  dense.layers = {{nullptr, &red_w, &tr}, {&green_uvs, &green_w, &tg}};
  sparse.layers = {{nullptr, &red_w, &tr}, {&no_uvs, &no_w, &tg, true, true, &none},
                   {&held_uvs, &held_w, &tg, true, true, &held}};
  EXPECT_EQ(sparse.layers[2].weight(0), 0.0);
  EXPECT_EQ(sparse.layers[2].weight(6), double(0.4f));
  EXPECT_EQ(sparse.layers[2].uv(mesh.uvs, 7), Vec2::Zero());
  EXPECT_EQ(sparse.layers[2].uv(mesh.uvs, 5), green_uvs[5]);
  const Camera cam = front_camera();
  const Image a = rasterize(dense, settings_for(cam)), b = rasterize(sparse, settings_for(cam));
  EXPECT_EQ(a.rgb, b.rgb);
  AtlasSettings atlas;
  atlas.max_side = 256;
  EXPECT_EQ(bake_atlas(dense, atlas).image.rgb, bake_atlas(sparse, atlas).image.rgb);
  // The check of the input: points must ascend within the mesh, and match the entries.
  const std::vector<int> unsorted{6, 5}, outside{5, 8};
  for (const std::vector<int>* p : {&unsorted, &outside}) {
    RasterInput bad = sparse;
    bad.layers[2].points = p;
    EXPECT_THROW(rasterize(bad, settings_for(cam)), std::invalid_argument);
  }
  RasterInput short_uvs = sparse;
  short_uvs.layers[2].uvs = &no_uvs;
  EXPECT_THROW(rasterize(short_uvs, settings_for(cam)), std::invalid_argument);
}

TEST(RenderOverlay, LinesAreDepthTestedWithBias) {
  TriangleMesh mesh = quad(Vec3(-1, 0, -1), Vec3(2, 0, 0), Vec3(0, 0, 2));
  RasterInput in;
  in.mesh = &mesh;
  in.base_color = Color(0, 0, 1);
  Polyline3 on{{Vec3(-0.5, 0, 0.5), Vec3(0.5, 0, 0.5)}, Color(1, 0, 0), 3, true};         // on the surface
  Polyline3 hidden{{Vec3(-0.5, 0.5, -0.5), Vec3(0.5, 0.5, -0.5)}, Color(0, 1, 0), 3, true};  // behind it
  in.overlays = {on, hidden};
  const Camera cam = front_camera();
  const RenderSettings s = settings_for(cam, 200, 150, 4);
  auto count = [](const Image& im, int channel) {
    long long n = 0;
    for (int y = 0; y < im.height; ++y)
      for (int x = 0; x < im.width; ++x) n += pixel(im, x, y)[channel] > 0.5f;
    return n;
  };
  RenderStats stats;
  Image im = rasterize(in, s, &stats);
  const View view = make_view(cam, 200, 150);
  const double length = view.project(Vec3(0.5, 0, 0.5)).x() - view.project(Vec3(-0.5, 0, 0.5)).x();
  double red = 0;  // covered area: the channel is the coverage fraction (the surface has no red)
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) red += pixel(im, x, y)[0];
  EXPECT_NEAR(red, 3 * length + pi * 1.5 * 1.5, 0.05 * 3 * length);
  EXPECT_EQ(count(im, 1), 0);
  EXPECT_GT(stats.line_fragments, 0);
  in.overlays[1].depth_test = false;
  im = rasterize(in, s);
  EXPECT_GT(count(im, 1), 2 * length);
}

TEST(RenderDeterminism, SameBytesAnyRunAnyThreadCount) {
  const Texture tex(checker(16, 8));
  const TriangleMesh sphere = uv_sphere(96, 48, 1);
  RasterInput in = textured(sphere, tex);
  Polyline3 line;
  for (int k = 0; k <= 50; ++k) line.points.push_back(Vec3(1.0 + 0.02 * k, -0.01 * k, 0.3));
  in.overlays.push_back(line);
  RenderSettings s = settings_for(front_camera(3), 300, 220, 4);
  s.image.specular = 0.3;
  const Image a = rasterize(in, s), b = rasterize(in, s);
  EXPECT_EQ(a.rgb, b.rgb);
  Image one, two;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = rasterize(in, s);
  }
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
    two = rasterize(in, s);
  }
  EXPECT_EQ(one.rgb, a.rgb);
  EXPECT_EQ(two.rgb, a.rgb);
  if (const char* out = std::getenv("BLOBTEX_RENDER_PNG")) write_png(a, out);
}

// Each thread keeps its tile buffers from render to render (their depths and ids cleared as
// they are filtered, and given back after a render with far more samples); nothing of one
// render may show in the next.
TEST(RenderDeterminism, KeptTilesLeaveNoTrace) {
  const Texture tex(checker(16, 8));
  const TriangleMesh sphere = uv_sphere(96, 48, 1);
  const RasterInput in = textured(sphere, tex);
  const RenderSettings s = settings_for(front_camera(3), 300, 220, 4);
  const Image first = rasterize(in, s);
  // Nearer (the sphere fills every tile, so every sample of every kept tile is written), other
  // sizes, other sample grids; then 16² samples a pixel, whose tiles the next render gives back.
  const TriangleMesh big = uv_sphere(24, 12, 3);
  RasterInput near_in;
  near_in.mesh = &big;
  for (auto [w, h, n] : {std::array{300, 220, 9}, std::array{131, 77, 1}, std::array{40, 30, 256}}) {
    const Image other = rasterize(near_in, settings_for(front_camera(3.5), w, h, n));
    ASSERT_EQ(other.rgb.size(), size_t(w) * h * 3);
  }
  EXPECT_EQ(rasterize(in, s).rgb, first.rgb);
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    EXPECT_EQ(rasterize(in, s).rgb, first.rgb);
  }
}

TEST(RenderRaster, SphereSeamTrianglesAreNotSmeared) {
  // The triangles next to the seam (u 63/64 → 0) must show one checker cell, not the whole
  // texture squeezed (and mip-blurred) into them.
  const Texture tex(checker(2, 1));
  const TriangleMesh sphere = uv_sphere(64, 32, 1);
  RasterInput in;
  in.mesh = &sphere;
  in.layers.push_back({nullptr, nullptr, &tex});
  Camera cam;
  cam.eye = Vec3(-4, 0, 0);  // looking at the seam (u = 0 is the −x meridian), which is column 100
  cam.target = Vec3::Zero();
  const RenderSettings s = settings_for(cam, 200, 200, 1, Vec3(1, 0, 0), 0.2, 0.8);
  const Color ca = tex.sample(Vec2(0.25, 0.5)), cb = tex.sample(Vec2(0.75, 0.5));
  auto cell = [&](const Color& c) {  // 0 or 1 for a shaded copy of one checker color, −1 for a mix
    if ((c - c.norm() / ca.norm() * ca).norm() < 0.05) return 0;
    if ((c - c.norm() / cb.norm() * cb).norm() < 0.05) return 1;
    return -1;
  };
  // Columns 91…99 are the triangles left of the seam (u 63/64 → 0); bilinear blurs ±2 px.
  const Image im = rasterize(in, s);
  for (int y = 60; y < 140; ++y) {
    const int left = cell(pixel(im, 85, y)), right = cell(pixel(im, 115, y));
    ASSERT_GE(left, 0);
    EXPECT_EQ(right, 1 - left);
    for (int x = 92; x <= 96; ++x) EXPECT_EQ(cell(pixel(im, x, y)), left) << x << "," << y;
    for (int x = 104; x <= 108; ++x) EXPECT_EQ(cell(pixel(im, x, y)), right) << x << "," << y;
  }
  // Without the unwrap those triangles run through the whole texture.
  in.layers[0].periodic_u = false;
  const Image smeared = rasterize(in, s);
  int wrong = 0;
  for (int x = 92; x <= 96; ++x) wrong += cell(pixel(smeared, x, 100)) != cell(pixel(smeared, 85, 100));
  EXPECT_GE(wrong, 2);
}

TEST(RenderProgress, ReportsAndCancels) {
  const TriangleMesh sphere = uv_sphere(32, 16, 1);
  RasterInput in;
  in.mesh = &sphere;
  RenderSettings s = settings_for(front_camera(3), 300, 200);
  std::atomic<double> last{0};
  std::atomic<int> calls{0};
  s.progress.report = [&](double f) {
    ++calls;
    double prev = last.load();
    while (f > prev && !last.compare_exchange_weak(prev, f)) {}
  };
  rasterize(in, s);
  EXPECT_EQ(calls.load(), 5 * 4);  // one per 64×64 tile
  EXPECT_DOUBLE_EQ(last.load(), 1.0);
  std::atomic<bool> cancel{true};
  s.progress.cancel = &cancel;
  EXPECT_THROW(rasterize(in, s), Cancelled);
  // Raised while rendering (after the first tile): the remaining tiles stop and it throws.
  cancel = false;
  s.progress.report = [&](double) { cancel = true; };
  EXPECT_THROW(rasterize(in, s), Cancelled);
}

TEST(RenderRaster, EmptyMeshGivesBackgroundAndBadInputThrows) {
  TriangleMesh empty;
  RasterInput in;
  in.mesh = &empty;
  RenderSettings s = settings_for(front_camera(), 10, 8);
  s.image.background = Color(0.2f, 0.4f, 0.6f);
  const Image im = rasterize(in, s);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 10; ++x) expect_color_near(pixel(im, x, y), s.image.background, 0.5 / 255);
  TriangleMesh mesh = quad(Vec3(-1, 0, -1), Vec3(2, 0, 0), Vec3(0, 0, 2));
  in.mesh = &mesh;
  const std::vector<float> short_weights{1, 1};
  const Texture tex(checker(2, 2));
  in.layers.push_back({nullptr, &short_weights, &tex});
  EXPECT_THROW(rasterize(in, s), std::invalid_argument);
  in.mesh = nullptr;
  EXPECT_THROW(rasterize(in, s), std::invalid_argument);
}

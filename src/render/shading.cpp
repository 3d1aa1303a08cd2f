// Surface shading and the per-triangle (u,v) seam / pole fix-up.
// GCC 12.2 warns of its own _mm512_undefined_pd in Eigen's 8-wide pow (PR 105593, as in
// lanes.cpp); the warning belongs to Eigen's functions, so the pragma comes before its headers.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include "blobtex/render.hpp"

#include <algorithm>
#include <cmath>

namespace blobtex {

std::vector<ShadingLight> shading_lights(std::span<const Light> lights) {
  std::vector<ShadingLight> out(lights.size());
  for (size_t l = 0; l < lights.size(); ++l) {
    const Light& light = lights[l];
    const double len = light.direction.norm();
    if (!(len > 0)) continue;
    out[l] = {true, -light.direction / len, light.intensity, light.color.cast<double>()};
  }
  return out;
}

Color shade(const Color& albedo, const Vec3& normal, const Vec3& to_eye, std::span<const ShadingLight> lights,
            const ImageSettings& image, std::span<const float> visibility) {
  Vec3 diffuse = Vec3::Constant(image.ambient);
  Vec3 highlight = Vec3::Zero();
  for (size_t l = 0; l < lights.size(); ++l) {
    const ShadingLight& light = lights[l];
    if (!light.lit) continue;
    const double cos_in = normal.dot(light.to_light);
    if (cos_in <= 0) continue;
    const double vis = l < visibility.size() ? visibility[l] : 1.0;
    const Vec3 radiance = light.intensity * vis * light.color;
    diffuse += cos_in * radiance;
    if (image.specular > 0) {
      const Vec3 half = (light.to_light + to_eye).normalized();
      const double cos_h = std::max(0.0, normal.dot(half));
      highlight += image.specular * std::pow(cos_h, image.shininess) * radiance;
    }
  }
  const Vec3 c = albedo.cast<double>().cwiseProduct(diffuse) + highlight;
  return c.cwiseMax(0.0).cwiseMin(1.0).cast<float>();
}

Color shade(const Color& albedo, const Vec3& normal, const Vec3& to_eye, std::span<const Light> lights,
            const ImageSettings& image, std::span<const float> visibility) {
  return shade(albedo, normal, to_eye, shading_lights(lights), image, visibility);
}

void shade_samples(std::span<const ShadingSample> samples, std::span<const ShadingLight> lights,
                   const ImageSettings& image, std::span<Color> out) {
  const Eigen::Index n = Eigen::Index(samples.size());
  thread_local Eigen::ArrayXd cos_h, power;
  thread_local Eigen::Array3Xd diffuse, highlight;
  diffuse.setConstant(3, n, image.ambient);
  highlight.setZero(3, n);
  cos_h.resize(n);
  const bool specular = image.specular > 0;
  for (const ShadingLight& light : lights) {
    if (!light.lit) continue;
    const Vec3 radiance = light.intensity * 1.0 * light.color;  // as shade(): visibility 1
    for (Eigen::Index k = 0; k < n; ++k) {
      const ShadingSample& s = samples[size_t(k)];
      const double cos_in = s.normal.dot(light.to_light);
      if (cos_in <= 0) {
        cos_h[k] = -1;  // unlit: no term
        continue;
      }
      diffuse.col(k) += (cos_in * radiance).array();
      if (specular) cos_h[k] = std::max(0.0, s.normal.dot((light.to_light + s.to_eye).normalized()));
    }
    if (!specular) continue;
    // exp(s · log c): Eigen's own pow is an exact double-double one, as dear as std::pow. Within
    // ~|s log c| ulps of it, far below an 8-bit channel's step; log 0 = −inf gives 0, as pow(0, s > 0).
    if (image.shininess == 0) power.setOnes(n);  // pow(c, 0) = 1, even for c = 0
    else power = (image.shininess * cos_h.max(0.0).log()).exp();
    for (Eigen::Index k = 0; k < n; ++k)
      if (cos_h[k] >= 0) highlight.col(k) += (image.specular * power[k] * radiance).array();
  }
  for (Eigen::Index k = 0; k < n; ++k) {
    const Vec3 c = samples[size_t(k)].albedo.cast<double>().cwiseProduct(diffuse.col(k).matrix()) + highlight.col(k).matrix();
    out[size_t(k)] = c.cwiseMax(0.0).cwiseMin(1.0).cast<float>();
  }
}

namespace {

// Coordinate `c` of the uvs `at[0 … n)` as a circle of period 1: when they span more than half
// a turn, cut the circle at the widest gap between them and add a turn below it, so that the
// triangle spans the seam the short way.
void unwrap_coordinate(std::array<Vec2, 3>& uv, int c, int* at, int n) {
  for (int i = 1; i < n; ++i)  // insertion sort (at most three)
    for (int j = i; j > 0 && uv[at[j]][c] < uv[at[j - 1]][c]; --j) std::swap(at[j], at[j - 1]);
  if (n < 2) return;
  const double lo = uv[at[0]][c], hi = uv[at[n - 1]][c];
  if (!(hi - lo > 0.5)) return;
  int cut = 0;
  for (int i = 1; i + 1 < n; ++i)
    if (uv[at[i + 1]][c] - uv[at[i]][c] > uv[at[cut + 1]][c] - uv[at[cut]][c]) cut = i;
  const double widest = uv[at[cut + 1]][c] - uv[at[cut]][c];
  if (widest > lo + 1 - hi)
    for (int i = 0; i <= cut; ++i) uv[at[i]][c] += 1;
}

}  // namespace

void unwrap_triangle_uv(std::array<Vec2, 3>& uv, bool poles, bool periodic_v) {
  constexpr double pole_eps = 1e-6;
  int regular[3], pole[3];
  int n_regular = 0, n_pole = 0;
  for (int k = 0; k < 3; ++k) {
    const double v = uv[k].y();
    const bool at_pole = poles && !periodic_v && (v < pole_eps || v > 1 - pole_eps);
    (at_pole ? pole[n_pole++] : regular[n_regular++]) = k;
  }
  unwrap_coordinate(uv, 0, regular, n_regular);
  if (periodic_v) {
    int all[3] = {0, 1, 2};
    unwrap_coordinate(uv, 1, all, 3);
  }
  // Poles: u is meaningless there; take the mean of the others so the cell is not smeared.
  if (n_pole == 0 || n_regular == 0) return;
  double mean = 0;
  for (int i = 0; i < n_regular; ++i) mean += uv[regular[i]].x();
  mean /= n_regular;
  for (int i = 0; i < n_pole; ++i) uv[pole[i]].x() = mean;
}

}  // namespace blobtex

#pragma GCC diagnostic pop

// The pinhole camera: projection, primary rays, automatic framing and the default light.
#include "blobtex/render.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace blobtex {

namespace {

struct Basis {
  Vec3 right, up, forward;
};

// Right-handed basis with `up` orthogonalized; a degenerate up falls back to another axis.
Basis camera_basis(const Vec3& eye, const Vec3& target, const Vec3& up) {
  Vec3 forward = target - eye;
  if (!(forward.norm() > 0)) forward = Vec3::UnitY();
  forward.normalize();
  Vec3 right = forward.cross(up);
  if (!(right.norm() > 1e-9 * std::max(1.0, up.norm()))) {
    const Vec3 other = std::abs(forward.z()) < 0.9 ? Vec3::UnitZ() : Vec3::UnitY();
    right = forward.cross(other);
  }
  right.normalize();
  return {right, right.cross(forward), forward};
}

}  // namespace

Vec3 View::to_camera(const Vec3& world) const {
  const Vec3 d = world - eye;
  return {d.dot(right), d.dot(up), d.dot(forward)};
}

Vec3 View::camera_to_pixel(const Vec3& c) const {
  return {0.5 * width + focal * c.x() / c.z(), 0.5 * height - focal * c.y() / c.z(), c.z()};
}

Ray View::primary_ray(double x, double y) const { return {eye, ray_direction(plane_x(x), plane_y(y))}; }

Vec3 View::ray_direction(double a, double b) const {
  const Vec3 d = forward + right * a - up * b;
  return d.normalized();
}

View make_view(const Camera& camera, int width, int height, double z_near) {
  View view;
  view.width = width;
  view.height = height;
  view.eye = camera.eye;
  const Basis b = camera_basis(camera.eye, camera.target, camera.up);
  view.right = b.right;
  view.up = b.up;
  view.forward = b.forward;
  const double fov = std::clamp(camera.fov, 1e-6, 179.9) * std::numbers::pi / 180;
  view.focal = 0.5 * height / std::tan(0.5 * fov);
  view.z_near = z_near > 0 ? z_near : std::max(1e-3 * (camera.target - camera.eye).norm(), 1e-9);
  return view;
}

namespace {

// How much of the view (1 = the edge of the smaller side's half-angle) the box corners reach.
double framing_extent(const Aabb& box, const Camera& cam, double aspect) {
  const Basis b = camera_basis(cam.eye, cam.target, cam.up);
  const double tan_v = std::tan(0.5 * cam.fov * std::numbers::pi / 180);
  const double tan_h = tan_v * aspect;
  double extent = 0;
  for (int i = 0; i < 8; ++i) {
    const Vec3 c{(i & 1) ? box.max.x() : box.min.x(), (i & 2) ? box.max.y() : box.min.y(),
                 (i & 4) ? box.max.z() : box.min.z()};
    const Vec3 d = c - cam.eye;
    const double z = d.dot(b.forward);
    if (z <= 0) return std::numeric_limits<double>::infinity();
    extent = std::max({extent, std::abs(d.dot(b.right)) / z / tan_h, std::abs(d.dot(b.up)) / z / tan_v});
  }
  return extent;
}

}  // namespace

Camera frame_bounds(const Aabb& box, double aspect, double fov) {
  Camera cam;
  cam.fov = fov;
  cam.up = Vec3::UnitZ();
  if (box.empty()) return cam;
  cam.target = box.center();
  const Vec3 dir = Vec3(0, -1, 0.35).normalized();
  const double r = 0.5 * box.diagonal();
  if (!(r > 0)) {
    cam.eye = cam.target + dir;
    return cam;
  }
  if (!(aspect > 0)) aspect = 1;
  // Extent falls monotonically with distance: bisect for 0.8.
  double lo = 0, hi = 2 * r;  // at the centre some corners are behind the eye
  auto extent_at = [&](double d) {
    cam.eye = cam.target + d * dir;
    return framing_extent(box, cam, aspect);
  };
  while (extent_at(hi) > 0.8 && hi < 1e12 * r) hi *= 2;
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (lo + hi);
    (extent_at(mid) > 0.8 ? lo : hi) = mid;
  }
  cam.eye = cam.target + hi * dir;
  return cam;
}

Light default_light(const Camera& camera) {
  const Basis b = camera_basis(camera.eye, camera.target, camera.up);
  Light light;
  // Travels away from a source behind the camera, above it and to its left.
  light.direction = (b.forward + 0.5 * b.right - 0.8 * b.up).normalized();
  light.intensity = 0.9;
  light.color = Color(1, 1, 1);
  return light;
}

RenderSettings render_settings(const Scene& scene, const Aabb& bounds) {
  RenderSettings s;
  s.image = scene.image;
  const double aspect = scene.image.height > 0 ? double(scene.image.width) / scene.image.height : 1.0;
  s.camera = scene.camera ? *scene.camera : frame_bounds(bounds, aspect);
  s.lights = scene.lights;
  return s;
}

}  // namespace blobtex

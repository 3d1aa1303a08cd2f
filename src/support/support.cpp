// Support surfaces T: canonical frames, implicit tests and (u,v) parametrizations (DESIGN §2).
#include "blobtex/support.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace blobtex {

namespace {

constexpr double inv_two_pi = 0.5 / std::numbers::pi;
constexpr double inv_pi = 1.0 / std::numbers::pi;

// Largest singular value of the placement's linear part: √ of the largest eigenvalue of AᵀA.
double largest_singular_value(const Mat3& a) {
  Eigen::SelfAdjointEigenSolver<Mat3> eig;
  eig.computeDirect(a.transpose() * a, Eigen::EigenvaluesOnly);
  return std::sqrt(std::max(0.0, eig.eigenvalues().maxCoeff()));
}

// Columns x, y, z of a plane's frame: z = normal, x = u_axis projected into the plane.
Mat3 plane_frame(const PlaneShape& plane) {
  Mat3 r = frame_for_axis(plane.normal);
  if (!plane.u_axis) return r;
  const Vec3 z = r.col(2);
  Vec3 x = *plane.u_axis - plane.u_axis->dot(z) * z;
  const double n = x.norm();
  // A u_axis along the normal has no in-plane direction: keep the frame's own x.
  if (!(n > 1e-12 * plane.u_axis->norm())) return r;
  x /= n;
  r.col(0) = x;
  r.col(1) = z.cross(x);
  return r;
}

}  // namespace

Mat3 frame_for_axis(const Vec3& axis) {
  const double len = axis.norm();
  if (!(len > 0) || !std::isfinite(len)) return Mat3::Identity();
  const Vec3 a = axis / len;
  const double s2 = a.x() * a.x() + a.y() * a.y();  // sin² of the angle from +z
  if (a.z() < 0 && s2 < 1e-24) return Vec3(1, -1, -1).asDiagonal();
  if (s2 == 0) return Mat3::Identity();
  // Rodrigues with v = z × a: R = I + [v]× + [v]×² /(1 + c). 1/(1 + c) is written as
  // (1 − c)/s² so it stays accurate close to −z, and R·z is exactly a.
  const double k = (1 - a.z()) / s2;
  Mat3 vx;
  vx << 0, 0, a.x(),
        0, 0, a.y(),
        -a.x(), -a.y(), 0;
  return Mat3::Identity() + vx + k * (vx * vx);
}

SupportSurface::SupportSurface(const SupportShape& shape, const Affine& placement) : shape_(shape) {
  Vec3 origin = Vec3::Zero();
  Mat3 frame = Mat3::Identity();
  double extent = 1;
  if (const auto* s = std::get_if<SphereShape>(&shape)) {
    kind_ = Kind::sphere;
    origin = s->center;
    radius_ = s->radius;
    extent = s->radius;
  } else if (const auto* c = std::get_if<CylinderShape>(&shape)) {
    kind_ = Kind::cylinder;
    origin = c->center;
    frame = frame_for_axis(c->axis);
    radius_ = c->radius;
    inv_height_ = 1 / c->height;
    extent = c->radius;
  } else {
    const auto& p = std::get<PlaneShape>(shape);
    kind_ = Kind::plane;
    origin = p.point;
    frame = plane_frame(p);
    inv_extent_ = p.extent.cwiseInverse();
    behind_ = p.extent.maxCoeff();
    extent = behind_;
  }
  Affine local = Affine::Identity();
  local.linear() = frame;
  local.translation() = origin;
  to_world_ = placement * local;
  to_local_ = to_world_.inverse(Eigen::Affine);
  scale_ = largest_singular_value(placement.linear());
  size_ = extent * scale_;
}

double SupportSurface::implicit(const Vec3& x) const {
  // Spelled out: Affine * Vec3 is an out-of-line Eigen loop, and this is a tracer's hot call.
  const auto& m = to_local_.matrix();
  const Vec3 p(m(0, 0) * x.x() + m(0, 1) * x.y() + m(0, 2) * x.z() + m(0, 3),
               m(1, 0) * x.x() + m(1, 1) * x.y() + m(1, 2) * x.z() + m(1, 3),
               m(2, 0) * x.x() + m(2, 1) * x.y() + m(2, 2) * x.z() + m(2, 3));
  switch (kind_) {
    case Kind::sphere: return p.norm() - radius_;
    case Kind::cylinder: return std::sqrt(p.x() * p.x() + p.y() * p.y()) - radius_;
    case Kind::plane: break;
  }
  return p.z();
}

Vec3 SupportSurface::closest_point(const Vec3& x) const {
  Vec3 p = to_local_ * x;
  switch (kind_) {
    case Kind::sphere: {
      const double n = p.norm();
      p = n > 0 ? Vec3(p * (radius_ / n)) : Vec3(0, 0, radius_);
      break;
    }
    case Kind::cylinder: {
      const double rho = std::sqrt(p.x() * p.x() + p.y() * p.y());
      if (rho > 0) {
        p.x() *= radius_ / rho;
        p.y() *= radius_ / rho;
      } else {
        p.x() = radius_;
        p.y() = 0;
      }
      break;
    }
    case Kind::plane: p.z() = 0; break;
  }
  return to_world_ * p;
}

// An affine map keeps a line's parameter, so the crossing is solved in the canonical frame:
// a quadratic for the sphere and the (infinite) cylinder, a linear equation for the plane.
double SupportSurface::line_crossing(const Vec3& x, const Vec3& d) const {
  constexpr double none = std::numeric_limits<double>::infinity();
  Vec3 p = to_local_ * x, q = to_local_.linear() * d;
  if (kind_ == Kind::plane) {
    const double t = -p.z() / q.z();
    return t > 0 ? t : none;
  }
  if (kind_ == Kind::cylinder) p.z() = 0, q.z() = 0;
  const double a = q.squaredNorm(), b = p.dot(q), c = p.squaredNorm() - radius_ * radius_;
  const double disc = b * b - a * c;
  if (!(a > 0) || disc < 0) return none;
  const double root = std::sqrt(disc);
  if (c < 0) return (-b + root) / a;  // inside: the far root, where the line leaves
  const double t = (-b - root) / a;   // outside (or on T): the near root, when ahead
  return t > 0 ? t : none;
}

Vec3 SupportSurface::center_point(const Vec3& x) const {
  switch (kind_) {
    case Kind::sphere: return to_world_.translation();
    case Kind::cylinder: return to_world_ * Vec3(0, 0, (to_local_ * x).z());
    case Kind::plane: break;
  }
  const Vec3 p = to_local_ * x;
  return to_world_ * Vec3(p.x(), p.y(), std::min(p.z(), 0.0) - behind_);
}

Vec2 SupportSurface::uv(const Vec3& x) const {
  const Vec3 p = to_local_ * x;
  switch (kind_) {
    case Kind::sphere: {
      const double n = p.norm();
      const double cz = n > 0 ? std::clamp(p.z() / n, -1.0, 1.0) : 1.0;
      return {std::atan2(p.y(), p.x()) * inv_two_pi + 0.5, std::acos(cz) * inv_pi};
    }
    case Kind::cylinder:
      return {std::atan2(p.y(), p.x()) * inv_two_pi + 0.5, p.z() * inv_height_ + 0.5};
    case Kind::plane: break;
  }
  return {p.x() * inv_extent_.x(), p.y() * inv_extent_.y()};
}

}  // namespace blobtex

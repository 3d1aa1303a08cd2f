// Support surfaces T: canonical frames, implicit tests and (u,v) parametrizations (DESIGN §2).
#include "blobtex/support.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <tuple>
#include <utility>
#include <vector>

namespace blobtex {

namespace {

constexpr double inv_two_pi = 0.5 / std::numbers::pi;
constexpr double inv_pi = 1.0 / std::numbers::pi;

// The smallest and largest singular values of the placement's linear part: √ of the extreme
// eigenvalues of AᵀA.
std::pair<double, double> singular_value_range(const Mat3& a) {
  Eigen::SelfAdjointEigenSolver<Mat3> eig;
  eig.computeDirect(a.transpose() * a, Eigen::EigenvaluesOnly);
  return {std::sqrt(std::max(0.0, eig.eigenvalues().minCoeff())), std::sqrt(std::max(0.0, eig.eigenvalues().maxCoeff()))};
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

// The torus's signed distance in its frame: the distance to its core circle, less the tube's radius.
// (std::sqrt, not std::hypot: this is a tracer's hot call, and hypot's care for overflow is slow.)
double torus_distance(const Vec3& p, double major, double minor) {
  const double off = std::sqrt(p.x() * p.x() + p.y() * p.y()) - major;
  return std::sqrt(off * off + p.z() * p.z()) - minor;
}

// p(t) = c[0] + c[1] t + … + c[n] tⁿ.
template <std::size_t N>
double polynomial(const std::array<double, N>& c, double t) {
  double v = 0;
  for (std::size_t k = N; k-- > 0;) v = v * t + c[k];
  return v;
}

// The roots in (lo, hi) of a polynomial with sign changes there, ascending: between its
// derivative's roots it is monotone, so each such interval holds at most one, found by bisection.
template <std::size_t N>
std::vector<double> sign_changes(const std::array<double, N>& c, double lo, double hi) {
  std::vector<double> ends{lo};
  if constexpr (N > 2) {
    std::array<double, N - 1> d{};
    for (std::size_t k = 1; k < N; ++k) d[k - 1] = double(k) * c[k];
    for (double t : sign_changes(d, lo, hi)) ends.push_back(t);
  }
  ends.push_back(hi);
  std::vector<double> roots;
  for (std::size_t i = 0; i + 1 < ends.size(); ++i) {
    double a = ends[i], b = ends[i + 1];
    const bool below = polynomial(c, a) < 0;
    if (below == (polynomial(c, b) < 0)) continue;
    for (int k = 0; k < 200 && a < b; ++k) {
      const double mid = 0.5 * (a + b);
      if (mid <= a || mid >= b) break;
      ((polynomial(c, mid) < 0) == below ? a : b) = mid;
    }
    roots.push_back(b);
  }
  return roots;
}

// The least t > 0 at which p + t·q crosses the torus, in its frame. Its implicit form
// f = (|P|² + R² − r²)² − 4R²ρ² is a quartic in t with g_T's sign (its other factor,
// (ρ + R)² + z² − r², is positive when r < R). Between f's critical points (the roots of its
// cubic derivative) f is monotone: the first such interval whose ends g_T sees on two sides holds
// the crossing, bisected on g_T itself (exact; the quartic's coefficients cancel). A line that
// only touches T (a double root) changes no sign and is passed by. Only t within the ball that
// holds the torus is searched.
double torus_crossing(const Vec3& p, const Vec3& q, double major, double minor) {
  constexpr double none = std::numeric_limits<double>::infinity();
  const double a = q.squaredNorm(), reach = major + minor;
  if (!(a > 0) || !p.allFinite() || !q.allFinite()) return none;
  const double b = p.dot(q), c = p.squaredNorm();
  const double disc = b * b - a * (c - reach * reach);
  if (disc < 0) return none;
  const double end = (-b + std::sqrt(disc)) / a;  // where the line leaves the ball
  if (!(end > 0)) return none;
  const double a2 = q.x() * q.x() + q.y() * q.y(), b2 = p.x() * q.x() + p.y() * q.y(),
               c2 = p.x() * p.x() + p.y() * p.y();
  const double k = c + major * major - minor * minor, m = 4 * major * major;
  // (a t² + 2b t + k)² − m (a2 t² + 2 b2 t + c2)
  const std::array<double, 5> f{k * k - m * c2, 4 * b * k - 2 * m * b2, 4 * b * b + 2 * a * k - m * a2, 4 * a * b,
                                a * a};
  const std::array<double, 4> df{f[1], 2 * f[2], 3 * f[3], 4 * f[4]};
  std::vector<double> ends{0.0};
  for (double t : sign_changes(df, 0.0, end)) ends.push_back(t);
  ends.push_back(end);
  const auto g = [&](double t) { return torus_distance(p + t * q, major, minor); };
  const bool inside = g(0) < 0;
  for (std::size_t i = 0; i + 1 < ends.size(); ++i) {
    double lo = ends[i], hi = ends[i + 1];
    if ((g(hi) < 0) == inside) continue;
    if ((g(lo) < 0) != inside) return lo > 0 ? lo : none;  // crossed at an end already
    for (int it = 0; it < 200; ++it) {
      const double mid = 0.5 * (lo + hi);
      if (mid <= lo || mid >= hi) break;
      ((g(mid) < 0) == inside ? lo : hi) = mid;
    }
    return hi;
  }
  return none;
}

// The capsule's signed distance in its frame: the distance to its segment (z in [−h, h] on the
// axis), less the radius.
double capsule_distance(const Vec3& p, double half, double radius) {
  const double dz = p.z() - std::clamp(p.z(), -half, half);
  return std::sqrt(p.x() * p.x() + p.y() * p.y() + dz * dz) - radius;
}

// Where the line p + t·q is within a quadratic's interval a t² + 2b t + c ≤ 0 (a > 0), if anywhere.
struct Interval {
  double lo = std::numeric_limits<double>::infinity(), hi = -std::numeric_limits<double>::infinity();
  bool empty() const { return !(lo <= hi); }
};
Interval quadratic_interval(double a, double b, double c) {
  const double disc = b * b - a * c;
  if (!(a > 0) || disc < 0) return {};
  const double root = std::sqrt(disc);
  return {(-b - root) / a, (-b + root) / a};
}

// The least t > 0 at which p + t·q crosses the capsule, in its frame. A capsule is convex, so the
// line is inside it over one interval: the union of its intervals in the two end balls and in
// the side (the infinite cylinder within the slab |z| ≤ h). From inside, the crossing is where
// it leaves; from outside, where it enters, if ahead.
double capsule_crossing(const Vec3& p, const Vec3& q, double half, double radius) {
  constexpr double none = std::numeric_limits<double>::infinity();
  const double a = q.squaredNorm();
  if (!(a > 0) || !p.allFinite() || !q.allFinite()) return none;
  Interval in;
  const auto join = [&](const Interval& i) {
    if (!i.empty()) in.lo = std::min(in.lo, i.lo), in.hi = std::max(in.hi, i.hi);
  };
  for (const double end : {-half, half}) {
    const Vec3 d = p - Vec3(0, 0, end);
    join(quadratic_interval(a, d.dot(q), d.squaredNorm() - radius * radius));
  }
  Interval side = quadratic_interval(q.x() * q.x() + q.y() * q.y(), p.x() * q.x() + p.y() * q.y(),
                                     p.x() * p.x() + p.y() * p.y() - radius * radius);
  if (q.z() != 0) {
    const double t0 = (-half - p.z()) / q.z(), t1 = (half - p.z()) / q.z();
    side.lo = std::max(side.lo, std::min(t0, t1));
    side.hi = std::min(side.hi, std::max(t0, t1));
  } else if (std::abs(p.z()) > half) {
    side = {};  // level with neither cap nor side
  }
  join(side);  // a line along the axis has no side interval: the balls' hold it
  if (in.empty()) return none;
  if (capsule_distance(p, half, radius) < 0) return in.hi > 0 ? in.hi : none;
  return in.lo > 0 ? in.lo : none;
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
  } else if (const auto* t = std::get_if<TorusShape>(&shape)) {
    kind_ = Kind::torus;
    origin = t->center;
    frame = frame_for_axis(t->axis);
    radius_ = t->minor;
    major_ = t->major;
    extent = t->major + t->minor;
  } else if (const auto* k = std::get_if<CapsuleShape>(&shape)) {
    kind_ = Kind::capsule;
    origin = 0.5 * (k->a + k->b);
    frame = frame_for_axis(k->b - k->a);
    radius_ = k->radius;
    major_ = 0.5 * (k->b - k->a).norm();
    extent = major_ + k->radius;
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
  std::tie(smallest_scale_, scale_) = singular_value_range(placement.linear());
  size_ = extent * scale_;
}

namespace {

// x in T's frame. Spelled out: Affine * Vec3 is an out-of-line Eigen loop, and this is a
// tracer's hot call.
[[gnu::always_inline]] inline Vec3 local_point(const Mat4& m, double x, double y, double z) {
  return {m(0, 0) * x + m(0, 1) * y + m(0, 2) * z + m(0, 3), m(1, 0) * x + m(1, 1) * y + m(1, 2) * z + m(1, 3),
          m(2, 0) * x + m(2, 1) * y + m(2, 2) * z + m(2, 3)};
}

}  // namespace

// g_T at p in T's frame, for a shape of kind K (one inline body for the one-point and the
// many-point forms, so that both round alike).
template <SupportSurface::Kind K>
[[gnu::always_inline]] inline double SupportSurface::local_implicit(const Vec3& p) const {
  if constexpr (K == Kind::sphere) return p.norm() - radius_;
  if constexpr (K == Kind::cylinder) return std::sqrt(p.x() * p.x() + p.y() * p.y()) - radius_;
  if constexpr (K == Kind::torus) return torus_distance(p, major_, radius_);
  if constexpr (K == Kind::capsule) return capsule_distance(p, major_, radius_);
  return p.z();
}

double SupportSurface::implicit(const Vec3& x) const {
  const Vec3 p = local_point(to_local_.matrix(), x.x(), x.y(), x.z());
  switch (kind_) {
    case Kind::sphere: return local_implicit<Kind::sphere>(p);
    case Kind::cylinder: return local_implicit<Kind::cylinder>(p);
    case Kind::torus: return local_implicit<Kind::torus>(p);
    case Kind::capsule: return local_implicit<Kind::capsule>(p);
    case Kind::plane: break;
  }
  return local_implicit<Kind::plane>(p);
}

template <SupportSurface::Kind K>
void SupportSurface::implicit_at(const PointArrays& q, double* out) const {
  const Mat4& m = to_local_.matrix();
  for (std::size_t k = 0; k < q.n; ++k) out[k] = local_implicit<K>(local_point(m, q.x[k], q.y[k], q.z[k]));
}

void SupportSurface::implicit(const PointArrays& points, double* out) const {
  switch (kind_) {
    case Kind::sphere: return implicit_at<Kind::sphere>(points, out);
    case Kind::cylinder: return implicit_at<Kind::cylinder>(points, out);
    case Kind::torus: return implicit_at<Kind::torus>(points, out);
    case Kind::capsule: return implicit_at<Kind::capsule>(points, out);
    case Kind::plane: break;
  }
  implicit_at<Kind::plane>(points, out);
}

Vec3 SupportSurface::torus_core(const Vec3& p) const {
  const double rho = std::sqrt(p.x() * p.x() + p.y() * p.y());  // per stage in the electric model
  return rho > 0 ? Vec3(p.x() * (major_ / rho), p.y() * (major_ / rho), 0) : Vec3(major_, 0, 0);
}

Vec3 SupportSurface::capsule_core(const Vec3& p) const { return {0, 0, std::clamp(p.z(), -major_, major_)}; }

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
    case Kind::torus: {
      const Vec3 core = torus_core(p), off = p - core;
      const double n = off.norm();
      p = core + (n > 0 ? Vec3(off * (radius_ / n)) : Vec3(core * (radius_ / major_)));
      break;
    }
    case Kind::capsule: {
      const Vec3 core = capsule_core(p), off = p - core;
      const double n = off.norm();
      p = core + (n > 0 ? Vec3(off * (radius_ / n)) : Vec3(radius_, 0, 0));
      break;
    }
    case Kind::plane: p.z() = 0; break;
  }
  return to_world_ * p;
}

// An affine map keeps a line's parameter, so the crossing is solved in the canonical frame:
// a quadratic for the sphere and the (infinite) cylinder, a linear equation for the plane, the
// quartic's monotone pieces for the torus, three quadratics for the capsule.
double SupportSurface::line_crossing(const Vec3& x, const Vec3& d) const {
  constexpr double none = std::numeric_limits<double>::infinity();
  Vec3 p = to_local_ * x, q = to_local_.linear() * d;
  if (kind_ == Kind::torus) return torus_crossing(p, q, major_, radius_);
  if (kind_ == Kind::capsule) return capsule_crossing(p, q, major_, radius_);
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
    case Kind::torus: return to_world_ * torus_core(to_local_ * x);
    case Kind::capsule: return to_world_ * capsule_core(to_local_ * x);
    case Kind::plane: break;
  }
  const Vec3 p = to_local_ * x;
  return to_world_ * Vec3(p.x(), p.y(), std::min(p.z(), 0.0) - behind_);
}

// The capsule's v: the arc length from the tip beyond −h along the meridian through p's
// projection (a quarter circle over the cap, then the side, then the other cap), over the
// meridian's length πr + 2h.
double SupportSurface::capsule_v(const Vec3& p) const {
  const double rho = std::sqrt(p.x() * p.x() + p.y() * p.y()), quarter = 0.5 * std::numbers::pi * radius_;
  double s;
  if (p.z() < -major_) s = radius_ * std::atan2(rho, -major_ - p.z());
  else if (p.z() > major_) s = 2 * quarter + 2 * major_ - radius_ * std::atan2(rho, p.z() - major_);
  else s = quarter + major_ + p.z();
  return s / (2 * quarter + 2 * major_);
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
    case Kind::torus:
      return {std::atan2(p.y(), p.x()) * inv_two_pi + 0.5,
              std::atan2(p.z(), std::hypot(p.x(), p.y()) - major_) * inv_two_pi + 0.5};
    case Kind::capsule: return {std::atan2(p.y(), p.x()) * inv_two_pi + 0.5, capsule_v(p)};
    case Kind::plane: break;
  }
  return {p.x() * inv_extent_.x(), p.y() * inv_extent_.y()};
}

}  // namespace blobtex

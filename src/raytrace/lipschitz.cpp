// Slope bounds of the primitives along rays (for safe sphere-tracing steps).
#include "lipschitz.hpp"

#include <Eigen/SVD>

#include <algorithm>

namespace blobtex::raytrace_detail {

namespace {

double point_segment_distance(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

// tail[j] = max |k'| over [j/bins, 1]·reach, by dense sampling (kernels are smooth polynomials or
// exponentials; 1% margin covers the sampling error).
void fill_tail(PrimBound& p, Kernel kernel, double blobbiness) {
  constexpr int sub = 32;
  std::array<double, PrimBound::bins> bin{};
  for (int j = 0; j < PrimBound::bins; ++j)
    for (int s = 0; s <= sub; ++s) {
      const double q = (j + double(s) / sub) / PrimBound::bins * p.reach;
      bin[size_t(j)] = std::max(bin[size_t(j)], std::abs(kernel_derivative(kernel, q, blobbiness)));
    }
  p.tail[PrimBound::bins] = 0;
  for (int j = PrimBound::bins - 1; j >= 0; --j) p.tail[size_t(j)] = std::max(p.tail[size_t(j) + 1], 1.01 * bin[size_t(j)]);
}

// |∇q| of a tapered segment: |∇d|/R + (d/R²)|∇R| ≤ (1 + reach·|rb − ra|/len) / min(ra, rb).
double segment_gradient_bound(const Vec3& a, const Vec3& b, double ra, double rb, double reach) {
  const double len = (b - a).norm();
  const double taper = len > 0 ? reach * std::abs(rb - ra) / len : 0.0;
  return (1 + taper) / std::min(ra, rb);
}

struct SkeletonBound {
  PrimBound& p;
  double reach;
  double Q = 1;  // |∇q| bound
  void operator()(const PointSkeleton& s) {
    p.kind = PrimBound::Kind::point;
    p.points = {s.center};
    p.r_max = s.radius;
    Q = 1 / s.radius;
  }
  void operator()(const SegmentSkeleton& s) {
    p.kind = PrimBound::Kind::chain;
    p.points = {s.a, s.b};
    p.r_max = std::max(s.radius, s.radius_b);
    Q = segment_gradient_bound(s.a, s.b, s.radius, s.radius_b, reach);
  }
  void operator()(const PolylineSkeleton& s) {
    p.points = s.points;
    p.r_max = *std::max_element(s.radii.begin(), s.radii.end());
    if (s.points.size() == 1) {
      p.kind = PrimBound::Kind::point;
      Q = 1 / s.radii[0];
      return;
    }
    p.kind = PrimBound::Kind::chain;
    Q = 0;
    for (size_t k = 0; k + 1 < s.points.size(); ++k)
      Q = std::max(Q, segment_gradient_bound(s.points[k], s.points[k + 1], s.radii[k], s.radii[k + 1], reach));
  }
  void operator()(const RingSkeleton& s) {
    p.kind = PrimBound::Kind::ring;
    p.center = s.center;
    p.normal = s.normal.normalized();
    p.major = s.major;
    p.r_max = s.radius;
    Q = 1 / s.radius;
  }
};

}  // namespace

double segment_distance(const Vec3& p0, const Vec3& p1, const Vec3& q0, const Vec3& q1) {
  // Closest points of two segments (clamped line–line solution, then each end re-clamped).
  const Vec3 d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  if (a <= 0 && e <= 0) return r.norm();
  if (a <= 0) return point_segment_distance(p0, q0, q1);
  if (e <= 0) return point_segment_distance(q0, p0, p1);
  const double b = d1.dot(d2), c = d1.dot(r);
  const double denom = a * e - b * b;
  double s = denom > 1e-14 * a * e ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
  double t = (b * s + f) / e;
  if (t < 0) {
    t = 0;
    s = std::clamp(-c / a, 0.0, 1.0);
  } else if (t > 1) {
    t = 1;
    s = std::clamp((b - c) / a, 0.0, 1.0);
  }
  return ((p0 + s * d1) - (q0 + t * d2)).norm();
}

PrimBound make_prim_bound(const Field& field, int i) {
  PrimBound p;
  const Node& node = field.primitive_node(i);
  const Primitive& prim = node.primitive;
  p.box = field.primitive_bounds(i);
  const Affine to_local = field.primitive_to_world(i).inverse();
  p.to_local = to_local.linear();
  p.offset = to_local.translation();
  p.sigma = Eigen::JacobiSVD<Mat3>(p.to_local).singularValues()(0);
  p.reach = kernel_reach(prim.kernel, prim.blobbiness);
  SkeletonBound sb{p, p.reach};
  std::visit(sb, prim.skeleton);
  p.scale = std::abs(prim.weight) * sb.Q;
  fill_tail(p, prim.kernel, prim.blobbiness);
  return p;
}

double PrimBound::distance_bound(const Vec3& p0, const Vec3& p1) const {
  switch (kind) {
    case Kind::point: return point_segment_distance(points[0], p0, p1);
    case Kind::chain: {
      double d = std::numeric_limits<double>::infinity();
      for (size_t k = 0; k + 1 < points.size(); ++k) d = std::min(d, segment_distance(p0, p1, points[k], points[k + 1]));
      return d;
    }
    case Kind::ring: {
      // Distance to the circle ≥ distance to its plane, and ≥ | |x − c| − major |.
      const double h0 = (p0 - center).dot(normal), h1 = (p1 - center).dot(normal);
      const double plane = (h0 > 0) != (h1 > 0) ? 0.0 : std::min(std::abs(h0), std::abs(h1));
      const double near = point_segment_distance(center, p0, p1);
      const double far = std::max((p0 - center).norm(), (p1 - center).norm());
      return std::max({plane, near - major, major - far, 0.0});
    }
  }
  return 0;
}

double PrimBound::ray_bound(const Ray& ray, double a, double b) const {
  const Vec3 dl = to_local * ray.direction;
  const Vec3 p0 = to_local * ray.at(a) + offset, p1 = to_local * ray.at(b) + offset;
  const double q_min = distance_bound(p0, p1) / r_max;
  const double x = q_min / reach * bins;
  if (!(x < bins)) return 0;  // the piece never comes within reach: f_i = 0 on it
  return scale * tail[size_t(std::max(0.0, x))] * dl.norm();
}

}  // namespace blobtex::raytrace_detail

// Skeletal primitives: distance to the skeleton, q = d/R, and its gradient in the local frame.
#include "compiled.hpp"

#include <algorithm>
#include <cmath>

namespace blobtex::detail {

namespace {

// q and ∇q of a point skeleton.
double point_q(const Vec3& p, const Vec3& c, double r, Vec3* grad) {
  const Vec3 w = p - c;
  const double d = w.norm();
  if (grad) *grad = d > 0 ? Vec3(w / (d * r)) : Vec3::Zero();
  return d / r;
}

// q and ∇q of a tapered segment: R(t) = ra + t (rb − ra), t of the nearest skeleton point.
double segment_q(const Vec3& p, const Vec3& a, const Vec3& b, double ra, double rb, Vec3* grad,
                 double* distance = nullptr) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  double t = len2 > 0 ? (p - a).dot(ab) / len2 : 0.0;
  const bool interior = t > 0 && t < 1;
  t = std::clamp(t, 0.0, 1.0);
  const Vec3 w = p - (a + t * ab);
  const double d = w.norm();
  const double R = ra + t * (rb - ra);
  if (distance) *distance = d;
  if (grad) {
    const Vec3 grad_d = d > 0 ? Vec3(w / d) : Vec3::Zero();
    const Vec3 grad_R = interior ? Vec3((rb - ra) * ab / len2) : Vec3::Zero();
    *grad = grad_d / R - (d / (R * R)) * grad_R;
  }
  return d / R;
}

double ring_q(const Vec3& p, const Vec3& c, const Vec3& n, double major, double r, Vec3* grad) {
  const Vec3 w = p - c;
  const double h = w.dot(n);
  const Vec3 radial = w - h * n;
  const double rho = radial.norm();
  // On the axis every circle point is nearest; pick one consistently.
  const Vec3 dir = rho > 0 ? Vec3(radial / rho) : n.unitOrthogonal();
  const Vec3 nearest = c + major * dir;
  const Vec3 v = p - nearest;
  const double d = v.norm();
  if (grad) *grad = d > 0 ? Vec3(v / (d * r)) : Vec3::Zero();
  return d / r;
}

}  // namespace

// q(p) and optionally ∇q for any skeleton (local frame).
static double skeleton_q(const CompiledPrimitive& c, const Vec3& p, Vec3* grad) {
  switch (c.kind) {
    case SkeletonKind::point: return point_q(p, c.a, c.r, grad);
    case SkeletonKind::segment: return segment_q(p, c.a, c.b, c.r, c.rb, grad);
    case SkeletonKind::ring: return ring_q(p, c.a, c.b, c.major, c.r, grad);
    case SkeletonKind::polyline: {
      // Nearest segment by distance; the lower index wins ties.
      std::size_t best = 0;
      double best_d = std::numeric_limits<double>::infinity();
      for (std::size_t k = 0; k + 1 < c.points.size(); ++k) {
        double d;
        segment_q(p, c.points[k], c.points[k + 1], c.radii[k], c.radii[k + 1], nullptr, &d);
        if (d < best_d) { best_d = d; best = k; }
      }
      return segment_q(p, c.points[best], c.points[best + 1], c.radii[best], c.radii[best + 1], grad);
    }
  }
  return 0;
}

double CompiledPrimitive::value(const Vec3& x) const {
  if (!world_bounds.contains(x)) return 0;
  const Vec3 p = to_local_linear * x + to_local_offset;
  if (kind == SkeletonKind::point && kernel == Kernel::wyvill) {
    // Hot path of blobby models: k is a polynomial in q², no square root needed.
    const double s = (p - a).squaredNorm() / (r * r);
    if (s >= 1) return 0;
    return weight * (1 + s * (-22.0 / 9 + s * (17.0 / 9 - s * 4.0 / 9)));
  }
  return weight * kernel_value(kernel, skeleton_q(*this, p, nullptr), blobbiness);
}

FieldSample CompiledPrimitive::sample(const Vec3& x) const {
  if (!world_bounds.contains(x)) return {};
  const Vec3 p = to_local_linear * x + to_local_offset;
  Vec3 grad_q;
  const double q = skeleton_q(*this, p, &grad_q);
  FieldSample s;
  s.value = weight * kernel_value(kernel, q, blobbiness);
  s.gradient = to_local_linear_t * (weight * kernel_derivative(kernel, q, blobbiness) * grad_q);
  return s;
}

namespace {

// Local box of the skeleton grown by its largest reach.
Aabb local_bounds(const CompiledPrimitive& c) {
  Aabb box;
  const double reach = kernel_reach(c.kernel, c.blobbiness);
  auto grow = [&](const Vec3& p, double radius) {
    box.extend(Vec3(p.array() - radius * reach));
    box.extend(Vec3(p.array() + radius * reach));
  };
  switch (c.kind) {
    case SkeletonKind::point: grow(c.a, c.r); break;
    case SkeletonKind::segment: grow(c.a, std::max(c.r, c.rb)); grow(c.b, std::max(c.r, c.rb)); break;
    case SkeletonKind::ring: grow(c.a, c.major + c.r); break;
    case SkeletonKind::polyline: {
      const double rmax = *std::max_element(c.radii.begin(), c.radii.end());
      for (const Vec3& p : c.points) grow(p, rmax);
      break;
    }
  }
  return box;
}

Aabb transformed(const Aabb& box, const Affine& m) {
  Aabb out;
  for (int corner = 0; corner < 8; ++corner) {
    const Vec3 p((corner & 1) ? box.max.x() : box.min.x(), (corner & 2) ? box.max.y() : box.min.y(),
                 (corner & 4) ? box.max.z() : box.min.z());
    out.extend(m * p);
  }
  // A hair of slack so that points on the support's edge (where f = 0 anyway) are never cut off by rounding.
  const Vec3 pad = Vec3::Constant(1e-9 * (out.diagonal() + 1));
  return {out.min - pad, out.max + pad};
}

struct SkeletonLoader {
  CompiledPrimitive& c;
  void operator()(const PointSkeleton& s) { c.kind = SkeletonKind::point; c.a = s.center; c.r = c.rb = s.radius; }
  void operator()(const SegmentSkeleton& s) {
    c.kind = SkeletonKind::segment; c.a = s.a; c.b = s.b; c.r = s.radius; c.rb = s.radius_b;
  }
  void operator()(const PolylineSkeleton& s) { c.kind = SkeletonKind::polyline; c.points = s.points; c.radii = s.radii; }
  void operator()(const RingSkeleton& s) {
    c.kind = SkeletonKind::ring; c.a = s.center; c.b = s.normal.normalized(); c.major = s.major; c.r = c.rb = s.radius;
  }
};

}  // namespace

CompiledPrimitive compile_primitive(const Node& node, const Affine& to_world) {
  CompiledPrimitive c;
  c.node = &node;
  c.kernel = node.primitive.kernel;
  c.blobbiness = node.primitive.blobbiness;
  c.weight = node.primitive.weight;
  std::visit(SkeletonLoader{c}, node.primitive.skeleton);
  if (c.kind == SkeletonKind::polyline && c.points.size() == 1) {  // degenerate: a point
    c.kind = SkeletonKind::point; c.a = c.points[0]; c.r = c.rb = c.radii[0];
  }
  c.to_world = to_world;
  const Affine inv = to_world.inverse();
  c.to_local_linear = inv.linear();
  c.to_local_offset = inv.translation();
  c.to_local_linear_t = c.to_local_linear.transpose();
  c.world_bounds = transformed(local_bounds(c), to_world);
  return c;
}

}  // namespace blobtex::detail

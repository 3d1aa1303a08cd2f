// Skeletal primitives: compiling them, their bounds over a box (distances to the skeleton).
#include "compiled.hpp"

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <limits>

namespace blobtex::detail {

namespace {

// Distance from p to the segment a → b.
double segment_distance(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

// Distance from p to the circle of radius `major` about c in the plane of unit normal n:
// √((ρ − major)² + h²), h the height over the plane and ρ the distance from the axis.
double ring_distance(const Vec3& p, const Vec3& c, const Vec3& n, double major) {
  const Vec3 w = p - c;
  const double h = w.dot(n);
  return std::hypot((w - h * n).norm() - major, h);
}

}  // namespace

// Every form has its inline kernels (compiled.hpp).
double CompiledPrimitive::value(const Vec3& x) const {
  return world_bounds.contains(x) ? inline_value_at(*this, x) : 0.0;
}

FieldSample CompiledPrimitive::sample(const Vec3& x) const {
  return world_bounds.contains(x) ? inline_sample_at(*this, x) : FieldSample{};
}

// Distance from a local point to the skeleton, and the range of the radius along it.
static double skeleton_distance(const CompiledPrimitive& c, const Vec3& p, double& r_min, double& r_max) {
  switch (c.kind) {
    case SkeletonKind::point: r_min = r_max = c.r; return (p - c.a).norm();
    case SkeletonKind::segment: {
      r_min = std::min(c.r, c.rb), r_max = std::max(c.r, c.rb);
      return segment_distance(p, c.a, c.b);
    }
    case SkeletonKind::ring: r_min = r_max = c.r; return ring_distance(p, c.a, c.b, c.major);
    case SkeletonKind::polyline: {
      r_min = *std::min_element(c.radii.begin(), c.radii.end());
      r_max = *std::max_element(c.radii.begin(), c.radii.end());
      double best = std::numeric_limits<double>::infinity();
      for (std::size_t k = 0; k + 1 < c.points.size(); ++k) {
        best = std::min(best, segment_distance(p, c.points[k], c.points[k + 1]));
      }
      return best;
    }
  }
  return 0;
}

// The distance to the skeleton is 1-Lipschitz in the local frame, and a world box maps into a
// local ball of radius ‖L‖₂·(half diagonal); every kernel is non-increasing in q. So over the
// box q lies in [(d_c − ρ)/R_max, (d_c + ρ)/R_min]. A point with L diagonal gets the exact
// distance range to its (axis-aligned) local box instead.
ValueRange primitive_range(const CompiledPrimitive& c, const Aabb& box) {
  if (box.empty() || !box.overlaps(c.world_bounds)) return {0, 0};
  const Aabb part = box.intersected(c.world_bounds);  // outside its box f = 0
  const bool whole = (box.min.array() >= c.world_bounds.min.array()).all() &&
                     (box.max.array() <= c.world_bounds.max.array()).all();
  double d_lo = 0, d_hi = 0, r_min = c.r, r_max = c.r;
  if (c.diagonal && c.kind == SkeletonKind::point) {
    double near2 = 0, far2 = 0;
    for (int k = 0; k < 3; ++k) {
      double lo = c.to_local_linear(k, k) * part.min[k] + c.to_local_offset[k];
      double hi = c.to_local_linear(k, k) * part.max[k] + c.to_local_offset[k];
      if (lo > hi) std::swap(lo, hi);
      const double gap = std::max({0.0, lo - c.a[k], c.a[k] - hi});
      const double reach = std::max(std::abs(c.a[k] - lo), std::abs(hi - c.a[k]));
      near2 += gap * gap;
      far2 += reach * reach;
    }
    d_lo = std::sqrt(near2), d_hi = std::sqrt(far2);
    r_min = r_max = c.r;
  } else {
    const Vec3 centre = c.to_local_linear * part.center() + c.to_local_offset;
    const double rho = c.local_stretch * 0.5 * part.size().norm();
    const double d = skeleton_distance(c, centre, r_min, r_max);
    d_lo = std::max(0.0, d - rho), d_hi = d + rho;
  }
  double k_lo, k_hi;
  if (c.wyvill_point) {
    const double s_lo = d_lo * d_lo / c.r2, s_hi = d_hi * d_hi / c.r2;
    k_hi = s_lo < 1 ? wyvill_of_s(s_lo) : 0.0;
    k_lo = s_hi < 1 ? wyvill_of_s(s_hi) : 0.0;
  } else {
    k_hi = kernel_value(c.kernel, d_lo / r_max, c.blobbiness);
    k_lo = kernel_value(c.kernel, d_hi / r_min, c.blobbiness);
  }
  double lo = c.weight * k_lo, hi = c.weight * k_hi;
  if (c.kernel == Kernel::blinn) lo -= kBlinnCutoff * std::abs(c.weight), hi += kBlinnCutoff * std::abs(c.weight);  // see point_range
  if (lo > hi) std::swap(lo, hi);
  if (!whole) lo = std::min(lo, 0.0), hi = std::max(hi, 0.0);
  return {lo - 1e-9 * (1 + std::abs(lo)), hi + 1e-9 * (1 + std::abs(hi))};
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
  // A hair of slack so that points on the support's edge (where f = 0 anyway) are never cut off by
  // rounding. At least a unit's 1e-9 in a scene of unit size or more; in a smaller one, relative
  // to its box and to the magnitudes rounded in m·p, as a fixed 1e-9 would dwarf a tiny box.
  const double magnitude = m.linear().cwiseAbs().rowwise().sum().maxCoeff() *
                               std::max(box.min.cwiseAbs().maxCoeff(), box.max.cwiseAbs().maxCoeff()) +
                           m.translation().cwiseAbs().maxCoeff();
  const Vec3 pad = Vec3::Constant(1e-9 * (out.diagonal() + std::min(1.0, std::max(out.diagonal(), magnitude))));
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

CompiledPrimitive compile_primitive(const Node& node, const Affine& to_world, double time) {
  CompiledPrimitive c;
  c.node = &node;
  c.kernel = node.primitive.kernel;
  c.blobbiness = node.primitive.blobbiness;
  c.weight = node.primitive.weight_at(time);
  std::visit(SkeletonLoader{c}, node.primitive.skeleton);
  if (c.kind == SkeletonKind::polyline && c.points.size() == 1) {  // degenerate: a point
    c.kind = SkeletonKind::point; c.a = c.points[0]; c.r = c.rb = c.radii[0];
  }
  c.to_world = to_world;
  const Affine inv = to_world.inverse();
  c.to_local_linear = inv.linear();
  c.to_local_offset = inv.translation();

  c.world_bounds = transformed(local_bounds(c), to_world);
  c.wyvill_point = c.kind == SkeletonKind::point && c.kernel == Kernel::wyvill;
  const auto piece = [](const Vec3& a, const Vec3& b, double ra, double rb) {
    const Vec3 ab = b - a;
    return SkeletonSegment{a, ab, ab.squaredNorm() > 0 ? 1 / ab.squaredNorm() : 0.0, ra, rb - ra};
  };
  if (c.kind == SkeletonKind::segment) c.segments.push_back(piece(c.a, c.b, c.r, c.rb));
  if (c.kind == SkeletonKind::polyline)
    for (std::size_t k = 0; k + 1 < c.points.size(); ++k)
      c.segments.push_back(piece(c.points[k], c.points[k + 1], c.radii[k], c.radii[k + 1]));
  const bool wyvill_pieces = c.kernel == Kernel::wyvill && !c.segments.empty();
  c.wyvill_segment = wyvill_pieces && c.segments.size() == 1;
  c.wyvill_polyline = wyvill_pieces && c.segments.size() > 1;
  using Form = CompiledPrimitive::Form;
  c.form = c.kind == SkeletonKind::point ? Form::point
           : c.kind == SkeletonKind::ring ? Form::ring
           : c.segments.size() == 1       ? Form::segment
                                          : Form::polyline;  // a polyline of two or more points has pieces
  if (c.kind == SkeletonKind::ring) c.ring_u = c.b.unitOrthogonal();
  c.s_reach = std::pow(kernel_reach(c.kernel, c.blobbiness), 2);
  c.minus_b = -c.blobbiness;
  const Mat3& L = c.to_local_linear;
  c.diagonal = L(0, 1) == 0 && L(0, 2) == 0 && L(1, 0) == 0 && L(1, 2) == 0 && L(2, 0) == 0 && L(2, 1) == 0;
  c.unit_linear = c.diagonal && L(0, 0) == 1 && L(1, 1) == 1 && L(2, 2) == 1;
  // ‖L‖₂, its largest singular value (of a diagonal L, its largest |entry|), padded for rounding.
  const Vec3 singular = c.diagonal ? Vec3(L.diagonal().cwiseAbs()) : Vec3(Eigen::JacobiSVD<Mat3>(L).singularValues());
  c.local_stretch = singular.maxCoeff() * (1 + 1e-9);
  const double world_scale = singular.minCoeff() > 0 ? std::sqrt(c.s_reach) / singular.minCoeff() * (1 + 1e-6) : 0.0;
  if (world_scale > 0 && c.kind == SkeletonKind::point && !c.diagonal) {
    c.world_support.push_back({to_world * c.a, Vec3::Zero(), 0.0, c.r * world_scale});
  } else if (world_scale > 0) {
    for (const SkeletonSegment& g : c.segments) {
      const Vec3 a = to_world * g.a, ab = to_world * Vec3(g.a + g.ab) - a;
      const double len2 = ab.squaredNorm();
      c.world_support.push_back({a, ab, len2 > 0 ? 1 / len2 : 0.0, std::max(g.r, g.r + g.dr) * world_scale});
    }
  }
  c.r2 = c.r * c.r;
  c.inv_r2 = 1 / c.r2;
  c.two_inv_r2 = 2 * c.inv_r2;
  return c;
}

bool capsule_row(const WorldCapsule& k, double radius, double y, double z, double& x0, double& x1) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  const double r2 = radius * radius;
  const auto ball = [&](const Vec3& p) {
    const double dy = y - p.y(), dz = z - p.z(), room = r2 - (dy * dy + dz * dz);
    if (!(room >= 0)) return;
    const double h = std::sqrt(room);
    lo = std::min(lo, p.x() - h), hi = std::max(hi, p.x() + h);
  };
  ball(k.a);
  if (k.inv_len2 > 0) {
    ball(k.a + k.ab);
    // The cylinder's side, where the axial parameter ((x − a)·ab)/|ab|² lies in [0, 1]: with
    // X = x − a.x, the squared distance from the axis is A X² + 2 B X + C' (C' = C + r2).
    const Vec3& u = k.ab;
    const double wy = y - k.a.y(), wz = z - k.a.z(), q = wy * u.y() + wz * u.z();
    const double A = (u.y() * u.y() + u.z() * u.z()) * k.inv_len2, B = -u.x() * q * k.inv_len2;
    const double C = wy * wy + wz * wz - q * q * k.inv_len2 - r2, disc = B * B - A * C;
    if (A > 0 && disc >= 0) {
      const double root = std::sqrt(disc);
      double X0 = (-B - root) / A, X1 = (-B + root) / A;
      const double len2 = 1 / k.inv_len2;
      if (u.x() != 0) {
        double t0 = -q / u.x(), t1 = (len2 - q) / u.x();
        if (t0 > t1) std::swap(t0, t1);
        X0 = std::max(X0, t0), X1 = std::min(X1, t1);
      } else if (q < 0 || q > len2) {
        X0 = 1, X1 = 0;  // the row lies beyond an end: only the balls reach it
      }
      if (X0 <= X1) lo = std::min(lo, k.a.x() + X0), hi = std::max(hi, k.a.x() + X1);
    }
  }
  if (!(lo <= hi)) return false;
  const double pad = 1e-9 * (radius + std::abs(lo) + std::abs(hi));
  x0 = lo - pad, x1 = hi + pad;
  return true;
}

}  // namespace blobtex::detail

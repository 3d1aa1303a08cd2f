// The scene's reach from the origin: every primitive (with its kernel's reach) and support,
// moved by its transforms and those of its ancestors at any time, must stay within
// SceneLimits::max_extent. Beyond it squared lengths, areas and volumes overflow and float
// outputs hold inf, so such a scene is refused here rather than exported as NaN.
// GCC 12 warns falsely (-Wmaybe-uninitialized) inside its AVX-512 intrinsics' headers where
// Eigen's 8-wide reductions are inlined (as in seams.cpp): silenced before any header is read.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "scene/readers.hpp"

#include "blobtex/field.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace blobtex::scene_detail {

namespace {

// |x ↦ M(x)| ≤ offset + gain·|x|, a conservative bound on an affine map's reach. (Norms are
// Eigen's stableNorm: a plain one overflows for components above 1e154.)
struct Reach {
  double offset = 0, gain = 1;
  Reach then(const Reach& inner) const { return {offset + gain * inner.offset, gain * inner.gain}; }
  double of(double radius) const { return offset + gain * radius; }
};

Reach reach_of(const TransformSpec& t) {
  if (t.matrix) return {t.matrix->topRightCorner<3, 1>().stableNorm(), t.matrix->topLeftCorner<3, 3>().stableNorm()};
  // x ↦ translate + pivot + R·S·(x − pivot)
  const double s = t.scale.cwiseAbs().maxCoeff();
  return {t.translate.stableNorm() + t.pivot.stableNorm() * (1 + s), s};
}

// Keys interpolate translate, pivot and scale linearly (rotation keeps lengths): the largest
// of each over the keys bounds every time.
Reach reach_of(const AnimatedTransform& a) {
  if (!a.animated()) return reach_of(a.fixed);
  double translate = 0, pivot = 0, scale = 0;
  for (const Keyframe& k : a.keys) {
    translate = std::max(translate, k.transform.translate.stableNorm());
    pivot = std::max(pivot, k.transform.pivot.stableNorm());
    scale = std::max(scale, k.transform.scale.cwiseAbs().maxCoeff());
  }
  return {translate + pivot * (1 + scale), scale};
}

// The local radius about the origin outside which the primitive's density is 0.
double local_radius(const Primitive& p) {
  double centre = 0, radius = 0;
  const auto point = [&](const Vec3& x, double r) {
    centre = std::max(centre, x.stableNorm());
    radius = std::max(radius, r);
  };
  std::visit(
      [&](const auto& s) {
        using S = std::decay_t<decltype(s)>;
        if constexpr (std::is_same_v<S, PointSkeleton>) point(s.center, s.radius);
        else if constexpr (std::is_same_v<S, SegmentSkeleton>) point(s.a, s.radius), point(s.b, s.radius_b);
        else if constexpr (std::is_same_v<S, PolylineSkeleton>) {
          for (std::size_t k = 0; k < s.points.size(); ++k) point(s.points[k], s.radii[k]);
        } else point(s.center, s.major + s.radius);  // ring
      },
      p.skeleton);
  return centre + radius * kernel_reach(p.kernel, p.blobbiness);
}

double local_radius(const SupportShape& shape) {
  return std::visit(
      [](const auto& s) {
        using S = std::decay_t<decltype(s)>;
        if constexpr (std::is_same_v<S, SphereShape>) return s.center.stableNorm() + s.radius;
        else if constexpr (std::is_same_v<S, CylinderShape>) return s.center.stableNorm() + s.radius;
        else if constexpr (std::is_same_v<S, TorusShape>) return s.center.stableNorm() + s.major + s.minor;
        else if constexpr (std::is_same_v<S, CapsuleShape>) return std::max(s.a.stableNorm(), s.b.stableNorm()) + s.radius;
        else return s.point.stableNorm() + 1;  // a plane: its point and a unit of its frame
      },
      shape);
}

class ExtentCheck {
 public:
  ExtentCheck(const Value& root) : root_(root) {}

  // Returns the largest reach of any node's frame (for supports placed in primitives' frames).
  Reach walk(const Node& node, const Reach& parent) {
    const Reach here = parent.then(reach_of(node.transform));
    widest_.offset = std::max(widest_.offset, here.offset);
    widest_.gain = std::max(widest_.gain, here.gain);
    if (node.kind == NodeKind::primitive) check(node.pointer, here.of(local_radius(node.primitive)), "this primitive");
    if (node.support) check(node.pointer + "/support", here.then(reach_of(node.support->transform)).of(local_radius(node.support->shape)), "this support");
    for (const Node& child : node.children) walk(child, here);
    return widest_;
  }

  void check(const std::string& pointer, double reach, const char* what) const {
    if (reach <= SceneLimits::max_extent) return;  // also refuses inf and NaN
    std::string distance = std::isfinite(reach) ? format_number(reach) : "an overflowing number of";
    // Six digits print a reach just past the limit as the limit ("reaches 1e+12 … at most 1e+12").
    if (distance == format_number(SceneLimits::max_extent)) distance = "more than " + distance;
    Value(root_.source(), root_.raw(), pointer)
        .fail(std::string(what) + " reaches " + distance + " scene units from the origin (its transforms and its " +
              "ancestors' included); at most " + format_number(SceneLimits::max_extent) + " are supported");
  }

 private:
  const Value& root_;
  Reach widest_{0, 0};
};

}  // namespace

void check_extent(const Scene& scene, const Value& root) {
  ExtentCheck check(root);
  const Reach widest = check.walk(scene.model, Reach{});
  if (const auto& s = scene.texturing.support) {
    // Placed in every primitive's frame (color-blend, transform-blend) or carried by the node it
    // follows: the widest frame of the tree bounds both; else it is in world space.
    const bool in_tree = scene.texturing.follow || scene.texturing.method == Method::color_blend ||
                         scene.texturing.method == Method::transform_blend;
    const Reach frame = in_tree ? widest : Reach{};
    check.check("/texturing/support", frame.then(reach_of(s->transform)).of(local_radius(s->shape)), "this support");
  }
}

}  // namespace blobtex::scene_detail

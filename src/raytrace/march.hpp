// Private to the ray tracer: the intersector's per-primitive data, the Lipschitz spans of a ray,
// and one ray's march as a resumable state machine, so that the scalar query and the batched
// one (many rays in lockstep) take the very same steps; only where F comes from differs.
#pragma once

#include "lipschitz.hpp"

#include <limits>
#include <optional>
#include <span>
#include <vector>

namespace blobtex::raytrace_detail {

// The operator tree, for the tighter (max instead of sum) bounds of union-like nodes.
struct TreeNode {
  NodeKind kind = NodeKind::primitive;
  int primitive = -1;
  std::vector<int> children;
  double factor = 1;  // ricci with n < 1: count^(1/n − 1)
};

struct Span {
  double end;  // spans tile [lo, hi] in order; each starts where the previous ended
  double L;    // bound on |dF/dt| within the span
};

struct Event {
  double t;
  int primitive;
  bool enter;
  double L;  // the primitive's bound on this ray
};

// Reused storage of build_spans.
struct SpanScratch {
  std::vector<Event> events;
  std::vector<double> prim_L;  // per primitive, this ray (tree mode)
};

// Ray parameter range inside an axis-aligned box, intersected with [lo, hi].
bool clip_box(const Aabb& box, const Ray& ray, double& lo, double& hi);

}  // namespace blobtex::raytrace_detail

namespace blobtex {

struct SurfaceIntersector::Impl {
  const Field* field = nullptr;
  std::vector<raytrace_detail::PrimBound> prims;
  std::vector<int> all;                          // 0 … prims − 1: every primitive is a candidate
  std::vector<raytrace_detail::TreeNode> tree;   // empty: the sum over the primitives bounds the field
  double size = 1, tolerance = 1e-7, min_step = 1e-5;
};

}  // namespace blobtex

namespace blobtex::raytrace_detail {

// Appends the spans of [lo, hi] to `out` from the primitives in `candidates` (ascending; those
// left out must miss the ray there). False, with nothing appended, when no box meets the ray.
bool build_spans(const SurfaceIntersector::Impl& im, std::span<const int> candidates, const Ray& ray, double lo, double hi,
                 SpanScratch& s, std::vector<Span>& out);

// What a packet of rays spans: origins, directions and search ranges, per axis.
struct PacketBounds {
  Vec3 o_lo = Vec3::Constant(inf()), o_hi = Vec3::Constant(-inf()), d_lo = Vec3::Constant(inf()), d_hi = Vec3::Constant(-inf());
  double t_lo = inf(), t_hi = -inf();
  void add(const Ray& ray, double lo, double hi);  // a ray searched over [lo, hi]
  bool empty() const { return !(t_lo <= t_hi); }
  static constexpr double inf() { return std::numeric_limits<double>::infinity(); }
};

// False only when clip_box(box, ray, lo, hi) fails for every ray of the packet: a box it
// rejects can be left out of build_spans' candidates with no span changed.
bool may_hit(const Aabb& box, const PacketBounds& packet);

// One ray's search over its spans: it asks for F at point() (need() == value) or, once, for ∇F
// at the refined hit (need() == sample) and is fed the answer. Sphere tracing, then Illinois
// false position with bisection every third step (refine_crossing's arithmetic, resumable).
class RayMarch {
 public:
  enum class Need : unsigned char { value, sample, done };

  // Search [lo, hi] of `ray` over `spans` (both must outlive the march); F at lo comes first.
  void start(const SurfaceIntersector::Impl& im, const Ray& ray, double lo, double hi, std::span<const Span> spans, bool any_hit);
  Need need() const { return need_; }
  Vec3 point() const { return ray_->at(param_); }
  void feed(double f);               // F at point()
  void feed(const FieldSample& s);   // ∇F at point(), for the normal
  const std::optional<RayHit>& hit() const { return hit_; }
  long long evaluations() const { return evaluations_; }

 private:
  enum class Phase : unsigned char { first, step, refine };
  void plan_step();    // the next sphere-tracing step from (t_, f_)
  void plan_refine();  // the next refinement point, or the refined hit
  void finish(std::optional<RayHit> hit);
  void take_step(double fn);
  void take_refinement(double fm);

  const Ray* ray_ = nullptr;
  std::span<const Span> spans_;
  double hi_ = 0, iso_ = 0, tolerance_ = 0, min_step_ = 0;
  bool any_hit_ = false;
  Need need_ = Need::done;
  Phase phase_ = Phase::first;
  double param_ = 0;  // where F is wanted
  double t_ = 0, f_ = 0;
  bool inside_ = false;
  size_t j_ = 0;      // span of t_
  // Refinement bracket [a, b] with g = F − iso (Illinois-halved), as in refine_crossing.
  double a_ = 0, b_ = 0, ga_ = 0, gb_ = 0;
  int side_ = 0, iteration_ = 0;
  bool a_inside_ = false;
  std::optional<RayHit> hit_;
  long long evaluations_ = 0;
};

}  // namespace blobtex::raytrace_detail

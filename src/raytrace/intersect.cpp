// Ray–surface intersection: Lipschitz-bounded sphere tracing of F_c over the primitives' boxes.
#include "blobtex/raytrace.hpp"

#include "lipschitz.hpp"

#include <algorithm>
#include <cmath>

namespace blobtex {

using namespace raytrace_detail;

namespace {

// The operator tree, for the tighter (max instead of sum) bounds of union-like nodes.
struct TreeNode {
  NodeKind kind = NodeKind::primitive;
  int primitive = -1;
  std::vector<int> children;
  double factor = 1;  // ricci with n < 1: count^(1/n − 1)
};

// Flattens `model` into `tree` (root last); primitives numbered depth-first, as in Field.
int build_tree(const Node& node, std::vector<TreeNode>& tree, int& next_primitive) {
  TreeNode out;
  out.kind = node.kind;
  if (node.kind == NodeKind::primitive) {
    out.primitive = next_primitive++;
  } else {
    for (const Node& c : node.children) out.children.push_back(build_tree(c, tree, next_primitive));
    if (node.kind == NodeKind::ricci && node.ricci_n < 1 && !out.children.empty())
      out.factor = std::pow(double(out.children.size()), 1 / node.ricci_n - 1);
  }
  tree.push_back(std::move(out));
  return int(tree.size()) - 1;
}

double tree_bound(const std::vector<TreeNode>& tree, int index, const std::vector<double>& prim) {
  const TreeNode& n = tree[size_t(index)];
  if (n.kind == NodeKind::primitive) return prim[size_t(n.primitive)];
  double sum = 0, best = 0;
  for (int c : n.children) {
    const double v = tree_bound(tree, c, prim);
    sum += v;
    best = std::max(best, v);
  }
  switch (n.kind) {
    case NodeKind::union_:
    case NodeKind::intersection:
    case NodeKind::difference: return best;  // max/min of Lipschitz functions
    case NodeKind::ricci: return n.factor * sum;
    default: return sum;
  }
}

// Ray parameter range inside an axis-aligned box, intersected with [lo, hi].
bool clip_box(const Aabb& box, const Ray& ray, double& lo, double& hi) {
  if (box.empty()) return false;
  for (int k = 0; k < 3; ++k) {
    const double o = ray.origin[k], d = ray.direction[k];
    if (d == 0) {
      if (o < box.min[k] || o > box.max[k]) return false;
      continue;
    }
    double a = (box.min[k] - o) / d, b = (box.max[k] - o) / d;
    if (a > b) std::swap(a, b);
    lo = std::max(lo, a);
    hi = std::min(hi, b);
  }
  return lo <= hi;
}

struct Event {
  double t;
  int primitive;
  bool enter;
  double L;  // the primitive's bound on this ray
};
struct Span {
  double end;  // spans tile [lo, hi] in order; each starts where the previous ended
  double L;    // bound on |dF/dt| within the span
};

struct Scratch {
  std::vector<Event> events;
  std::vector<Span> spans;
  std::vector<double> prim_L;  // per primitive, this ray (tree mode)
};

}  // namespace

struct SurfaceIntersector::Impl {
  const Field* field = nullptr;
  std::vector<PrimBound> prims;
  std::vector<TreeNode> tree;  // empty: the sum over the primitives bounds the field
  double size = 1, tolerance = 1e-7, min_step = 1e-5;
};

namespace {

// The model's operator tree when it can tighten the sum bound: its primitives must be exactly the
// field's (same depth-first order), and it must be more than one blend of primitives.
std::vector<TreeNode> useful_tree(const Field& field, const Node* model) {
  if (!model) return {};
  const auto order = primitives_depth_first(*model);
  if (int(order.size()) != field.primitive_count()) return {};
  for (int i = 0; i < field.primitive_count(); ++i)
    if (order[size_t(i)] != &field.primitive_node(i)) return {};
  const bool flat = model->kind == NodeKind::primitive ||
                    (model->kind == NodeKind::blend &&
                     std::all_of(model->children.begin(), model->children.end(),
                                 [](const Node& c) { return c.kind == NodeKind::primitive; }));
  if (flat) return {};
  std::vector<TreeNode> tree;
  int next = 0;
  build_tree(*model, tree, next);
  return tree;
}

}  // namespace

SurfaceIntersector::SurfaceIntersector(const Field& field, const Node* model) {
  auto impl = std::make_shared<Impl>();
  impl->field = &field;
  const Aabb box = field.bounds();
  impl->size = box.empty() ? 1.0 : std::max(box.diagonal(), 1e-12);
  impl->tolerance = 1e-7 * impl->size;
  impl->min_step = 1e-5 * impl->size;
  for (int i = 0; i < field.primitive_count(); ++i) impl->prims.push_back(make_prim_bound(field, i));
  impl->tree = useful_tree(field, model);
  impl_ = std::move(impl);
}

const Field& SurfaceIntersector::field() const { return *impl_->field; }
double SurfaceIntersector::scene_size() const { return impl_->size; }
double SurfaceIntersector::tolerance() const { return impl_->tolerance; }

double SurfaceIntersector::lipschitz(int i) const { return impl_->prims[size_t(i)].global_bound(); }

std::optional<RayHit> intersect(const Field& field, const Ray& ray, double t_max, const IntersectOptions& options) {
  return SurfaceIntersector(field).intersect(ray, t_max, options);
}

namespace {

// The spans of [lo, hi] with their bounds; false when no primitive's box meets the ray there.
bool build_spans(const std::vector<PrimBound>& prims, const std::vector<TreeNode>& tree, const Ray& ray, double lo, double hi, Scratch& s) {
  s.events.clear();
  s.spans.clear();
  const bool use_tree = !tree.empty();
  if (use_tree) s.prim_L.assign(prims.size(), 0.0);
  for (size_t i = 0; i < prims.size(); ++i) {
    double a = lo, b = hi;
    if (!clip_box(prims[i].box, ray, a, b)) continue;
    const double L = prims[i].ray_bound(ray, a, b);
    if (!(L > 0)) continue;
    s.events.push_back({a, int(i), true, L});
    s.events.push_back({b, int(i), false, L});
  }
  if (s.events.empty()) return false;
  std::sort(s.events.begin(), s.events.end(), [](const Event& x, const Event& y) {
    if (x.t != y.t) return x.t < y.t;
    if (x.enter != y.enter) return x.enter;  // an instant where both are active: conservative
    return x.primitive < y.primitive;
  });
  double cur = lo, sum = 0;
  int active = 0;
  auto current_bound = [&] {
    if (active == 0) return 0.0;
    return use_tree ? tree_bound(tree, int(tree.size()) - 1, s.prim_L) : sum;
  };
  for (const Event& e : s.events) {
    if (e.t > cur) {
      s.spans.push_back({e.t, current_bound()});
      cur = e.t;
    }
    const double L = e.L;
    active += e.enter ? 1 : -1;
    if (use_tree) s.prim_L[size_t(e.primitive)] = e.enter ? L : 0.0;
    sum = active == 0 ? 0.0 : sum + (e.enter ? L : -L);
  }
  if (hi > cur) s.spans.push_back({hi, 0.0});
  for (Span& sp : s.spans) sp.L *= 1.001;  // rounding margin on the bound
  return true;
}

// The largest step from t (in span j) that cannot cross F_c = iso: gap / L with L the largest
// bound of the spans the step covers; at least min_step.
double safe_step(const std::vector<Span>& spans, size_t j, double t, double gap, double min_step) {
  double L = spans[j].L, step = gap / L;
  for (size_t k = j; k + 1 < spans.size() && t + step > spans[k].end; ++k)
    if (spans[k + 1].L > L) {
      L = spans[k + 1].L;
      step = gap / L;
    }
  return std::max(step, min_step);
}

}  // namespace

std::optional<RayHit> SurfaceIntersector::intersect(const Ray& ray, double t_max, const IntersectOptions& options) const {
  const Impl& im = *impl_;
  const Field& field = *im.field;
  double lo = options.t_min, hi = t_max;
  if (!clip_box(field.bounds(), ray, lo, hi)) return std::nullopt;
  thread_local Scratch scratch;
  if (!build_spans(im.prims, im.tree, ray, lo, hi, scratch)) return std::nullopt;
  const std::vector<Span>& spans = scratch.spans;
  const double iso = field.iso();
  long long evaluations = 0;
  auto F = [&](double t) {
    ++evaluations;
    return field.value(ray.at(t));
  };
  auto finish = [&](std::optional<RayHit> hit) {
    if (options.evaluations) *options.evaluations += evaluations;
    return hit;
  };

  double t = lo, f = F(t);
  const bool inside = f >= iso;
  size_t j = 0;
  while (true) {
    while (j < spans.size() && spans[j].end <= t) ++j;
    if (j == spans.size()) return finish(std::nullopt);
    // No primitive reaches span j: F_c = 0 throughout, jump over it.
    const double next = spans[j].L <= 0 ? spans[j].end : std::min(t + safe_step(spans, j, t, std::abs(f - iso), im.min_step), hi);
    const double fn = F(next);
    if ((fn >= iso) != inside) {
      RayHit hit;
      hit.entering = !inside;
      if (options.any_hit) {
        hit.t = next;
        hit.point = ray.at(next);
        hit.normal = -ray.direction;
        return finish(hit);
      }
      hit.t = refine_crossing(F, iso, t, f, next, fn, im.tolerance);
      hit.point = ray.at(hit.t);
      const Vec3 g = field.sample(hit.point).gradient;
      ++evaluations;
      const double len = g.norm();
      hit.normal = len > 0 && std::isfinite(len) ? Vec3(-g / len) : Vec3(-ray.direction);
      return finish(hit);
    }
    if (next >= hi) return finish(std::nullopt);
    t = next;
    f = fn;
  }
}

}  // namespace blobtex

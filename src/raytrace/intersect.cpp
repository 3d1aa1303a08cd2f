// Ray–surface intersection: Lipschitz-bounded sphere tracing of F_c over the primitives' boxes.
#include "blobtex/raytrace.hpp"

#include "march.hpp"

#include <algorithm>
#include <cmath>

namespace blobtex {

using namespace raytrace_detail;

namespace {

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

}  // namespace

bool raytrace_detail::clip_box(const Aabb& box, const Ray& ray, double& lo, double& hi) {
  return box.clip(ray.origin, ray.direction, lo, hi);
}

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
  for (int i = 0; i < field.primitive_count(); ++i) {
    impl->prims.push_back(make_prim_bound(field, i));
    impl->all.push_back(i);
  }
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

bool raytrace_detail::build_spans(const SurfaceIntersector::Impl& im, std::span<const int> candidates, const Ray& ray, double lo,
                                  double hi, SpanScratch& s, std::vector<Span>& out) {
  const std::vector<PrimBound>& prims = im.prims;
  const std::vector<TreeNode>& tree = im.tree;
  const bool use_tree = !tree.empty();
  if (use_tree) s.prim_L.assign(prims.size(), 0.0);
  s.events.resize(2 * candidates.size());  // written in place: no push_back call per event
  size_t count = 0;
  for (const int i : candidates) {
    double a = lo, b = hi;
    if (!clip_box(prims[size_t(i)].box, ray, a, b)) continue;
    const double L = prims[size_t(i)].ray_bound(ray, a, b);
    if (!(L > 0)) continue;
    s.events[count++] = {a, i, true, L};
    s.events[count++] = {b, i, false, L};
  }
  s.events.resize(count);
  if (s.events.empty()) return false;
  // A total order: the spans do not depend on the order of the candidates.
  std::sort(s.events.begin(), s.events.end(), [](const Event& x, const Event& y) {
    if (x.t != y.t) return x.t < y.t;
    if (x.enter != y.enter) return x.enter;  // an instant where both are active: conservative
    return x.primitive < y.primitive;
  });
  const size_t first = out.size();
  double cur = lo, sum = 0;
  int active = 0;
  auto current_bound = [&] {
    if (active == 0) return 0.0;
    return use_tree ? tree_bound(tree, int(tree.size()) - 1, s.prim_L) : sum;
  };
  for (const Event& e : s.events) {
    if (e.t > cur) {
      out.push_back({e.t, current_bound()});
      cur = e.t;
    }
    const double L = e.L;
    active += e.enter ? 1 : -1;
    if (use_tree) s.prim_L[size_t(e.primitive)] = e.enter ? L : 0.0;
    sum = active == 0 ? 0.0 : sum + (e.enter ? L : -L);
  }
  if (hi > cur) out.push_back({hi, 0.0});
  for (size_t k = first; k < out.size(); ++k) out[k].L *= 1.001;  // rounding margin on the bound
  return true;
}

namespace {

// The largest step from t (in span j) that cannot cross F_c = iso: gap / L with L the largest
// bound of the spans the step covers; at least min_step.
double safe_step(std::span<const Span> spans, size_t j, double t, double gap, double min_step) {
  double L = spans[j].L, step = gap / L;
  for (size_t k = j; k + 1 < spans.size() && t + step > spans[k].end; ++k)
    if (spans[k + 1].L > L) {
      L = spans[k + 1].L;
      step = gap / L;
    }
  return std::max(step, min_step);
}

}  // namespace

void RayMarch::start(const SurfaceIntersector::Impl& im, const Ray& ray, double lo, double hi, std::span<const Span> spans,
                     bool any_hit) {
  ray_ = &ray;
  spans_ = spans;
  hi_ = hi;
  iso_ = im.field->iso();
  tolerance_ = im.tolerance;
  min_step_ = im.min_step;
  any_hit_ = any_hit;
  need_ = Need::value;
  phase_ = Phase::first;
  param_ = lo;
  j_ = 0;
  hit_.reset();
  evaluations_ = 0;
}

void RayMarch::finish(std::optional<RayHit> hit) {
  hit_ = hit;
  need_ = Need::done;
}

void RayMarch::plan_step() {
  while (j_ < spans_.size() && spans_[j_].end <= t_) ++j_;
  if (j_ == spans_.size()) return finish(std::nullopt);
  // No primitive reaches span j: F_c = 0 throughout, jump over it.
  param_ = spans_[j_].L <= 0 ? spans_[j_].end
                             : std::min(t_ + safe_step(spans_, j_, t_, std::abs(f_ - iso_), min_step_), hi_);
  phase_ = Phase::step;
}

void RayMarch::feed(double f) {
  ++evaluations_;
  switch (phase_) {
    case Phase::first:
      t_ = param_;
      f_ = f;
      inside_ = f >= iso_;
      return plan_step();
    case Phase::step: return take_step(f);
    case Phase::refine: return take_refinement(f);
  }
}

void RayMarch::take_step(double fn) {
  const double next = param_;
  if ((fn >= iso_) != inside_) {
    RayHit hit;
    hit.entering = !inside_;
    if (any_hit_) {  // the bracketing step is the answer
      hit.t = next;
      hit.point = ray_->at(next);
      hit.normal = -ray_->direction;
      return finish(hit);
    }
    hit_ = hit;
    a_ = t_, b_ = next;
    a_inside_ = f_ >= iso_;
    ga_ = f_ - iso_, gb_ = fn - iso_;
    side_ = 0, iteration_ = 0;
    return plan_refine();
  }
  if (next >= hi_) return finish(std::nullopt);
  t_ = next;
  f_ = fn;
  plan_step();
}

// A root of F − iso in [a, b] to |b − a| ≤ tolerance: Illinois false position, bisecting every
// third step so that the bracket always shrinks; the answer is the secant point of the last bracket.
void RayMarch::plan_refine() {
  if (iteration_ < 200 && b_ - a_ > tolerance_) {
    double m = iteration_ % 3 == 2 || ga_ == gb_ ? 0.5 * (a_ + b_) : a_ + (b_ - a_) * ga_ / (ga_ - gb_);
    if (!(m > a_ && m < b_)) m = 0.5 * (a_ + b_);
    param_ = m;
    phase_ = Phase::refine;
    return;
  }
  // ga, gb may carry Illinois halvings; the secant point still lies in [a, b].
  const double m = ga_ == gb_ ? 0.5 * (a_ + b_) : a_ + (b_ - a_) * ga_ / (ga_ - gb_);
  param_ = std::clamp(m, a_, b_);
  hit_->t = param_;
  hit_->point = ray_->at(param_);
  need_ = Need::sample;
}

void RayMarch::take_refinement(double fm) {
  const double gm = fm - iso_;
  if ((fm >= iso_) == a_inside_) {
    a_ = param_;
    ga_ = gm;
    if (side_ < 0) gb_ *= 0.5;
    side_ = -1;
  } else {
    b_ = param_;
    gb_ = gm;
    if (side_ > 0) ga_ *= 0.5;
    side_ = 1;
  }
  ++iteration_;
  plan_refine();
}

void RayMarch::feed(const FieldSample& s) {
  ++evaluations_;
  const Vec3& g = s.gradient;
  const double len = g.norm();
  hit_->normal = len > 0 && std::isfinite(len) ? Vec3(-g / len) : Vec3(-ray_->direction);
  need_ = Need::done;
}

std::optional<RayHit> SurfaceIntersector::intersect(const Ray& ray, double t_max, const IntersectOptions& options) const {
  const Impl& im = *impl_;
  const Field& field = *im.field;
  double lo = options.t_min, hi = t_max;
  if (!clip_box(field.bounds(), ray, lo, hi)) return std::nullopt;
  thread_local SpanScratch scratch;
  thread_local std::vector<Span> spans;
  spans.clear();
  if (!build_spans(im, im.all, ray, lo, hi, scratch, spans)) return std::nullopt;
  RayMarch march;
  march.start(im, ray, lo, hi, spans, options.any_hit);
  while (march.need() == RayMarch::Need::value) march.feed(field.value(march.point()));
  if (march.need() == RayMarch::Need::sample) march.feed(field.sample(march.point()));
  if (options.evaluations) *options.evaluations += march.evaluations();
  return march.hit();
}

}  // namespace blobtex

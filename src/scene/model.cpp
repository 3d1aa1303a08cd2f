// The `model` tree: primitives, operators, their transforms, supports and textures, and the
// per-method checks that every primitive ends up with what its texturing method needs.
#include "scene/readers.hpp"

#include <algorithm>

namespace blobtex::scene_detail {

namespace {

const std::vector<std::string_view> kPrimitiveKinds = {"point", "segment", "polyline", "ring"};
const std::vector<std::string_view> kOperatorKinds = {"blend", "union", "intersection", "difference", "ricci"};
const std::vector<std::string_view> kAllKinds = {"point", "segment",      "polyline",   "ring", "blend",
                                                 "union", "intersection", "difference", "ricci"};
const std::vector<std::string_view> kPrimitiveOnly = {"kernel", "weight", "blobbiness"};

PointSkeleton read_point(const Value& value) {
  const Object o = value.object({"center", "radius"});
  return {o.required("center").vec3(), o.required("radius").positive()};
}

SegmentSkeleton read_segment(const Value& value) {
  const Object o = value.object({"a", "b", "radius", "radius_b"});
  SegmentSkeleton s;
  s.a = o.required("a").vec3();
  s.b = o.required("b").vec3();  // a == b is allowed: the segment is then a point
  s.radius = o.required("radius").positive();
  s.radius_b = s.radius;
  if (auto v = o.find("radius_b")) s.radius_b = v->positive();
  return s;
}

PolylineSkeleton read_polyline(const Value& value) {
  const Object o = value.object({"points", "radii"});
  PolylineSkeleton p;
  for (const Value& point : o.required("points").elements(2)) p.points.push_back(point.vec3());
  const Value radii = o.required("radii");
  if (radii.is_number()) {
    p.radii.assign(p.points.size(), radii.positive());
  } else if (radii.is_array()) {
    if (radii.raw().size() != p.points.size())
      radii.fail("must have one radius per point (" + std::to_string(p.points.size()) + "), got " +
                 std::to_string(radii.raw().size()));
    for (const Value& r : radii.elements()) p.radii.push_back(r.positive());
  } else {
    radii.fail("must be a positive number or an array of them, one per point, got " + describe(radii.raw()));
  }
  return p;
}

RingSkeleton read_ring(const Value& value) {
  const Object o = value.object({"center", "normal", "major", "radius"});
  RingSkeleton r;
  r.center = o.required("center").vec3();
  r.normal = o.required("normal").direction();
  r.major = o.required("major").positive();
  r.radius = o.required("radius").positive();
  return r;
}

Skeleton read_skeleton(std::string_view kind, const Value& value) {
  if (kind == "point") return read_point(value);
  if (kind == "segment") return read_segment(value);
  if (kind == "polyline") return read_polyline(value);
  return read_ring(value);
}

NodeKind operator_kind(std::string_view kind) {
  if (kind == "blend") return NodeKind::blend;
  if (kind == "union") return NodeKind::union_;
  if (kind == "intersection") return NodeKind::intersection;
  if (kind == "difference") return NodeKind::difference;
  return NodeKind::ricci;
}

// A primitive's keyed weights: none unless some key gives one; a key without takes the
// primitive's own `weight`.
std::vector<WeightKey> weight_keys(const Node& node, const std::vector<std::optional<double>>& given) {
  std::vector<WeightKey> out;
  if (std::none_of(given.begin(), given.end(), [](const auto& w) { return w.has_value(); })) return out;
  for (std::size_t k = 0; k < given.size(); ++k)
    out.push_back({node.transform.keys[k].time, given[k].value_or(node.primitive.weight)});
  return out;
}

class ModelReader {
 public:
  explicit ModelReader(const ModelContext& context) : context_(context) {}

  // `depth`: 1 for the root. Supports/textures inherited from ancestors drive the color-blend check.
  Node read(const Value& value, int depth, bool inherited_support, bool inherited_texture) const {
    if (!value.is_object())
      value.fail("must be an object naming a node kind (one of " + quoted_list(kAllKinds) + "), got " +
                 describe(value.raw()));
    std::vector<std::string_view> allowed = kAllKinds;
    for (std::string_view k : {"name", "transform", "keys", "support", "texture"}) allowed.push_back(k);
    for (std::string_view k : kPrimitiveOnly) allowed.push_back(k);
    const Object o(value, allowed);

    const auto kinds = o.present(kAllKinds);
    if (kinds.empty()) o.fail("a node needs one of " + quoted_list(kAllKinds));
    if (kinds.size() > 1)
      o.find(kinds[1])->fail("a node has one kind; \"" + std::string(kinds[1]) + "\" cannot be combined with \"" +
                             std::string(kinds[0]) + "\"");
    const std::string_view kind = kinds[0];
    const bool primitive = std::find(kPrimitiveKinds.begin(), kPrimitiveKinds.end(), kind) != kPrimitiveKinds.end();

    Node node;
    node.pointer = value.pointer();
    if (auto v = o.find("name")) node.name = v->string();
    std::vector<std::optional<double>> key_weights;
    node.transform = read_placement(o, primitive ? &key_weights : nullptr);
    if (auto v = o.find("support")) {
      node.support = read_support(*v);
      check_common_support(node, *v);
    }
    if (auto v = o.find("texture")) {
      node.texture = read_texture_name(*v, *context_.textures);
      if (context_.method == Method::transform_blend && *node.texture != context_.common_texture)
        v->fail(common_message(node.pointer) + " texture \"" + *node.texture + "\"");
    }
    const bool has_support = inherited_support || node.support.has_value();
    const bool has_texture = inherited_texture || node.texture.has_value();

    if (primitive) {
      node.kind = NodeKind::primitive;
      node.primitive.skeleton = read_skeleton(kind, *o.find(kind));
      if (auto v = o.find("kernel"))
        node.primitive.kernel =
            v->choice<Kernel>({{"wyvill", Kernel::wyvill}, {"metaball", Kernel::metaball}, {"blinn", Kernel::blinn}});
      if (auto v = o.find("weight")) {
        // The gradient scales with the weight and the tracer squares it: from ~1e150 that
        // overflowed and every particle was lost, with exit 0; 1e12 leaves room for small radii.
        node.primitive.weight = v->positive();
        if (node.primitive.weight > SceneLimits::max_extent)
          v->fail("must be at most 1e+12, got " + describe(v->raw()));
      }
      node.primitive.weight_keys = weight_keys(node, key_weights);
      if (auto v = o.find("blobbiness")) node.primitive.blobbiness = v->positive();
      check_color_blend(o, has_support, has_texture);
      return node;
    }

    for (std::string_view k : kPrimitiveOnly)
      if (auto v = o.find(k))
        v->fail("only primitives have \"" + std::string(k) + "\"; this node is a \"" + std::string(kind) + "\"");
    node.kind = operator_kind(kind);
    const Value body = *o.find(kind);
    Value list = body;
    if (node.kind == NodeKind::ricci) {
      if (!body.is_object())  // unlike the other operators' lists: say the form
        body.fail("must be an object {\"n\": …, \"children\": [...]} (n, the exponent, defaults to 2), got " +
                  describe(body.raw()));
      const Object r = body.object({"n", "children"});
      if (auto n = r.find("n")) {
        node.ricci_n = n->positive();
        // (Σ Fₖⁿ)^(1/n) reaches count^(1/n) times the largest Fₖ: for n → 0 that overflows.
        if (node.ricci_n < 0.05) n->fail("must be at least 0.05, got " + describe(n->raw()));
      }
      list = r.required("children");
    }
    const std::vector<Value> children = list.elements(1);
    // Refuse depth before recursing, so that no input can exhaust the stack.
    if (depth + 1 > SceneLimits::max_depth)
      children.front().fail("the model is nested deeper than " + std::to_string(SceneLimits::max_depth) + " levels");
    node.children.reserve(children.size());
    for (const Value& child : children) node.children.push_back(read(child, depth + 1, has_support, has_texture));
    return node;
  }

 private:
  static std::string common_message(const std::string& pointer) {
    return "transform-blend needs one common support and texture (those of /texturing); " + pointer + " has its own";
  }

  // transform-blend: a node may only repeat texturing's support exactly.
  void check_common_support(const Node& node, const Value& support) const {
    if (context_.method != Method::transform_blend) return;
    if (!context_.common_support || support.raw() != *context_.common_support)
      support.fail(common_message(node.pointer) + " support");
  }

  void check_color_blend(const Object& o, bool has_support, bool has_texture) const {
    if (context_.method != Method::color_blend) return;
    if (!has_support)
      o.fail("color-blend needs a support for every primitive: this one has none, nor has an ancestor or /texturing");
    if (!has_texture)
      o.fail("color-blend needs a texture for every primitive: this one has none, nor has an ancestor or /texturing");
  }

  const ModelContext& context_;
};

}  // namespace

Node read_model(const Value& value, const ModelContext& context) {
  const bool common_support = context.common_support != nullptr;
  const bool common_texture = context.common_texture.has_value();
  return ModelReader(context).read(value, 1, common_support, common_texture);
}

}  // namespace blobtex::scene_detail

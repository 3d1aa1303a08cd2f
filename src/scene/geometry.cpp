// Transforms, keyframes and support surfaces of the scene file.
#include "scene/readers.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

namespace blobtex::scene_detail {

namespace {

constexpr double kSingular = 1e-12;  // |det| of a linear part below this: singular

Mat4 read_matrix(const Value& value) {
  if (!value.is_array() || value.raw().size() != 4)
    value.fail("must be a 4×4 matrix: an array of 4 rows of 4 numbers, got " + describe(value.raw()));
  Mat4 m;
  for (int r = 0; r < 4; ++r) {
    const Value row = value.element(r);
    if (!row.is_array() || row.raw().size() != 4) row.fail("must be a row of 4 numbers, got " + describe(row.raw()));
    for (int c = 0; c < 4; ++c) m(r, c) = row.element(c).number();
  }
  if (m(3, 0) != 0 || m(3, 1) != 0 || m(3, 2) != 0 || m(3, 3) != 1)
    value.element(3).fail("the last row of an affine matrix must be [0, 0, 0, 1], got " + describe(value.raw()[3]));
  return m;
}

void check_regular(const Value& where, double det) {
  if (!(std::abs(det) >= kSingular))
    where.fail("singular transform: the determinant of its linear part is " + format_number(det) +
               " (|det| must be at least 1e-12)");
}

}  // namespace

TransformSpec read_transform(const Value& value, bool keyframe, double* time, bool weighted) {
  if (keyframe && value.is_object() && value.raw().contains("matrix"))
    Value(value.source(), value.raw().at("matrix"), value.pointer() + "/matrix")
        .fail("a matrix cannot be keyed; use translate, rotate or quaternion, scale and pivot");
  std::vector<std::string_view> allowed = {"translate", "rotate", "quaternion", "scale", "pivot"};
  if (keyframe) allowed.push_back("time");
  if (keyframe && weighted) allowed.push_back("weight");  // read by read_placement
  else allowed.push_back("matrix");
  const Object o = value.object(allowed);
  o.exclusive("matrix", {"translate", "rotate", "quaternion", "scale", "pivot"});
  o.exclusive("quaternion", {"rotate"});

  TransformSpec spec;
  if (keyframe) *time = o.required("time").number();
  if (auto m = o.find("matrix")) {
    spec.matrix = read_matrix(*m);
    check_regular(*m, spec.matrix->topLeftCorner<3, 3>().determinant());
    return spec;
  }
  if (auto v = o.find("translate")) spec.translate = v->vec3();
  if (auto v = o.find("pivot")) spec.pivot = v->vec3();
  if (auto v = o.find("rotate")) {
    const Object r = v->object({"axis", "degrees"});
    const Vec3 axis = r.required("axis").direction();
    const double degrees = r.required("degrees").number();
    spec.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(degrees * std::numbers::pi / 180, axis));
  }
  if (auto v = o.find("quaternion")) {
    if (!v->is_array() || v->raw().size() != 4)
      v->fail("must be a quaternion [w, x, y, z], got " + describe(v->raw()));
    Eigen::Quaterniond q(v->element(0).number(), v->element(1).number(), v->element(2).number(),
                         v->element(3).number());
    const double n = q.norm();
    if (!(n > 1e-12) || !std::isfinite(n)) v->fail("must be a non-zero quaternion, got " + describe(v->raw()));
    q.coeffs() /= n;
    spec.rotation = q;
  }
  if (auto v = o.find("scale")) {
    if (v->is_number()) spec.scale = Vec3::Constant(v->nonzero());
    else if (v->is_array() && v->raw().size() == 3)
      spec.scale = {v->element(0).nonzero(), v->element(1).nonzero(), v->element(2).nonzero()};
    else v->fail("must be a number or an array of 3 numbers, got " + describe(v->raw()));
    check_regular(*v, spec.scale.prod());
  }
  return spec;
}

AnimatedTransform read_placement(const Object& owner, std::vector<std::optional<double>>* weights) {
  owner.exclusive("keys", {"transform"});
  AnimatedTransform placement;
  if (auto v = owner.find("transform")) placement.fixed = read_transform(*v);
  if (auto v = owner.find("keys")) {
    std::vector<Value> keys = v->elements(1);
    for (const Value& k : keys) {
      Keyframe key;
      key.transform = read_transform(k, true, &key.time, weights != nullptr);
      if (weights) {
        std::optional<double>& w = weights->emplace_back();
        if (k.raw().contains("weight")) {
          const Value weight(k.source(), k.raw().at("weight"), k.pointer() + "/weight");
          w = weight.non_negative();
          if (*w > SceneLimits::max_extent) weight.fail("must be at most 1e+12, got " + format_number(*w));
        }
      }
      if (!placement.keys.empty() && !(key.time > placement.keys.back().time))
        Value(k.source(), k.raw().at("time"), k.pointer() + "/time")
            .fail("key times must be strictly increasing, got " + format_number(key.time) + " after " +
                  format_number(placement.keys.back().time));
      // Scale is interpolated linearly: a component that changes sign passes through 0 between
      // the keys, where the transform is singular (a support's (u,v) would be NaN).
      if (!placement.keys.empty()) {
        const Vec3 before = placement.keys.back().transform.scale, after = key.transform.scale;
        for (int c = 0; c < 3; ++c)
          if (before[c] * after[c] < 0)
            Value(k.source(), k.raw().contains("scale") ? k.raw().at("scale") : k.raw(),
                  k.pointer() + (k.raw().contains("scale") ? "/scale" : ""))
                .fail("a scale component changes sign from the previous key (" + format_number(before[c]) + " to " +
                      format_number(after[c]) + "), so it would pass through 0, a singular transform, in between");
      }
      placement.keys.push_back(key);
    }
  }
  return placement;
}

namespace {

// A cylinder's height and a plane's extent divide coordinates (within SceneLimits::max_extent)
// into (u,v): at least its reciprocal keeps (u,v) finite as floats in exported meshes.
double at_least_reciprocal_extent(const Value& value) {
  const double d = value.positive();
  if (!(d >= 1 / SceneLimits::max_extent)) value.fail("must be at least 1e-12, got " + describe(value.raw()));
  return d;
}

SphereShape read_sphere(const Value& value) {
  const Object o = value.object({"center", "radius"});
  return {o.required("center").vec3(), o.required("radius").positive()};
}

CylinderShape read_cylinder(const Value& value) {
  const Object o = value.object({"center", "axis", "radius", "height"});
  CylinderShape c;
  c.center = o.required("center").vec3();
  c.axis = o.required("axis").direction();
  c.radius = o.required("radius").positive();
  c.height = at_least_reciprocal_extent(o.required("height"));
  return c;
}

PlaneShape read_plane(const Value& value) {
  const Object o = value.object({"point", "normal", "u_axis", "extent"});
  PlaneShape p;
  p.point = o.required("point").vec3();
  p.normal = o.required("normal").direction();
  if (auto v = o.find("u_axis")) {
    const Vec3 u = v->direction();
    const Vec3 in_plane = u - u.dot(p.normal) * p.normal;  // orthogonalized against the normal
    if (in_plane.norm() < 1e-9) v->fail("must not be parallel to the normal, got " + describe(v->raw()));
    p.u_axis = in_plane.normalized();
  }
  const Value extent = o.required("extent");
  if (extent.is_number()) p.extent = Vec2::Constant(at_least_reciprocal_extent(extent));
  else if (extent.is_array() && extent.raw().size() == 2)
    p.extent = {at_least_reciprocal_extent(extent.element(0)), at_least_reciprocal_extent(extent.element(1))};
  else extent.fail("must be a positive number or an array of 2 positive numbers, got " + describe(extent.raw()));
  return p;
}

// A torus's tube must not reach its axis: beyond it the surface overlaps itself, and neither
// its inside nor its (u,v) would be one-to-one.
TorusShape read_torus(const Value& value) {
  const Object o = value.object({"center", "axis", "major", "minor"});
  TorusShape t;
  t.center = o.required("center").vec3();
  t.axis = o.required("axis").direction();
  t.major = o.required("major").positive();
  const Value minor = o.required("minor");
  t.minor = minor.positive();
  if (!(t.minor < t.major))
    minor.fail("must be less than \"major\" (" + describe(o.required("major").raw()) + "), got " + describe(minor.raw()));
  return t;
}

// A capsule's ends must differ: its axis is their direction.
CapsuleShape read_capsule(const Value& value) {
  const Object o = value.object({"a", "b", "radius"});
  CapsuleShape c;
  c.a = o.required("a").vec3();
  const Value b = o.required("b");
  c.b = b.vec3();
  if (!((c.b - c.a).norm() > 1e-12 * std::max(1.0, c.a.norm())))
    b.fail("must differ from \"a\" (the axis runs from a to b; for a capsule of no length use a sphere), got " +
           describe(b.raw()));
  c.radius = o.required("radius").positive();
  return c;
}

}  // namespace

SupportSpec read_support(const Value& value) {
  const Object o = value.object({"sphere", "cylinder", "plane", "torus", "capsule", "transform", "keys"});
  const auto shapes = o.present({"sphere", "cylinder", "plane", "torus", "capsule"});
  if (shapes.empty()) o.fail("a support needs one of \"sphere\", \"cylinder\", \"plane\", \"torus\", \"capsule\"");
  if (shapes.size() > 1)
    o.find(shapes[1])->fail("a support has one shape; \"" + std::string(shapes[1]) + "\" cannot be combined with \"" +
                            std::string(shapes[0]) + "\"");
  SupportSpec spec;
  const Value shape = *o.find(shapes[0]);
  if (shapes[0] == "sphere") spec.shape = read_sphere(shape);
  else if (shapes[0] == "cylinder") spec.shape = read_cylinder(shape);
  else if (shapes[0] == "torus") spec.shape = read_torus(shape);
  else if (shapes[0] == "capsule") spec.shape = read_capsule(shape);
  else spec.shape = read_plane(shape);
  spec.transform = read_placement(o);
  return spec;
}

}  // namespace blobtex::scene_detail

// Support surfaces T (paper §3): simple shapes with an implicit test and a parametric (u,v).
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/transform.hpp"

#include <optional>
#include <variant>

namespace blobtex {

// Sphere: u = atan2(y,x)/2π + 0.5, v = acos(z/r)/π in its frame (z is the pole axis).
struct SphereShape {
  Vec3 center = Vec3::Zero();
  double radius = 1;
};

// Cylinder about an axis through `center`: u = atan2(y,x)/2π + 0.5, v = z/height + 0.5.
// Treated as infinite for crossing tests.
struct CylinderShape {
  Vec3 center = Vec3::Zero();
  Vec3 axis = Vec3::UnitZ();  // unit
  double radius = 1;
  double height = 1;
};

// Plane through `point`; inside is the half-space behind `normal`. (u,v) = in-plane coords / extent.
struct PlaneShape {
  Vec3 point = Vec3::Zero();
  Vec3 normal = Vec3::UnitZ();  // unit
  std::optional<Vec3> u_axis;   // in-plane u direction; default: the frame's x (DESIGN §2)
  Vec2 extent = Vec2::Ones();
};

// Torus about an axis through `center`: the tube of radius `minor` around the circle of radius
// `major` in the plane through `center` normal to `axis` (0 < minor < major). With ρ the
// distance from the axis and z the height along it (in its frame, as the cylinder's):
// u = atan2(y,x)/2π + 0.5 around the axis, v = atan2(z, ρ − major)/2π + 0.5 around the tube
// (0.5 on the outer equator, the seam v = 0 ≡ 1 on the inner one). Not in the paper: the
// support for ring-like (genus-1) surfaces, which a sphere or cylinder maps with a fault.
struct TorusShape {
  Vec3 center = Vec3::Zero();
  Vec3 axis = Vec3::UnitZ();  // unit
  double major = 1;
  double minor = 0.25;
};

// Capsule: the points within `radius` of the segment from `a` to `b` (a ≠ b), a cylinder with
// hemispherical caps. In its frame (origin at the segment's middle, z along b − a, half its
// length h), u = atan2(y,x)/2π + 0.5 around the axis as the cylinder's, and v is the arc length
// along a meridian from the tip beyond a, over the side, to the tip beyond b, over its whole
// length πr + 2h: 0 and 1 are poles, as the sphere's. g_T is its exact signed distance. Not in
// the paper: the support for a segment's limb, which its own field maps onto it exactly, caps
// included (a cylinder inside the limb sends a cap's particles far along its axis).
struct CapsuleShape {
  Vec3 a = Vec3(0, 0, -0.5);
  Vec3 b = Vec3(0, 0, 0.5);
  double radius = 0.25;
};

using SupportShape = std::variant<SphereShape, CylinderShape, PlaneShape, TorusShape, CapsuleShape>;

// A support as written in the scene: a shape plus its own (possibly keyed) transform.
struct SupportSpec {
  SupportShape shape;
  AnimatedTransform transform;
};

// The rotation whose columns are the frame axes of a cylinder axis or plane normal: the
// shortest-arc rotation taking +z to `axis` (normalized here). For −z, and axes within 1e-12 of
// it, a half-turn about x: diag(1, −1, −1). A zero or non-finite axis gives the identity.
Mat3 frame_for_axis(const Vec3& axis);

// A support surface placed in world space at one instant.
// `placement` maps the shape's scene coordinates to world (support transform, node transforms,
// or a blended M_c). Inside the shape's canonical frame (origin at the centre, pole/axis along z)
// g_T is a signed distance; in world it is that distance at the mapped-back point.
//
// Canonical frames: sphere — origin at `center`, the scene axes; cylinder and torus — origin at
// `center`, axes = columns of frame_for_axis(axis); plane — origin at `point`, z = normal,
// x = u_axis (projected into the plane) or the frame's x, y = z × x.
// Units: implicit() is measured in the shape's own units, i.e. the placement's scale is divided
// out, so implicit(placement·p) equals the unplaced shape's value at p. For a similarity with
// scale s the world signed distance is s·implicit(x) (placement_scale() gives s).
// Cheap to construct (no allocation), so a per-particle blended M_c can build one. A singular
// placement gives non-finite results: callers check |det| first (DESIGN §2, collapsed blends).
class SupportSurface {
 public:
  SupportSurface(const SupportShape& shape, const Affine& placement = Affine::Identity());

  double implicit(const Vec3& x) const;                  // g_T(x): < 0 inside, 0 on T, > 0 outside
  // g_T at many points into out[0 … n), the same bits as implicit() one by one: independent
  // points overlap their square roots (the batch tracer's step ends).
  void implicit(const PointArrays& points, double* out) const;
  bool inside(const Vec3& x) const { return implicit(x) < 0; }
  // The least t > 0 at which the line x + t·d crosses T (implicit() changes sign), or +∞; a
  // line that only touches T does not cross it. (The torus's: its quartic's monotone pieces,
  // bisected to the last bit.)
  double line_crossing(const Vec3& x, const Vec3& d) const;
  // Nearest point of T (exact without shear/non-uniform scale). Degenerate cases: the sphere's
  // centre gives the +z pole, a point on the cylinder's axis gives the +x side, a point on the
  // torus's axis its +x side, a point on its core circle the tube's outer side, a point on the
  // capsule's segment the +x side.
  Vec3 closest_point(const Vec3& x) const;
  // m of the electric model (paper §3.2): the centre (sphere), the nearest axis point (cylinder),
  // the nearest point of the core circle (torus) or of the segment (capsule).
  // A plane has no centre: m is the foot point of x pushed behind both the plane and x along
  // −normal (by max(extent) canonical units), so (x − m)/|x − m| is always the plane's normal.
  Vec3 center_point(const Vec3& x) const;
  // Parametric coordinates (DESIGN §2) of the point's canonical image; off T the point is
  // projected the natural way (radially for the sphere, onto the plane …). The plane is
  // uncentred: its `point` has uv (0,0), u = x/extent.x, v = y/extent.y. A sphere's centre
  // gives (0.5, 0).
  Vec2 uv(const Vec3& p) const;
  Vec3 to_canonical(const Vec3& x) const { return to_local_ * x; }    // world → canonical frame
  Vec3 from_canonical(const Vec3& x) const { return to_world_ * x; }  // canonical frame → world
  // Radius (sphere, cylinder), max extent (plane), major + minor (torus) or half length + radius
  // (capsule), in world units.
  double size() const { return size_; }
  double placement_scale() const { return scale_; }  // largest singular value of the placement
  // The smallest one: g_T is 1-Lipschitz in T's own units, so a point x lies at least
  // smallest_scale()·|implicit(x)| from T in world units.
  double smallest_scale() const { return smallest_scale_; }
  const SupportShape& shape() const { return shape_; }
  const Affine& canonical_to_world() const { return to_world_; }

 private:
  enum class Kind : unsigned char { sphere, cylinder, plane, torus, capsule };
  Vec3 torus_core(const Vec3& p) const;  // the core circle's point nearest p (canonical frame)
  Vec3 capsule_core(const Vec3& p) const;  // the segment's point nearest p (canonical frame)
  double capsule_v(const Vec3& p) const;   // v along the meridian (canonical frame)
  template <Kind K>
  double local_implicit(const Vec3& p) const;  // g_T at p (canonical frame) for kind K
  template <Kind K>
  void implicit_at(const PointArrays& points, double* out) const;
  SupportShape shape_;
  Affine to_world_;   // canonical frame → world
  Affine to_local_;   // world → canonical frame
  // The shape's parameters, cached so that the hot calls need no std::visit.
  Kind kind_ = Kind::sphere;
  double radius_ = 1;       // sphere, cylinder; the torus's minor radius
  double major_ = 1;        // torus; the capsule's half length h
  double inv_height_ = 1;   // cylinder
  Vec2 inv_extent_ = Vec2::Ones();  // plane
  double behind_ = 1;       // plane: how far center_point() lies behind (max extent)
  double scale_ = 1;
  double smallest_scale_ = 1;
  double size_ = 1;
};

}  // namespace blobtex

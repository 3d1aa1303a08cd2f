// Private: the flattened form of a model that Field evaluates.
#pragma once

#include "blobtex/field.hpp"

#include <vector>

namespace blobtex::detail {

enum class SkeletonKind { point, segment, polyline, ring };

// One primitive with its skeleton expressed in its local frame and world→local resolved.
struct CompiledPrimitive {
  SkeletonKind kind = SkeletonKind::point;
  Kernel kernel = Kernel::wyvill;
  double blobbiness = 3, weight = 1;
  Mat3 to_local_linear;          // p = L x + l
  Vec3 to_local_offset;
  Mat3 to_local_linear_t;        // Lᵀ, for gradients
  Affine to_world;               // M_i
  Aabb world_bounds;
  // Skeleton (local frame). point: a; segment: a, b, r, rb; ring: a = centre, b = normal, major.
  Vec3 a = Vec3::Zero(), b = Vec3::Zero();
  double r = 1, rb = 1, major = 0;
  std::vector<Vec3> points;      // polyline
  std::vector<double> radii;
  const Node* node = nullptr;

  double value(const Vec3& x) const;
  FieldSample sample(const Vec3& x) const;
};

// An operator node of the flattened tree; children are indices into the node array.
struct CompiledNode {
  NodeKind kind = NodeKind::primitive;
  int primitive = -1;            // for primitives
  std::vector<int> children;
  double n = 2;                  // ricci exponent
};

// Builds the primitive from a node and its accumulated local→world transform.
CompiledPrimitive compile_primitive(const Node& node, const Affine& to_world);

}  // namespace blobtex::detail

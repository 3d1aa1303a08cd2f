// The implicit model as data (DESIGN §3): a tree of primitives and operators with transforms.
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/support.hpp"
#include "blobtex/transform.hpp"

#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace blobtex {

// Density kernels k(q), q = distance / radius (DESIGN §2).
enum class Kernel { wyvill, metaball, blinn };

struct PointSkeleton {
  Vec3 center = Vec3::Zero();
  double radius = 1;
};
// A segment a–b; the radius runs from `radius` at a to `radius_b` at b (equal: no taper).
struct SegmentSkeleton {
  Vec3 a = Vec3::Zero(), b = Vec3::UnitX();
  double radius = 1, radius_b = 1;
};
// A generalized cylinder along a polyline; radii[k] at points[k], interpolated along each segment.
struct PolylineSkeleton {
  std::vector<Vec3> points;
  std::vector<double> radii;
};
// A circle of radius `major` about `center` in the plane of `normal`; `radius` is the tube's.
struct RingSkeleton {
  Vec3 center = Vec3::Zero();
  Vec3 normal = Vec3::UnitZ();  // unit
  double major = 1, radius = 0.25;
};

using Skeleton = std::variant<PointSkeleton, SegmentSkeleton, PolylineSkeleton, RingSkeleton>;

// A primitive's weight at a time (a `weight` in its node's keys).
struct WeightKey {
  double time = 0, weight = 1;
};

// A skeletal primitive: density weight · k(d(x)/R) in its local frame.
struct Primitive {
  Skeleton skeleton;
  Kernel kernel = Kernel::wyvill;
  double blobbiness = 3;  // b of the blinn kernel
  double weight = 1;
  // The weight over time instead (empty: `weight`), times strictly increasing: linear between
  // keys, the first and last held outside, so a part can fade in from 0 or out to 0.
  std::vector<WeightKey> weight_keys;

  // The weight at time t.
  double weight_at(double t) const;
};

enum class NodeKind { primitive, blend, union_, intersection, difference, ricci };

// A node of the tree. Operators have children; primitives have `primitive`.
// `transform` maps the node's local frame into its parent's; it applies to the whole subtree.
struct Node {
  NodeKind kind = NodeKind::primitive;
  std::string name;
  std::string pointer;  // JSON pointer of the node in its scene file, for messages
  AnimatedTransform transform;
  Primitive primitive;
  std::vector<Node> children;
  double ricci_n = 2;                 // exponent of `ricci`
  std::optional<SupportSpec> support; // in the node's local frame
  std::optional<std::string> texture; // name in Scene::textures
};

// Primitives of a tree in depth-first file order (the numbering `stats` uses).
std::vector<const Node*> primitives_depth_first(const Node& root);

// The first node (depth-first) with this name, or nullptr.
const Node* find_node(const Node& root, const std::string& name);

// A node's transform to world at time t (its own times every ancestor's); identity if absent.
Affine node_to_world(const Node& root, const Node* node, double time);

}  // namespace blobtex

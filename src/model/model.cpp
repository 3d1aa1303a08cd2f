#include "blobtex/model.hpp"

#include <algorithm>

namespace blobtex {

namespace {
void collect(const Node& node, std::vector<const Node*>& out) {
  if (node.kind == NodeKind::primitive) {
    out.push_back(&node);
    return;
  }
  for (const Node& child : node.children) collect(child, out);
}
}  // namespace

std::vector<const Node*> primitives_depth_first(const Node& root) {
  std::vector<const Node*> out;
  collect(root, out);
  return out;
}

double Primitive::weight_at(double t) const {
  if (weight_keys.empty()) return weight;
  if (t <= weight_keys.front().time) return weight_keys.front().weight;
  if (t >= weight_keys.back().time) return weight_keys.back().weight;
  const auto next = std::upper_bound(weight_keys.begin(), weight_keys.end(), t,
                                     [](double x, const WeightKey& k) { return x < k.time; });
  const WeightKey& a = *(next - 1);
  const WeightKey& b = *next;
  const double s = (t - a.time) / (b.time - a.time);
  return a.weight + s * (b.weight - a.weight);
}

const Node* find_node(const Node& root, const std::string& name) {
  if (root.name == name) return &root;
  for (const Node& child : root.children)
    if (const Node* hit = find_node(child, name)) return hit;
  return nullptr;
}

namespace {
bool world_of(const Node& node, const Node* target, const Affine& parent, double time, Affine& out) {
  const Affine world = parent * node.transform.at(time);
  if (&node == target) {
    out = world;
    return true;
  }
  for (const Node& child : node.children)
    if (world_of(child, target, world, time, out)) return true;
  return false;
}
}  // namespace

Affine node_to_world(const Node& root, const Node* node, double time) {
  Affine out = Affine::Identity();
  if (node) world_of(root, node, Affine::Identity(), time, out);
  return out;
}

}  // namespace blobtex

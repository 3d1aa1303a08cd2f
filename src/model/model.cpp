#include "blobtex/model.hpp"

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

}  // namespace blobtex

// Small builders for models in tests: primitives, operators, and a seeded random source.
#pragma once

#include "blobtex/model.hpp"

#include <random>
#include <utility>
#include <vector>

namespace blobtex::test_models {

// A primitive node with the given skeleton and kernel (weight 1, no transform).
inline Node primitive(Skeleton skeleton, Kernel kernel = Kernel::wyvill) {
  Node n;
  n.kind = NodeKind::primitive;
  n.primitive.skeleton = std::move(skeleton);
  n.primitive.kernel = kernel;
  return n;
}

// An operator node over the children (ricci_n for ricci).
inline Node op(NodeKind kind, std::vector<Node> children, double ricci_n = 2) {
  Node n;
  n.kind = kind;
  n.children = std::move(children);
  n.ricci_n = ricci_n;
  return n;
}

// Seeded uniform numbers, so that random scenes are the same on every run.
struct Rng {
  std::mt19937 gen;
  explicit Rng(unsigned seed) : gen(seed) {}
  double operator()(double lo = -1, double hi = 1) { return std::uniform_real_distribution<double>(lo, hi)(gen); }
  int pick(int n) { return std::uniform_int_distribution<int>(0, n - 1)(gen); }
  Vec3 vec(double s = 1) { return Vec3((*this)(-s, s), (*this)(-s, s), (*this)(-s, s)); }
};

}  // namespace blobtex::test_models

// The composite field F_c, its gradient and the contributions α_i (DESIGN §2), at one time.
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/model.hpp"

#include <memory>
#include <span>
#include <vector>

namespace blobtex {

// A field value and its gradient at one point.
struct FieldSample {
  double value = 0;
  Vec3 gradient = Vec3::Zero();
};

// The kernel k(q) and dk/dq (DESIGN §2).
double kernel_value(Kernel kernel, double q, double blobbiness = 3);
double kernel_derivative(Kernel kernel, double q, double blobbiness = 3);
// The q beyond which k(q) = 0 (1, or the blinn truncation point).
double kernel_reach(Kernel kernel, double blobbiness = 3);

// The model compiled for evaluation at one time: world transforms resolved, tree flattened.
// The evaluator is read-only after construction and safe to use from many threads.
// It keeps pointers to the model's nodes: the model must outlive the field.
class Field {
 public:
  Field(const Node& model, double iso, double time = 0);
  ~Field();
  Field(Field&&) noexcept;
  Field& operator=(Field&&) noexcept;

  double iso() const { return iso_; }
  int primitive_count() const;

  double value(const Vec3& x) const;                       // F_c(x)
  FieldSample sample(const Vec3& x) const;                 // F_c and ∇F_c (analytic)
  // α_i(x) for every primitive (depth-first order): non-negative, summing to 1.
  void contributions(const Vec3& x, std::span<double> alpha) const;
  std::vector<double> contributions(const Vec3& x) const;

  FieldSample primitive_sample(int i, const Vec3& x) const;  // f_i and ∇f_i in world space
  const Affine& primitive_to_world(int i) const;             // M_i: own transform times ancestors'
  const Node& primitive_node(int i) const;
  Aabb primitive_bounds(int i) const;                        // world box outside which f_i = 0
  // Box that contains every point where F_c ≥ iso (from the primitives' supports).
  Aabb bounds() const;

  // Which child decides each one-hot operator (union, intersection, difference) at x, indexed
  // by the field's internal node numbering; empty when the model has no such operator. A
  // particle holds these from its start point, so it stays on its own side of a crease instead
  // of chattering across the gradient's jump there (as α is held, DESIGN §2).
  std::vector<int> crease_choices(const Vec3& x) const;
  // F_c and ∇F_c with the one-hot operators' choices held as given by crease_choices.
  FieldSample sample(const Vec3& x, std::span<const int> choices) const;

  // Batch evaluation: out[k] = F_c(points[k]).
  void values(std::span<const Vec3> points, std::span<double> out) const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
  double iso_ = 0.5;
};

// Moves x onto the surface F_c = iso with a few Newton steps x ← x − (F−c)∇F/|∇F|².
Vec3 project_to_surface(const Field& field, const Vec3& x, int steps = 4);

}  // namespace blobtex

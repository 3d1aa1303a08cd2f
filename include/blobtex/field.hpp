// The composite field F_c, its gradient and the contributions α_i (DESIGN §2), at one time.
#pragma once

#include "blobtex/common.hpp"
#include "blobtex/model.hpp"

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

namespace blobtex {

// A field value and its gradient at one point.
struct FieldSample {
  double value = 0;
  Vec3 gradient = Vec3::Zero();
};

// Bounds of a field over a region: lo ≤ F(x) ≤ hi for every x in it (conservative).
struct ValueRange {
  double lo = 0, hi = 0;
};

// One x-row of a lattice to evaluate: samples [begin, end) (empty: skip the row).
struct LatticeRow {
  int begin = 0, end = 0;
};

class FieldWindow;

// Field samples as structure of arrays: F at value[k], ∇F at (gx[k], gy[k], gz[k]).
struct SampleArrays {
  double* value = nullptr;
  double* gx = nullptr;
  double* gy = nullptr;
  double* gz = nullptr;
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
  // A particle driven by f_i alone (color-blend's own field) holds a polyline's nearest piece
  // at its start, as crease_choices does for F_c: that piece's index, −1 for other primitives;
  // and f_i, ∇f_i of the held piece alone (piece < 0: primitive_sample).
  int primitive_piece(int i, const Vec3& x) const;
  FieldSample primitive_sample(int i, const Vec3& x, int piece) const;
  const Affine& primitive_to_world(int i) const;             // M_i: own transform times ancestors'
  const Node& primitive_node(int i) const;
  Aabb primitive_bounds(int i) const;                        // world box outside which f_i = 0
  // Box that contains every point where F_c ≥ iso (from the primitives' supports).
  Aabb bounds() const;
  // The largest t in [0, 1] such that no primitive's support (with `primitive` ≥ 0: that
  // primitive's) meets the segment from a to a + t(b − a): F_c (f_i) is constant there, with
  // ∇ = 0, so a particle crosses it in a straight line (the tracer's flat-space stride).
  // Supports: a point's ball, a segment's and a polyline's capsules, a ring's torus, else the
  // primitive's box; 0 when a lies in one.
  double flat_until(const Vec3& a, const Vec3& b, int primitive = -1) const;
  // The same for a particle that holds its crease choices (crease_choices; for an own
  // primitive, its piece): in a flat blend, or for an own polyline, a polyline's support is its
  // held piece's capsule alone, since the field it is driven by has only that piece. Elsewhere
  // the choices are not used (the answer above, which is sound: it avoids every support).
  double flat_until(const Vec3& a, const Vec3& b, int primitive, std::span<const int> choices) const;

  // Which child decides each one-hot operator (union, intersection, difference) at x, and
  // which piece of each polyline is nearest, indexed by the field's internal node numbering;
  // empty when the model has neither. A particle holds these from its start point, so it stays
  // on its own side of a crease instead of chattering across the gradient's jump there (as α
  // is held, DESIGN §2).
  std::vector<int> crease_choices(const Vec3& x) const;
  // Which sheet of S the point x is on, as a hash of the deciding child of each one-hot operator
  // (union, intersection, difference) on the path that decides F_c at x: two points whose
  // sheets differ lie on either side of a sharp crease. 0 for a model without such operators.
  std::uint64_t sheet(const Vec3& x) const;
  bool has_sheets() const;  // whether the model has such an operator (else sheet() is always 0)
  // F_c and ∇F_c with the one-hot operators' choices held as given by crease_choices.
  FieldSample sample(const Vec3& x, std::span<const int> choices) const;

  // Batch evaluation: out[k] = F_c(points[k]). Same bits as value(); points that lie close
  // together (rays, rows, particle batches) are evaluated many at a time, structure-of-arrays.
  void values(std::span<const Vec3> points, std::span<double> out) const;
  // Batch gradients: out[k] = sample(points[k]), same bits.
  void samples(std::span<const Vec3> points, std::span<FieldSample> out) const;
  // The same in structure-of-arrays form, for callers that hold their points so (the tracer's
  // lanes): the same bits, without the transposes in and out.
  void samples(PointArrays points, SampleArrays out) const;

  // Bounds of F_c over the box, composed through the operator tree from per-primitive
  // bounds of the kernel over the box. Conservative (padded for rounding): a box whose range
  // lies wholly above or below iso cannot hold the surface.
  ValueRange value_range(const Aabb& box) const;

  struct Impl;

 private:
  friend class FieldWindow;
  std::unique_ptr<Impl> impl_;
  double iso_ = 0.5;
};

// The field seen through a box: the primitives whose supports meet the box are gathered once,
// so that evaluations in it visit only those, many points at a time. Results are the same
// bits as the Field's own (outside the box it defers to the whole field). Reusable: reset()
// keeps the storage, so a thread can keep one window for many boxes. Not for concurrent use.
class FieldWindow {
 public:
  FieldWindow();
  ~FieldWindow();
  FieldWindow(FieldWindow&&) noexcept;
  FieldWindow& operator=(FieldWindow&&) noexcept;

  void reset(const Field& field, const Aabb& box);
  const Aabb& box() const { return box_; }
  int gathered() const { return static_cast<int>(prims_.size()); }  // primitives meeting the box

  // value_range of a box inside box() (only the gathered primitives are looked at).
  ValueRange value_range(const Aabb& box) const;
  // value_range of each box of a grid of boxes inside box(): box (a, b, c) spans
  // [xs[a], xs[a+1]] × [ys[b], ys[b+1]] × [zs[c], zs[c+1]] and goes to out[a + na·(b + nb·c)],
  // na = xs.size() − 1, nb = ys.size() − 1 (bounds of wyvill points computed per axis).
  void value_ranges(std::span<const double> xs, std::span<const double> ys, std::span<const double> zs,
                    std::span<ValueRange> out) const;
  double value(const Vec3& x) const;
  FieldSample sample(const Vec3& x) const;
  void values(std::span<const Vec3> points, std::span<double> out) const;
  void samples(std::span<const Vec3> points, std::span<FieldSample> out) const;
  // project_to_surface of every point, in place, many at a time (same steps, same bits).
  // With `tolerance` > 0 a point stops instead of taking a step shorter than that, which
  // leaves it within a few tolerances of where the remaining steps would have taken it.
  // `start` / `end`, when given (one per point), receive F and ∇F at each point's start and
  // at its final position. Returns the number of samples evaluated.
  long long project(std::span<Vec3> points, int steps, double tolerance = 0, std::span<FieldSample> start = {},
                    std::span<FieldSample> end = {}) const;
  // A lattice (coordinates ascending): out[i + nx·(j + ny·k)] = F_c(xs[i], ys[j], zs[k]),
  // nx, ny, nz the spans' sizes, for i in rows[j + ny·k]; other entries are left as they are.
  void values_lattice(std::span<const double> xs, std::span<const double> ys, std::span<const double> zs,
                      std::span<const LatticeRow> rows, std::span<double> out) const;

  struct Scratch;

 private:
  const Field* field_ = nullptr;
  Aabb box_;
  std::vector<int> prims_;  // gathered primitives, in index order
  std::unique_ptr<Scratch> scratch_;
};

// Moves x onto the surface F_c = iso with a few Newton steps x ← x − (F−c)∇F/|∇F|².
Vec3 project_to_surface(const Field& field, const Vec3& x, int steps = 4);

}  // namespace blobtex

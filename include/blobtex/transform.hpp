// Affine transforms of the scene (DESIGN §3) and their keyframe animation.
#pragma once

#include "blobtex/common.hpp"

#include <optional>
#include <vector>

namespace blobtex {

// One transform as written in the scene: x ↦ translate + pivot + R·S·(x − pivot), or a raw matrix.
struct TransformSpec {
  Vec3 translate = Vec3::Zero();
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // unit quaternion
  Vec3 scale = Vec3::Ones();
  Vec3 pivot = Vec3::Zero();
  std::optional<Mat4> matrix;  // when set, the other fields are unused (a matrix cannot be keyed)

  Affine to_affine() const;
};

// A keyframe: the transform a node has at `time`.
struct Keyframe {
  double time = 0;
  TransformSpec transform;
};

// A node's transform over time: either fixed or keyframed (times strictly increasing).
struct AnimatedTransform {
  TransformSpec fixed;
  std::vector<Keyframe> keys;  // empty: `fixed` applies at every time

  bool animated() const { return !keys.empty(); }
  // The transform at time t: keys interpolated (translation, pivot, scale linearly, rotation by
  // slerp on the shorter arc), holding the first and last key outside their range.
  TransformSpec spec_at(double t) const;
  Affine at(double t) const { return spec_at(t).to_affine(); }
};

// Interpolates two transform specs at s ∈ [0,1] (linear + slerp).
TransformSpec interpolate(const TransformSpec& a, const TransformSpec& b, double s);

}  // namespace blobtex

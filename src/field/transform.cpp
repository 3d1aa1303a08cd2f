#include "blobtex/transform.hpp"

#include <algorithm>

namespace blobtex {

Affine TransformSpec::to_affine() const {
  Affine a = Affine::Identity();
  if (matrix) {
    a.matrix() = *matrix;
    return a;
  }
  // x ↦ translate + pivot + R·S·(x − pivot)
  const Mat3 linear = rotation.normalized().toRotationMatrix() * scale.asDiagonal();
  a.linear() = linear;
  a.translation() = translate + pivot - linear * pivot;
  return a;
}

TransformSpec interpolate(const TransformSpec& a, const TransformSpec& b, double s) {
  TransformSpec r;
  r.translate = (1 - s) * a.translate + s * b.translate;
  r.pivot = (1 - s) * a.pivot + s * b.pivot;
  r.scale = (1 - s) * a.scale + s * b.scale;
  // Eigen's slerp follows the shorter arc (it flips the sign of a negative dot product).
  r.rotation = a.rotation.slerp(s, b.rotation).normalized();
  return r;
}

TransformSpec AnimatedTransform::spec_at(double t) const {
  if (keys.empty()) return fixed;
  if (!(t > keys.front().time)) return keys.front().transform;  // also NaN: upper_bound would give end()
  if (t >= keys.back().time) return keys.back().transform;
  auto next = std::upper_bound(keys.begin(), keys.end(), t,
                               [](double time, const Keyframe& k) { return time < k.time; });
  const Keyframe& k1 = *next;
  const Keyframe& k0 = *(next - 1);
  const double s = (t - k0.time) / (k1.time - k0.time);
  return interpolate(k0.transform, k1.transform, s);
}

}  // namespace blobtex

// Shared value types, errors and the progress/cancel convention of long operations.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <atomic>
#include <cstddef>
#include <functional>
#include <limits>
#include <utility>
#include <stdexcept>
#include <string>

namespace blobtex {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;
using Affine = Eigen::Affine3d;  // x ↦ A·x + b
using Color = Eigen::Vector3f;   // RGB in [0, 1], sRGB-encoded as stored in PNGs

// Points as structure of arrays: point k is (x[k], y[k], z[k]), k < n.
struct PointArrays {
  const double* x = nullptr;
  const double* y = nullptr;
  const double* z = nullptr;
  std::size_t n = 0;
};

// Axis-aligned box; empty when min > max on any axis.
struct Aabb {
  Vec3 min = Vec3::Constant(std::numeric_limits<double>::infinity());
  Vec3 max = Vec3::Constant(-std::numeric_limits<double>::infinity());

  bool empty() const { return (min.array() > max.array()).any(); }
  void extend(const Vec3& p) { min = min.cwiseMin(p); max = max.cwiseMax(p); }
  void extend(const Aabb& b) { min = min.cwiseMin(b.min); max = max.cwiseMax(b.max); }
  bool contains(const Vec3& p) const { return (p.array() >= min.array()).all() && (p.array() <= max.array()).all(); }
  bool overlaps(const Aabb& b) const { return (min.array() <= b.max.array()).all() && (b.min.array() <= max.array()).all(); }
  Aabb intersected(const Aabb& b) const { return {min.cwiseMax(b.min), max.cwiseMin(b.max)}; }
  Vec3 size() const { return max - min; }
  Vec3 center() const { return 0.5 * (min + max); }
  double diagonal() const { return empty() ? 0.0 : size().norm(); }
  // Narrows [lo, hi] to the parameters t at which origin + t·direction lies in the box (slabs);
  // false when nothing of it does. Shared by ray clipping and segment tests, so both round alike.
  bool clip(const Vec3& origin, const Vec3& direction, double& lo, double& hi) const {
    if (empty()) return false;
    for (int k = 0; k < 3; ++k) {
      const double o = origin[k], d = direction[k];
      if (d == 0) {
        if (o < min[k] || o > max[k]) return false;
        continue;
      }
      double a = (min[k] - o) / d, b = (max[k] - o) / d;
      if (a > b) std::swap(a, b);
      lo = a > lo ? a : lo;
      hi = b < hi ? b : hi;
    }
    return lo <= hi;
  }
};

// Bad input (scene file, arguments): the CLI prints what() and exits with code 2.
// what() is already complete, e.g. "arm.json: /model/blend/1/point/radius: must be positive, got -1".
struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// A failure while running (I/O error writing an output, …): exit code 1.
struct RunError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Thrown by a long operation when its cancel flag was raised.
struct Cancelled : std::runtime_error {
  Cancelled() : std::runtime_error("cancelled") {}
};

// Progress reporting and cancellation for long operations. Both parts are optional.
struct Progress {
  std::function<void(double fraction)> report;  // called with 0…1, from any thread
  const std::atomic<bool>* cancel = nullptr;    // raise to stop the operation (it throws Cancelled)

  void operator()(double fraction) const { if (report) report(fraction); }
  bool cancelled() const { return cancel && cancel->load(std::memory_order_relaxed); }
  void check() const { if (cancelled()) throw Cancelled(); }
};

}  // namespace blobtex

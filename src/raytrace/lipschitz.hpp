// Private to the ray tracer: slope bounds of one primitive along a ray.
#pragma once

#include "blobtex/raytrace.hpp"

#include <array>
#include <cmath>
#include <vector>

namespace blobtex::raytrace_detail {

// Bounds |d f_i(ray(t)) / dt| on a piece of a ray:
//   weight · max_{q ≥ q_min} |k'(q)| · Q · |L d|,
// Q bounding |∇q| in the local frame, L the world→local linear map, and q_min = (a lower bound
// on the local distance from the ray piece to the skeleton) / (the largest radius).
struct PrimBound {
  enum class Kind { point, chain, ring } kind = Kind::point;
  Aabb box;                       // world box outside which f_i = 0
  Mat3 to_local = Mat3::Identity();
  Vec3 offset = Vec3::Zero();     // local = to_local · world + offset
  double sigma = 1;               // largest singular value of to_local
  double scale = 1;               // weight · Q
  double r_max = 1;               // largest skeleton radius
  double reach = 1;               // q beyond which k = 0
  static constexpr int bins = 64;
  std::array<double, bins + 1> tail{};  // tail[j] = max |k'(q)| over q ≥ j/bins · reach (tail[bins] = 0)
  std::vector<Vec3> points;       // point: the centre; chain: the segment/polyline vertices (local)
  Vec3 center = Vec3::Zero(), normal = Vec3::UnitZ();  // ring (local)
  double major = 0;

  double global_bound() const { return scale * tail[0] * sigma; }
  // Bound on the piece t ∈ [a, b] of the ray.
  double ray_bound(const Ray& ray, double a, double b) const;
  // Lower bound on the local distance from the local segment p0–p1 to the skeleton.
  double distance_bound(const Vec3& p0, const Vec3& p1) const;
};

PrimBound make_prim_bound(const Field& field, int primitive);

// Distance between segments p0–p1 and q0–q1.
double segment_distance(const Vec3& p0, const Vec3& p1, const Vec3& q0, const Vec3& q1);

}  // namespace blobtex::raytrace_detail

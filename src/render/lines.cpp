// Overlay polylines (e.g. particle trajectories): near-clipped, projected, drawn as round-capped
// strokes on the sample grid, depth-tested against the surface with a relative bias.
#include "internal.hpp"

#include <algorithm>
#include <cmath>

namespace blobtex::render_detail {

namespace {

// Clips a camera-space segment to z ≥ z_near; false when nothing is left.
bool clip_segment(Vec3& a, Vec3& b, double z_near) {
  if (a.z() < z_near && b.z() < z_near) return false;
  if (a.z() < z_near) a = b + (z_near - b.z()) / (a.z() - b.z()) * (a - b);
  if (b.z() < z_near) b = a + (z_near - a.z()) / (b.z() - a.z()) * (b - a);
  a.z() = std::max(a.z(), z_near);
  b.z() = std::max(b.z(), z_near);
  return true;
}

}  // namespace

std::vector<ScreenSegment> prepare_segments(const Frame& f) {
  std::vector<ScreenSegment> out;
  for (const Polyline3& line : f.input->overlays) {
    const size_t n = line.points.size();
    const double half = std::max(0.5 * line.width, 0.5 / f.grid);  // never thinner than a sample
    for (size_t k = 0; k < n; ++k) {
      if (n > 1 && k + 1 == n) break;
      Vec3 a = f.view.to_camera(line.points[k]);
      Vec3 b = f.view.to_camera(line.points[n > 1 ? k + 1 : k]);
      if (!a.allFinite() || !b.allFinite() || !clip_segment(a, b, f.view.z_near)) continue;
      const Vec3 pa = f.view.camera_to_pixel(a), pb = f.view.camera_to_pixel(b);
      out.push_back({pa.x(), pa.y(), 1 / pa.z(), pb.x(), pb.y(), 1 / pb.z(), half, line.color, line.depth_test});
    }
  }
  return out;
}

Rect segment_bounds(const Frame& f, const ScreenSegment& s) {
  const double w = f.view.width, h = f.view.height;
  const double x0 = std::min(s.x0, s.x1) - s.half_width, x1 = std::max(s.x0, s.x1) + s.half_width;
  const double y0 = std::min(s.y0, s.y1) - s.half_width, y1 = std::max(s.y0, s.y1) + s.half_width;
  if (!std::isfinite(x0 + x1 + y0 + y1)) return {};
  Rect r;
  r.x0 = int(std::clamp(std::floor(x0), 0.0, w));
  r.y0 = int(std::clamp(std::floor(y0), 0.0, h));
  r.x1 = int(std::clamp(std::floor(x1) + 1, 0.0, w));
  r.y1 = int(std::clamp(std::floor(y1) + 1, 0.0, h));
  return r;
}

long long draw_segment(const Frame& f, const ScreenSegment& s, Tile& tile) {
  const Rect b = segment_bounds(f, s);
  const int g = tile.grid;
  const int sx0 = std::max(0, (b.x0 - tile.rect.x0) * g), sx1 = std::min(tile.sw, (b.x1 - tile.rect.x0) * g);
  const int sy0 = std::max(0, (b.y0 - tile.rect.y0) * g), sy1 = std::min(tile.sh, (b.y1 - tile.rect.y0) * g);
  const double dx = s.x1 - s.x0, dy = s.y1 - s.y0, len2 = dx * dx + dy * dy;
  const double r2 = s.half_width * s.half_width;
  long long written = 0;
  for (int sy = sy0; sy < sy1; ++sy) {
    const double py = tile.sample_y(sy);
    for (int sx = sx0; sx < sx1; ++sx) {
      const double px = tile.sample_x(sx);
      const double t = len2 > 0 ? std::clamp(((px - s.x0) * dx + (py - s.y0) * dy) / len2, 0.0, 1.0) : 0.0;
      const double ex = px - (s.x0 + t * dx), ey = py - (s.y0 + t * dy);
      if (ex * ex + ey * ey > r2) continue;
      const int at = sy * tile.sw + sx;
      // 1/z is affine along the projected segment.
      const double z = 1.0 / (s.q0 + t * (s.q1 - s.q0));
      if (s.depth_test && z > double(tile.depth[at]) * (1 + f.line_bias)) continue;
      tile.color[at] = s.color;
      ++written;
    }
  }
  return written;
}

}  // namespace blobtex::render_detail

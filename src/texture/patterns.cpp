// Procedural patterns: checkerboard, the numbered uv test grid and the animal skin.
#include "patterns.hpp"

#include "common/hash.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

namespace blobtex::detail {

namespace {

constexpr int max_cells = 16384;
constexpr int max_side = 4096;
constexpr int default_texels = 64;

// 3×5 digit glyphs, one row per entry (top first), bit 2 = left column.
constexpr unsigned char digit_glyphs[10][5] = {
    {7, 5, 5, 5, 7},  // 0
    {2, 6, 2, 2, 7},  // 1
    {7, 1, 7, 4, 7},  // 2
    {7, 1, 7, 1, 7},  // 3
    {5, 5, 7, 1, 1},  // 4
    {7, 4, 7, 1, 7},  // 5
    {7, 4, 7, 5, 7},  // 6
    {7, 1, 1, 1, 1},  // 7
    {7, 5, 7, 5, 7},  // 8
    {7, 5, 7, 1, 7},  // 9
};

// h, s, v in [0,1].
Color hsv(double h, double s, double v) {
  h = (h - std::floor(h)) * 6;
  const int sector = std::min(5, static_cast<int>(h));
  const double f = h - sector;
  const auto p = static_cast<float>(v * (1 - s)), q = static_cast<float>(v * (1 - s * f)),
             t = static_cast<float>(v * (1 - s * (1 - f))), w = static_cast<float>(v);
  switch (sector) {
    case 0: return {w, t, p};
    case 1: return {q, w, p};
    case 2: return {p, w, t};
    case 3: return {p, q, w};
    case 4: return {t, p, w};
    default: return {w, p, q};
  }
}

// Draws `number` centred in the t×t cell whose top-left texel is (x0, y0), if it fits legibly.
void draw_number(Image& im, int x0, int y0, int t, long long number, const Color& ink) {
  const std::string digits = std::to_string(number);
  const int n = static_cast<int>(digits.size());
  const int units_w = 4 * n - 1;  // 3 columns per glyph plus 1 of spacing
  const int scale = std::min(static_cast<int>(0.7 * t / units_w), static_cast<int>(0.4 * t / 5));
  if (scale < 1) return;
  const int gx = x0 + (t - units_w * scale) / 2, gy = y0 + (t - 5 * scale) / 2;
  for (int d = 0; d < n; ++d) {
    const auto& glyph = digit_glyphs[digits[d] - '0'];
    for (int r = 0; r < 5; ++r)
      for (int c = 0; c < 3; ++c) {
        if (!(glyph[r] & (4 >> c))) continue;
        for (int dy = 0; dy < scale; ++dy)
          for (int dx = 0; dx < scale; ++dx) im.set(gx + (4 * d + c) * scale + dx, gy + r * scale + dy, ink);
      }
  }
}

// One checker row of width w, cells of t texels, starting with a cell of `first`.
Image checker_row(int w, int t, const Color& first, const Color& second) {
  Image row = Image::filled(w, 1, first);
  for (int x = 0; x < w; ++x)
    if ((x / t) % 2) row.set(x, 0, second);
  return row;
}

}  // namespace

int texels_per_cell(int cells_u, int cells_v, const char* what) {
  for (int c : {cells_u, cells_v}) {
    if (c < 1 || c > max_cells) {
      throw InputError(std::string(what) + ": cell counts must be 1…" + std::to_string(max_cells) + ", got " +
                       std::to_string(c));
    }
  }
  return std::clamp(max_side / std::max(cells_u, cells_v), 1, default_texels);
}

Image render_checker(const CheckerPattern& pattern) {
  const int t = texels_per_cell(pattern.cells_u, pattern.cells_v, "checker");
  const int w = pattern.cells_u * t, h = pattern.cells_v * t;
  // Two rows (starting with a cell of `a` or of `b`), copied into place: every row is one of them.
  const Image row_a = checker_row(w, t, pattern.a, pattern.b), row_b = checker_row(w, t, pattern.b, pattern.a);
  Image im;
  im.width = w;
  im.height = h;
  im.rgb.resize(static_cast<size_t>(w) * h * 3);
  const size_t row_bytes = static_cast<size_t>(w) * 3;
  for (int y = 0; y < h; ++y) {
    const int j = (h - 1 - y) / t;  // cell row counted from v = 0 (the bottom)
    std::memcpy(im.rgb.data() + y * row_bytes, (j % 2 ? row_b : row_a).rgb.data(), row_bytes);
  }
  return im;
}

Image render_uvgrid(const UvGridPattern& pattern) {
  const int cu = pattern.cells_u, cv = pattern.cells_v;
  const int t = texels_per_cell(cu, cv, "uvgrid");
  const int w = cu * t, h = cv * t;
  Image im = Image::filled(w, h, Color::Zero());
  const Color line(0.12f, 0.12f, 0.12f), ink(0.05f, 0.05f, 0.05f);
  const bool lines = t >= 8;  // below that a frame would swallow the cell
  for (int y = 0; y < h; ++y) {
    const int yb = h - 1 - y;  // texel row counted from the bottom
    const double v = (yb + 0.5) / h;
    for (int x = 0; x < w; ++x) {
      const int lx = x % t, ly = yb % t;
      if (lines && (lx == 0 || lx == t - 1 || ly == 0 || ly == t - 1)) {
        im.set(x, y, line);
        continue;
      }
      // Hue: smooth in u across the whole grid, nudged by v so that every cell's hue differs;
      // brightness grows with v. Kept below 0.8 so the hue never wraps back to red.
      const double u = (x + 0.5) / w;
      const double hue = 0.8 * (u * cu + v) / (cu + 1);
      im.set(x, y, hsv(hue, 0.7, 0.62 + 0.33 * v));
    }
  }
  for (int j = 0; j < cv; ++j)
    for (int i = 0; i < cu; ++i)
      draw_number(im, i * t, h - (j + 1) * t, t, static_cast<long long>(j) * cu + i, ink);
  return im;
}

namespace {

// A skin patch's point, in cell units, and its brightness factor.
struct SkinPoint {
  double x = 0, y = 0;
  double shade = 1;
};

// Every grid cell's point, placed by a hash of the seed and the cell, so that the pattern is the
// same on any thread; indices wrap, so that the pattern tiles.
class SkinPoints {
 public:
  explicit SkinPoints(const SkinPattern& p) : cu_(p.cells_u), cv_(p.cells_v), points_(std::size_t(cu_) * cv_) {
    for (int j = 0; j < cv_; ++j)
      for (int i = 0; i < cu_; ++i) {
        const std::uint64_t key = mix64(mix64(p.seed) ^ (std::uint64_t(j) << 32 | std::uint64_t(i))) * 4;
        points_[std::size_t(j) * cu_ + i] = {i + 0.5 + p.jitter * (hash01(key) - 0.5),
                                             j + 0.5 + p.jitter * (hash01(key + 1) - 0.5),
                                             1 + p.variation * (hash01(key + 2) - 0.5)};
      }
  }
  // The point of cell (ci, cj), which may lie outside the grid: its wrapped cell's point, moved
  // by the whole grids between them.
  SkinPoint at(int ci, int cj) const {
    const int i = ((ci % cu_) + cu_) % cu_, j = ((cj % cv_) + cv_) % cv_;
    SkinPoint s = points_[std::size_t(j) * cu_ + i];
    s.x += ci - i, s.y += cj - j;
    return s;
  }

 private:
  int cu_, cv_;
  std::vector<SkinPoint> points_;
};

// The 5 × 5 cells' points about one cell, and 1 / (2 |a − b|) for each pair of them.
struct SkinNeighbourhood {
  SkinPoint point[25];
  double half_inverse[25][25];
  SkinNeighbourhood(const SkinPoints& points, int ci, int cj) {
    for (int k = 0; k < 25; ++k) point[k] = points.at(ci + k % 5 - 2, cj + k / 5 - 2);
    for (int a = 0; a < 25; ++a)
      for (int b = 0; b < 25; ++b) {
        const double len = std::hypot(point[b].x - point[a].x, point[b].y - point[a].y);
        half_inverse[a][b] = len > 0 ? 0.5 / len : std::numeric_limits<double>::infinity();
      }
  }
};

// The skin's color at (x, y) in cell units, from the points about its cell. Its patch is that of
// the nearest point a; its distance to the patch's edge is the least distance to the bisector of
// a and another point b, (|p − b|² − |p − a|²) / (2 |a − b|). Every point inside its own cell,
// any point nearer than a cell's diagonal lies within two cells, so the neighbourhood holds both.
// Coverage ramps over one texel (1/t cells) about the band's edge: an antialiased line.
Color skin_color(const SkinPattern& p, const SkinNeighbourhood& n, double x, double y, double t) {
  double d2[25];
  int a = 0;
  for (int k = 0; k < 25; ++k) {
    d2[k] = (n.point[k].x - x) * (n.point[k].x - x) + (n.point[k].y - y) * (n.point[k].y - y);
    if (d2[k] < d2[a]) a = k;
  }
  double edge = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 25; ++k)
    if (k != a) edge = std::min(edge, (d2[k] - d2[a]) * n.half_inverse[a][k]);  // coincident points: +inf
  const double cover = std::clamp((edge - 0.5 * p.gap) * t + 0.5, 0.0, 1.0);
  const Color patch = (p.patch * static_cast<float>(n.point[a].shade)).cwiseMin(1.0f);
  return p.ground + (patch - p.ground) * static_cast<float>(cover);
}

}  // namespace

Image render_skin(const SkinPattern& pattern) {
  const int t = texels_per_cell(pattern.cells_u, pattern.cells_v, "skin");
  const int w = pattern.cells_u * t, h = pattern.cells_v * t;
  Image im = Image::filled(w, h, Color::Zero());
  const SkinPoints points(pattern);
  // Cell by cell: the texels of one cell share its neighbourhood of points.
  tbb::parallel_for(0, pattern.cells_u * pattern.cells_v, [&](int cell) {
    const int ci = cell % pattern.cells_u, cj = cell / pattern.cells_u;
    const SkinNeighbourhood near(points, ci, cj);
    for (int ty = 0; ty < t; ++ty) {
      const int yb = cj * t + ty;  // texel row from the bottom (v = 0)
      for (int tx = 0; tx < t; ++tx) {
        const int x = ci * t + tx;
        im.set(x, h - 1 - yb, skin_color(pattern, near, (x + 0.5) / t, (yb + 0.5) / t, t));
      }
    }
  });
  return im;
}

}  // namespace blobtex::detail

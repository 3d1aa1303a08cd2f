// Procedural patterns: checkerboard and the numbered uv test grid.
#include "patterns.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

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

}  // namespace blobtex::detail

// Image strips and grids for the figures, with captions in a built-in 5×7 font.
#include "blobtex/animation.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>

namespace blobtex {

namespace {

struct Glyph {
  char c;
  std::array<const char*, 7> rows;  // '#' is ink
};

// clang-format off
constexpr Glyph kFont[] = {
  {'A', {" ### ", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"}},
  {'B', {"#### ", "#   #", "#   #", "#### ", "#   #", "#   #", "#### "}},
  {'C', {" ### ", "#   #", "#    ", "#    ", "#    ", "#   #", " ### "}},
  {'D', {"#### ", "#   #", "#   #", "#   #", "#   #", "#   #", "#### "}},
  {'E', {"#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#####"}},
  {'F', {"#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#    "}},
  {'G', {" ### ", "#   #", "#    ", "# ###", "#   #", "#   #", " ####"}},
  {'H', {"#   #", "#   #", "#   #", "#####", "#   #", "#   #", "#   #"}},
  {'I', {" ### ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "}},
  {'J', {"  ###", "   # ", "   # ", "   # ", "   # ", "#  # ", " ##  "}},
  {'K', {"#   #", "#  # ", "# #  ", "##   ", "# #  ", "#  # ", "#   #"}},
  {'L', {"#    ", "#    ", "#    ", "#    ", "#    ", "#    ", "#####"}},
  {'M', {"#   #", "## ##", "# # #", "# # #", "#   #", "#   #", "#   #"}},
  {'N', {"#   #", "#   #", "##  #", "# # #", "#  ##", "#   #", "#   #"}},
  {'O', {" ### ", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "}},
  {'P', {"#### ", "#   #", "#   #", "#### ", "#    ", "#    ", "#    "}},
  {'Q', {" ### ", "#   #", "#   #", "#   #", "# # #", "#  # ", " ## #"}},
  {'R', {"#### ", "#   #", "#   #", "#### ", "# #  ", "#  # ", "#   #"}},
  {'S', {" ####", "#    ", "#    ", " ### ", "    #", "    #", "#### "}},
  {'T', {"#####", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  "}},
  {'U', {"#   #", "#   #", "#   #", "#   #", "#   #", "#   #", " ### "}},
  {'V', {"#   #", "#   #", "#   #", "#   #", "#   #", " # # ", "  #  "}},
  {'W', {"#   #", "#   #", "#   #", "# # #", "# # #", "# # #", " # # "}},
  {'X', {"#   #", "#   #", " # # ", "  #  ", " # # ", "#   #", "#   #"}},
  {'Y', {"#   #", "#   #", "#   #", " # # ", "  #  ", "  #  ", "  #  "}},
  {'Z', {"#####", "    #", "   # ", "  #  ", " #   ", "#    ", "#####"}},
  {'0', {" ### ", "#   #", "#  ##", "# # #", "##  #", "#   #", " ### "}},
  {'1', {"  #  ", " ##  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### "}},
  {'2', {" ### ", "#   #", "    #", "   # ", "  #  ", " #   ", "#####"}},
  {'3', {"#####", "   # ", "  #  ", "   # ", "    #", "#   #", " ### "}},
  {'4', {"   # ", "  ## ", " # # ", "#  # ", "#####", "   # ", "   # "}},
  {'5', {"#####", "#    ", "#### ", "    #", "    #", "#   #", " ### "}},
  {'6', {"  ## ", " #   ", "#    ", "#### ", "#   #", "#   #", " ### "}},
  {'7', {"#####", "    #", "   # ", "  #  ", " #   ", " #   ", " #   "}},
  {'8', {" ### ", "#   #", "#   #", " ### ", "#   #", "#   #", " ### "}},
  {'9', {" ### ", "#   #", "#   #", " ####", "    #", "   # ", " ##  "}},
  {'-', {"     ", "     ", "     ", "#####", "     ", "     ", "     "}},
  {'.', {"     ", "     ", "     ", "     ", "     ", " ##  ", " ##  "}},
  {',', {"     ", "     ", "     ", "     ", " ##  ", "  #  ", " #   "}},
  {':', {"     ", " ##  ", " ##  ", "     ", " ##  ", " ##  ", "     "}},
  {'/', {"     ", "    #", "   # ", "  #  ", " #   ", "#    ", "     "}},
  {'(', {"   # ", "  #  ", " #   ", " #   ", " #   ", "  #  ", "   # "}},
  {')', {" #   ", "  #  ", "   # ", "   # ", "   # ", "  #  ", " #   "}},
  {'=', {"     ", "     ", "#####", "     ", "#####", "     ", "     "}},
  {'+', {"     ", "  #  ", "  #  ", "#####", "  #  ", "  #  ", "     "}},
  {'_', {"     ", "     ", "     ", "     ", "     ", "     ", "#####"}},
  {'%', {"##   ", "##  #", "   # ", "  #  ", " #   ", "#  ##", "   ##"}},
  {'?', {" ### ", "#   #", "    #", "   # ", "  #  ", "     ", "  #  "}},
};
// clang-format on

const Glyph* glyph(char c) {
  const char up = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  for (const Glyph& g : kFont)
    if (g.c == up) return &g;
  return c == ' ' ? nullptr : glyph('?');
}

constexpr int kAdvance = 6;  // 5 columns and a space
constexpr int kHeight = 7;

void blit(Image& dst, const Image& src, int x0, int y0) {
  for (int y = 0; y < src.height; ++y) {
    const int ty = y0 + y;
    if (ty < 0 || ty >= dst.height) continue;
    for (int x = 0; x < src.width; ++x) {
      const int tx = x0 + x;
      if (tx < 0 || tx >= dst.width) continue;
      std::copy_n(&src.rgb[(std::size_t(y) * src.width + x) * 3], 3, &dst.rgb[(std::size_t(ty) * dst.width + tx) * 3]);
    }
  }
}

}  // namespace

int text_width(std::string_view text, int scale) {
  return text.empty() ? 0 : (static_cast<int>(text.size()) * kAdvance - 1) * std::max(1, scale);
}

int draw_text(Image& image, int x, int y, std::string_view text, const Color& color, int scale) {
  scale = std::max(1, scale);
  for (std::size_t i = 0; i < text.size(); ++i) {
    const Glyph* g = glyph(text[i]);
    if (!g) continue;
    const int gx = x + static_cast<int>(i) * kAdvance * scale;
    for (int r = 0; r < kHeight; ++r)
      for (int c = 0; c < 5; ++c) {
        if (g->rows[r][c] != '#') continue;
        for (int dy = 0; dy < scale; ++dy)
          for (int dx = 0; dx < scale; ++dx) {
            const int px = gx + c * scale + dx, py = y + r * scale + dy;
            if (px >= 0 && px < image.width && py >= 0 && py < image.height) image.set(px, py, color);
          }
      }
  }
  return text_width(text, scale);
}

Image montage(std::span<const Image> tiles, std::span<const std::string> captions, const MontageSettings& s) {
  if (tiles.empty()) return Image::filled(1, 1, s.background);
  const int n = static_cast<int>(tiles.size());
  const int columns = s.columns > 0 ? std::min(s.columns, n) : n;
  const int rows = (n + columns - 1) / columns;
  std::vector<int> col_w(columns, 0), row_h(rows, 0);  // each column as wide as its widest tile …
  for (int k = 0; k < n; ++k) {
    col_w[k % columns] = std::max(col_w[k % columns], tiles[k].width);
    row_h[k / columns] = std::max(row_h[k / columns], tiles[k].height);
  }
  bool any_caption = false;
  for (const std::string& c : captions) any_caption = any_caption || !c.empty();
  const int scale = std::max(1, s.caption_scale);
  const int gap = std::max(0, s.gap);
  const int caption_h = any_caption ? kHeight * scale + 2 * gap + 1 : 0;
  std::vector<int> x0(columns, gap), y0(rows, gap);  // … and each row as tall as its tallest
  for (int c = 1; c < columns; ++c) x0[c] = x0[c - 1] + col_w[c - 1] + gap;
  for (int r = 1; r < rows; ++r) y0[r] = y0[r - 1] + row_h[r - 1] + caption_h + gap;
  Image out = Image::filled(x0.back() + col_w.back() + gap, y0.back() + row_h.back() + caption_h + gap, s.background);
  for (int k = 0; k < n; ++k) {
    const int c = k % columns, r = k / columns;
    blit(out, tiles[k], x0[c] + (col_w[c] - tiles[k].width) / 2, y0[r] + (row_h[r] - tiles[k].height) / 2);
    if (k < static_cast<int>(captions.size()) && !captions[k].empty()) {
      const int w = text_width(captions[k], scale);
      draw_text(out, x0[c] + std::max(0, (col_w[c] - w) / 2), y0[r] + row_h[r] + gap + 1, captions[k], s.caption_color,
                scale);
    }
  }
  return out;
}

Image resize_image(const Image& image, int width, int height) {
  Image out = Image::filled(std::max(1, width), std::max(1, height), Color::Zero());
  if (image.width < 1 || image.height < 1) return out;
  const double sx = double(image.width) / out.width, sy = double(image.height) / out.height;
  for (int y = 0; y < out.height; ++y)
    for (int x = 0; x < out.width; ++x) {
      // The source pixels under this one (at least the nearest): a box filter when shrinking.
      const int x0 = std::min(image.width - 1, static_cast<int>(std::floor(x * sx)));
      const int y0 = std::min(image.height - 1, static_cast<int>(std::floor(y * sy)));
      const int x1 = std::max(x0 + 1, std::min(image.width, static_cast<int>(std::ceil((x + 1) * sx))));
      const int y1 = std::max(y0 + 1, std::min(image.height, static_cast<int>(std::ceil((y + 1) * sy))));
      Color sum = Color::Zero();
      for (int j = y0; j < y1; ++j)
        for (int i = x0; i < x1; ++i) sum += image.at(i, j);
      out.set(x, y, sum / float((x1 - x0) * (y1 - y0)));
    }
  return out;
}

}  // namespace blobtex

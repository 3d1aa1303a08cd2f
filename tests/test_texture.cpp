// Textures: (u,v) transform and wraps, patterns, mip pyramid, filtering and PNG I/O.
#include "blobtex/texture.hpp"

#include <gtest/gtest.h>

#include <array>

#include <cmath>
#include <fstream>
#include <numbers>
#include <random>
#include <set>
#include <string>
#include <vector>
#include <unistd.h>

using namespace blobtex;
namespace fs = std::filesystem;

namespace {

constexpr float byte_tol = 1.0f / 255.0f + 1e-6f;

// A scratch folder removed at the end of each test.
struct TempDir {
  fs::path path;
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path = fs::temp_directory_path() /
           ("blobtex_test_texture_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

Texture tiny(Wrap wrap, Vec2 scale = Vec2::Ones(), Vec2 offset = Vec2::Zero(), double rotation = 0) {
  TextureSpec spec;
  spec.pattern = CheckerPattern{1, 1};
  spec.wrap = wrap;
  spec.scale = scale;
  spec.offset = offset;
  spec.rotation_degrees = rotation;
  return Texture(spec);
}

void expect_uv(const Vec2& got, double u, double v) {
  EXPECT_NEAR(got.x(), u, 1e-12) << "got (" << got.x() << ", " << got.y() << ")";
  EXPECT_NEAR(got.y(), v, 1e-12) << "got (" << got.x() << ", " << got.y() << ")";
}

void expect_color(const Color& a, const Color& b, float tol = byte_tol) {
  EXPECT_LE((a - b).cwiseAbs().maxCoeff(), tol) << "a = " << a.transpose() << ", b = " << b.transpose();
}

Image random_image(int w, int h, unsigned seed) {
  std::mt19937 rng(seed);
  Image im = Image::filled(w, h, Color::Zero());
  for (auto& b : im.rgb) b = static_cast<unsigned char>(rng() & 0xff);
  return im;
}

Color mean_color(const Image& im) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) sum += im.at(x, y).cast<double>();
  return (sum / (double(im.width) * im.height)).cast<float>();
}

// Texture-space point at the centre of texel (x, y) of an image w × h (row 0 at the top).
Vec2 texel_center(int x, int y, int w, int h) { return {(x + 0.5) / w, 1 - (y + 0.5) / h}; }

Texture image_texture(const fs::path& file, Wrap wrap = Wrap::repeat) {
  TextureSpec spec;
  spec.pattern = ImagePattern{file};
  spec.wrap = wrap;
  return Texture(spec);
}

// A border-wrapped texture of `im`, written to `file`.
TextureSpec bordered_image(const Image& im, const fs::path& file, const Color& border) {
  write_png(im, file);
  TextureSpec spec;
  spec.pattern = ImagePattern{file};
  spec.wrap = Wrap::border;
  spec.border = border;
  return spec;
}

}  // namespace

TEST(MapUv, Repeat) {
  const Texture t = tiny(Wrap::repeat);
  expect_uv(t.map_uv({0.25, 0.75}), 0.25, 0.75);
  expect_uv(t.map_uv({-0.25, 1.25}), 0.75, 0.25);
  expect_uv(t.map_uv({-3.75, 7.5}), 0.25, 0.5);
  expect_uv(t.map_uv({1.0, 2.0}), 0.0, 0.0);  // repeat maps to [0,1)
  const Vec2 tiny_negative = t.map_uv({-1e-20, -1e-300});
  EXPECT_GE(tiny_negative.x(), 0.0);
  EXPECT_LT(tiny_negative.x(), 1.0);
  EXPECT_LT(tiny_negative.y(), 1.0);
  expect_uv(t.map_uv({std::nan(""), INFINITY}), 0.0, 0.0);
}

TEST(MapUv, Clamp) {
  const Texture t = tiny(Wrap::clamp);
  expect_uv(t.map_uv({-0.5, 1.5}), 0.0, 1.0);
  expect_uv(t.map_uv({1.0, 0.3}), 1.0, 0.3);
}

TEST(MapUv, Mirror) {
  const Texture t = tiny(Wrap::mirror);
  expect_uv(t.map_uv({-0.25, 1.25}), 0.25, 0.75);
  expect_uv(t.map_uv({1.5, 2.5}), 0.5, 0.5);
  expect_uv(t.map_uv({1.0, 3.0}), 1.0, 1.0);
  expect_uv(t.map_uv({-1.0, 2.0}), 1.0, 0.0);
  expect_uv(t.map_uv({-2.75, 0.4}), 0.75, 0.4);
}

TEST(MapUv, ScaleOffsetRotation) {
  expect_uv(tiny(Wrap::repeat, {2, 3}, {0.1, 0.2}).map_uv({0.3, 0.1}), 0.7, 0.5);
  expect_uv(tiny(Wrap::repeat, {-1, 1}).map_uv({0.25, 0.5}), 0.75, 0.5);
  // Rotation applies to the scaled uv, before the offset and the wrap.
  const Texture r90 = tiny(Wrap::repeat, {1, 1}, {0, 0}, 90);
  expect_uv(r90.map_uv({0.25, 0}), 0.0, 0.25);
  expect_uv(r90.map_uv({0, 0.25}), 0.75, 0.0);  // (−0.25, 0) wrapped
  const Texture r30 = tiny(Wrap::clamp, {2, 1}, {0.5, 0.25}, 30);
  const double c = std::cos(std::numbers::pi / 6), s = std::sin(std::numbers::pi / 6);
  const double su = 2 * 0.1, sv = 0.2;
  expect_uv(r30.map_uv({0.1, 0.2}), c * su - s * sv + 0.5, s * su + c * sv + 0.25);
}

// Texture keys: scale, offset and rotation linear between keys, held outside them.
// The texture's centre is the (u,v) its placement puts at (½, ½); a texture that ends (clamp,
// border) on a periodic support is read at the copy of (u,v) within half a period of it.
TEST(MapUv, TexturesThatEndAreReadAtTheCopyNearestTheirCentre) {
  TextureSpec spec;
  spec.pattern = CheckerPattern{1, 1};
  spec.scale = Vec2(4, 2);
  spec.offset = Vec2(0.5, -0.5);
  expect_uv(placement_centre(UvPlacement(spec)), 0, 0.5);
  spec.rotation_degrees = 90;  // uv' = (−2v, 4u) + offset = (½, ½) at u = ¼, v = 0
  expect_uv(placement_centre(UvPlacement(spec)), 0.25, 0);
  expect_uv(UvPlacement(spec)(placement_centre(UvPlacement(spec))), 0.5, 0.5);
  spec.rotation_degrees = 0;
  for (const Wrap w : {Wrap::clamp, Wrap::border}) {
    spec.wrap = w;
    const Texture t(spec);
    expect_uv(t.nearest_copy({0.9, 0.3}, true, false), -0.1, 0.3);
    expect_uv(t.nearest_copy({-1.7, 1.9}, true, true), 0.3, 0.9);
    expect_uv(t.nearest_copy({0.4, 1.9}, false, false), 0.4, 1.9);
    expect_color(t.sample({0.9, 0.5}, 0, true, false), t.sample({-0.1, 0.5}));
  }
  for (const Wrap w : {Wrap::repeat, Wrap::mirror}) {
    spec.wrap = w;
    expect_uv(Texture(spec).nearest_copy({0.9, 0.3}, true, true), 0.9, 0.3);
  }
}

TEST(PlacementKeys, InterpolateLinearlyAndHoldOutsideTheirRange) {
  TextureSpec spec;
  spec.scale = Vec2(7, 7);  // unused once there are keys
  spec.keys = {{0, Vec2(1, 1), Vec2(0, 0), 0}, {2, Vec2(2, 4), Vec2(1, 0.5), 90}, {3, Vec2(2, 4), Vec2(1, 0.5), -90}};
  const TextureSpec mid = spec.at(1);
  EXPECT_TRUE(mid.keys.empty());
  EXPECT_EQ(mid.scale, Vec2(1.5, 2.5));
  EXPECT_EQ(mid.offset, Vec2(0.5, 0.25));
  EXPECT_DOUBLE_EQ(mid.rotation_degrees, 45);
  EXPECT_DOUBLE_EQ(spec.at(2.5).rotation_degrees, 0);
  EXPECT_EQ(spec.at(2).offset, Vec2(1, 0.5));  // a key's own time gives the key
  EXPECT_DOUBLE_EQ(spec.at(2).rotation_degrees, 90);
  EXPECT_EQ(spec.at(-5).scale, Vec2(1, 1));
  EXPECT_DOUBLE_EQ(spec.at(9).rotation_degrees, -90);
  TextureSpec fixed;
  fixed.offset = Vec2(0.3, 0.1);
  EXPECT_EQ(fixed.at(4).offset, Vec2(0.3, 0.1));
}

// A placed copy shares the pyramid and samples exactly as a texture built with that placement.
TEST(PlacementKeys, PlacedTextureSharesThePyramidAndSamplesAsABuiltOne) {
  TextureSpec spec;
  spec.pattern = UvGridPattern{5, 3};
  spec.wrap = Wrap::mirror;
  spec.keys = {{0, Vec2(1, 1), Vec2(0, 0), 0}, {1, Vec2(3, -2), Vec2(0.25, 0.5), 60}};
  const Texture base(spec);
  const Texture placed = base.placed(spec.at(0.5)), built(spec.at(0.5));
  EXPECT_EQ(&placed.level(0), &base.level(0));
  EXPECT_EQ(placed.wrap(), Wrap::mirror);
  int differ = 0;
  for (int i = 0; i < 40; ++i) {
    const Vec2 uv(0.013 + 0.047 * i, 0.9 - 0.031 * i);
    for (double footprint : {0.0, 0.01, 0.2}) {
      EXPECT_EQ(placed.sample(uv, footprint), built.sample(uv, footprint)) << i << " " << footprint;
      differ += placed.sample(uv, footprint) != base.sample(uv, footprint);
    }
    EXPECT_EQ(placed.map_uv(uv), built.map_uv(uv));
  }
  EXPECT_GT(differ, 60);  // the placement did change
}

TEST(Checker, CellCentresAlternate) {
  const CheckerPattern pattern{4, 3, Color(0.9f, 0.8f, 0.1f), Color(0.1f, 0.2f, 0.7f)};
  TextureSpec spec;
  spec.pattern = pattern;
  const Texture t(spec);
  EXPECT_EQ(t.width(), 4 * 64);
  EXPECT_EQ(t.height(), 3 * 64);
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 4; ++i) {
      const Vec2 uv((i + 0.5) / 4, (j + 0.5) / 3);
      expect_color(t.sample(uv), (i + j) % 2 ? pattern.b : pattern.a);
    }
  // Cell (0,0) is at the bottom-left: the last image row.
  expect_color(t.level(0).at(0, t.height() - 1), pattern.a);
  expect_color(t.level(0).at(0, 0), pattern.a);  // 3 rows: the top-left cell is (0,2), even
  expect_color(t.level(0).at(t.width() - 1, t.height() - 1), pattern.b);
}

// Every texel of level 0, against the checker's definition (rows are copied from two templates).
TEST(Checker, EveryTexelFollowsItsCell) {
  const CheckerPattern pattern{5, 3, Color(1, 1, 1), Color(0, 0, 0)};
  TextureSpec spec;
  spec.pattern = pattern;
  const Texture texture(spec);
  const Image& im = texture.level(0);
  const int t = 64;
  ASSERT_EQ(im.width, 5 * t);
  ASSERT_EQ(im.height, 3 * t);
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) {
      const int j = (im.height - 1 - y) / t;  // cell row from the bottom
      ASSERT_EQ(im.rgb[(size_t(y) * im.width + x) * 3], ((x / t + j) % 2 ? 0 : 255)) << x << ", " << y;
    }
}

TEST(Checker, TexelDensityIsCapped) {
  TextureSpec spec;
  spec.pattern = CheckerPattern{100, 10};  // 4096/100 = 40 texels a cell
  const Texture a(spec);
  EXPECT_EQ(a.width(), 4000);
  EXPECT_EQ(a.height(), 400);
  spec.pattern = CheckerPattern{5000, 1};  // one texel a cell
  const Texture b(spec);
  EXPECT_EQ(b.width(), 5000);
  EXPECT_EQ(b.height(), 1);
  const CheckerPattern p;
  for (int i : {0, 1, 2, 4999})
    expect_color(b.sample({(i + 0.5) / 5000, 0.5}), i % 2 ? p.b : p.a);
  spec.pattern = CheckerPattern{0, 4};
  EXPECT_THROW(Texture{spec}, InputError);
  spec.pattern = UvGridPattern{4, 100000};
  EXPECT_THROW(Texture{spec}, InputError);
}

TEST(UvGrid, CellsAreDistinctAndNumbered) {
  TextureSpec spec;
  spec.pattern = UvGridPattern{4, 3};
  const Texture t(spec);
  ASSERT_EQ(t.width(), 256);
  ASSERT_EQ(t.height(), 192);
  const Image& im = t.level(0);
  std::vector<Color> colors;
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 4; ++i) colors.push_back(t.sample({(i + 0.5) / 4, (j + 0.15) / 3}));  // below the digits
  for (size_t a = 0; a < colors.size(); ++a)
    for (size_t b = a + 1; b < colors.size(); ++b)
      EXPECT_GT((colors[a] - colors[b]).cwiseAbs().maxCoeff(), 3.0f / 255) << "cells " << a << " and " << b;
  // Within a cell the color changes smoothly along u and along v (orientation is visible).
  const Color left = t.sample({0.1 / 4, 0.5 / 3}), right = t.sample({0.9 / 4, 0.5 / 3});
  const Color low = t.sample({0.5 / 4, 0.1 / 3}), high = t.sample({0.5 / 4, 0.25 / 3});
  EXPECT_GT((left - right).cwiseAbs().maxCoeff(), 2.0f / 255);
  EXPECT_GT(high.maxCoeff(), low.maxCoeff() + 2.0f / 255);  // brighter upwards
  // Dark grid lines on every cell border.
  for (int x : {0, 63, 64, 127, 255}) EXPECT_LT(im.at(x, 100).maxCoeff(), 0.2f);
  for (int y : {0, 63, 64, 191}) EXPECT_LT(im.at(30, y).maxCoeff(), 0.2f);
  // Digits: the ink texels of cell k are 25 (5×5 pixel blocks) per lit glyph bit.
  const int bits[12] = {12, 8, 11, 11, 9, 11, 12, 7, 13, 12, 8 + 12, 8 + 8};  // "0".."9", "10", "11"
  for (int k = 0; k < 12; ++k) {
    const int i = k % 4, j = k / 4, x0 = i * 64, y0 = 192 - (j + 1) * 64;
    int ink = 0;
    for (int y = y0; y < y0 + 64; ++y)
      for (int x = x0; x < x0 + 64; ++x) ink += im.at(x, y).maxCoeff() < 0.08f;
    EXPECT_EQ(ink, 25 * bits[k]) << "cell " << k;
  }
}

// A skin texture's level 0.
Image skin_image(const SkinPattern& pattern) {
  TextureSpec spec;
  spec.pattern = pattern;
  return Texture(spec).level(0);
}

// With no jitter every point sits at its cell's centre, so the patches are the grid's squares and
// a texel's distance to its patch's edge is its distance to the nearest grid line: the whole
// image has a closed form (the band's edge ramps over one texel).
TEST(Skin, WithoutJitterThePatchesAreTheGridsSquares) {
  const SkinPattern p{.cells_u = 4, .cells_v = 2, .ground = Color(1, 1, 1), .patch = Color(0, 0.5f, 0),
                      .gap = 0.25, .jitter = 0, .variation = 0};
  const Image im = skin_image(p);
  const int t = 64;
  ASSERT_EQ(im.width, 4 * t);
  ASSERT_EQ(im.height, 2 * t);
  long ground = 0;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) {
      const double fx = std::fmod((x + 0.5) / t, 1.0), fy = std::fmod((im.height - 1 - y + 0.5) / t, 1.0);
      const double edge = std::min({fx, 1 - fx, fy, 1 - fy});
      const double cover = std::clamp((edge - 0.125) * t + 0.5, 0.0, 1.0);
      const Color want = p.ground + (p.patch - p.ground) * float(cover);
      const Color got = im.at(x, y);
      ASSERT_LE((got - want).cwiseAbs().maxCoeff(), byte_tol) << x << ", " << y;
      ground += got == p.ground;
    }
  // The band holds 1 − (1 − gap)² of each cell, less the ramps' half texels.
  EXPECT_NEAR(double(ground) / (im.width * im.height), 1 - 0.75 * 0.75, 4.0 / t);
}

// The texels of a skin that belong to patches (nearer the patch color than the ground), grouped
// into 4-connected regions, with or without the image's edges joined (u and v wrapping).
struct Regions {
  int count = 0;
  std::vector<int> label;  // per texel, −1 for the ground band
};
Regions patch_regions(const Image& im, const SkinPattern& p, bool wrap) {
  const int w = im.width, h = im.height;
  Regions r;
  r.label.assign(std::size_t(w) * h, -1);
  const float half = 0.5f * (p.patch - p.ground).norm();
  std::vector<int> todo;
  for (int start = 0; start < w * h; ++start) {
    if (r.label[start] != -1 || (im.at(start % w, start / w) - p.ground).norm() < half) continue;
    r.label[start] = r.count;
    todo.assign(1, start);
    while (!todo.empty()) {
      const int k = todo.back();
      todo.pop_back();
      const int x = k % w, y = k / w;
      for (auto [dx, dy] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        int nx = x + dx, ny = y + dy;
        if (wrap) nx = (nx + w) % w, ny = (ny + h) % h;
        if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
        const int n = ny * w + nx;
        if (r.label[n] != -1 || (im.at(nx, ny) - p.ground).norm() < half) continue;
        r.label[n] = r.count;
        todo.push_back(n);
      }
    }
    ++r.count;
  }
  return r;
}

// One patch per cell, and the pattern tiles: joined across the image's edges, the patches are
// exactly cells_u × cells_v regions; cut there, the patches on the edges count twice. Each
// patch has one color (its own brightness), and the seed decides the arrangement.
TEST(Skin, OnePatchPerCellAndThePatternTilesBothWays) {
  const SkinPattern p{.cells_u = 6, .cells_v = 3, .gap = 0.1, .jitter = 0.6, .variation = 0.5, .seed = 3};
  const Image im = skin_image(p);
  const Regions joined = patch_regions(im, p, true), cut = patch_regions(im, p, false);
  EXPECT_EQ(joined.count, 18);
  EXPECT_GT(cut.count, 18 + 3);
  // A region's fully covered texels (no neighbour in the band) share one color.
  std::vector<Color> color(18, Color::Constant(-1));
  std::set<std::array<unsigned char, 3>> distinct;
  const int w = im.width, h = im.height;
  for (int y = 1; y + 1 < h; ++y)
    for (int x = 1; x + 1 < w; ++x) {
      const int l = joined.label[std::size_t(y) * w + x];
      if (l < 0) continue;
      bool inner = true;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) inner &= joined.label[std::size_t(y + dy) * w + x + dx] == l;
      if (!inner) continue;
      if (color[l].x() < 0) color[l] = im.at(x, y);
      ASSERT_EQ(im.at(x, y), color[l]) << x << ", " << y;
    }
  for (const Color& c : color) {
    ASSERT_GE(c.x(), 0);
    distinct.insert({static_cast<unsigned char>(c.x() * 255 + 0.5f), static_cast<unsigned char>(c.y() * 255 + 0.5f),
                     static_cast<unsigned char>(c.z() * 255 + 0.5f)});
    const float ratio = c.x() / p.patch.x();  // patch × (1 + variation (r − 0.5)), r ∈ [0, 1)
    EXPECT_GE(ratio, 0.75f - byte_tol * 4);
    EXPECT_LE(ratio, 1.25f + byte_tol * 4);
  }
  EXPECT_GT(distinct.size(), 12u);
  EXPECT_EQ(skin_image(p).rgb, im.rgb);  // the same seed, the same bytes
  SkinPattern other = p;
  other.seed = 4;
  EXPECT_NE(skin_image(other).rgb, im.rgb);
}

TEST(Mipmap, OddSizesAndMean) {
  TempDir dir;
  const Image im = random_image(13, 7, 1);
  write_png(im, dir.path / "odd.png");
  const Texture t = image_texture(dir.path / "odd.png");
  ASSERT_EQ(t.level_count(), 5);  // 13×7, 7×4, 4×2, 2×1, 1×1
  for (int k = 0; k < t.level_count(); ++k) {
    EXPECT_EQ(t.level(k).width, (13 + (1 << k) - 1) >> k) << "level " << k;
    EXPECT_EQ(t.level(k).height, std::max(1, (7 + (1 << k) - 1) >> k)) << "level " << k;
  }
  const Color mean = mean_color(im);
  expect_color(t.level(4).at(0, 0), mean);
  // A huge footprint reads the 1×1 top level in every wrap mode.
  for (Wrap w : {Wrap::repeat, Wrap::clamp, Wrap::mirror}) {
    const Texture tw = image_texture(dir.path / "odd.png", w);
    expect_color(tw.sample({0.3, 0.8}, 1e6), mean);
    expect_color(tw.sample({0.9, 0.1}, INFINITY), mean);
  }
  // Level 1's first texel is the mean of the top-left 2×2 block.
  Color block = (im.at(0, 0) + im.at(1, 0) + im.at(0, 1) + im.at(1, 1)) / 4;
  expect_color(t.level(1).at(0, 0), block);
  // Its last column covers one source column: the mean of that column's 2 texels.
  block = (im.at(12, 0) + im.at(12, 1)) / 2;
  expect_color(t.level(1).at(6, 0), block);
}

TEST(Mipmap, PowerOfTwoLevels) {
  TextureSpec spec;
  spec.pattern = CheckerPattern{2, 2};  // 128×128
  const Texture t(spec);
  ASSERT_EQ(t.level_count(), 8);
  for (int k = 0; k < 8; ++k) EXPECT_EQ(t.level(k).width, 128 >> k);
  const CheckerPattern p;
  const Color mean = 0.5f * (p.a + p.b);
  expect_color(t.level(7).at(0, 0), mean);
  expect_color(t.level(6).at(0, 0), p.b);  // 2×2: each texel is one cell (top-left cell is (0,1))
  expect_color(t.level(6).at(0, 1), p.a);
}

TEST(Sampling, BilinearAndWraps) {
  TempDir dir;
  const Image im = random_image(8, 4, 2);
  write_png(im, dir.path / "a.png");
  const Texture rep = image_texture(dir.path / "a.png", Wrap::repeat);
  const Texture cla = image_texture(dir.path / "a.png", Wrap::clamp);
  const Texture mir = image_texture(dir.path / "a.png", Wrap::mirror);
  // Texel centres are exact; v = 0 is the bottom row.
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 8; ++x) expect_color(rep.sample(texel_center(x, y, 8, 4)), im.at(x, y), 1e-6f);
  expect_color(rep.sample({0.5 / 8, 0.5 / 4}), im.at(0, 3), 1e-6f);
  // Halfway between two texel centres: their mean.
  expect_color(rep.sample({2.0 / 8, 1 - 1.5 / 4}), 0.5f * (im.at(1, 1) + im.at(2, 1)), 1e-6f);
  // At the left edge u = 0: repeat blends with the last column, clamp and mirror with itself.
  const Vec2 edge(0.0, 1 - 2.5 / 4);
  expect_color(rep.sample(edge), 0.5f * (im.at(0, 2) + im.at(7, 2)), 1e-6f);
  expect_color(cla.sample(edge), im.at(0, 2), 1e-6f);
  expect_color(mir.sample(edge), im.at(0, 2), 1e-6f);
  // At the top edge v = 1 (row 0): repeat blends with the bottom row.
  const Vec2 top((3.5) / 8, 1.0);
  expect_color(rep.sample(top), 0.5f * (im.at(3, 0) + im.at(3, 3)), 1e-6f);
  expect_color(cla.sample(top), im.at(3, 0), 1e-6f);
}

// wrap border: beyond the image, the border color; half a texel inside the edge, the bilinear
// mean of the edge texel and the border; at every mip level the same border.
TEST(Sampling, BorderShowsTheBorderColorBeyondTheImage) {
  TempDir dir;
  const Image im = random_image(8, 4, 5);
  TextureSpec spec = bordered_image(im, dir.path / "a.png", Color(0.2f, 0.4f, 0.6f));
  const Texture t(spec);
  const Color border = *spec.border;
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 8; ++x) expect_color(t.sample(texel_center(x, y, 8, 4)), im.at(x, y), 1e-6f);
  for (const Vec2& uv : {Vec2(-0.3, 0.5), Vec2(1.7, 0.2), Vec2(0.5, -0.01 - 0.5 / 4), Vec2(0.4, 1.2), Vec2(1e9, -1e300)})
    expect_color(t.sample(uv), border, 1e-6f);
  // The left edge u = 0 at row 2's centre: half the edge texel, half the border.
  expect_color(t.sample({0.0, 1 - 2.5 / 4}), 0.5f * (im.at(0, 2) + border), 1e-6f);
  // The corner (1, 1): a quarter of the corner texel, three quarters border.
  expect_color(t.sample({1.0, 1.0}), 0.25f * im.at(7, 0) + 0.75f * border, 1e-6f);
  // The coarsest level (1 × 1, the image's mean) is bordered too.
  expect_color(t.sample_level({1.5, 0.5}, 10), border, 1e-6f);
  expect_color(t.sample_level({0.5, 0.5}, 10), t.level(t.level_count() - 1).at(0, 0), 1e-6f);
  // map_uv keeps the coordinate, limited to [−1, 2]; a non-finite one maps to 0.
  expect_uv(t.map_uv({-0.25, 1.5}), -0.25, 1.5);
  expect_uv(t.map_uv({-7, 1e20}), -1, 2);
  expect_uv(t.map_uv({std::nan(""), INFINITY}), 0, 0);
  // Without a color given, the border is white.
  spec.border.reset();
  expect_color(Texture(spec).sample({-0.5, 0.5}), Color::Ones(), 1e-6f);
  // A wrap per axis: repeating along u, bordered along v.
  spec.wrap = WrapModes(Wrap::repeat, Wrap::border);
  const Texture mixed(spec);
  expect_color(mixed.sample({1.0 + 2.5 / 8, 1 - 1.5 / 4}), im.at(2, 1), 1e-6f);  // u repeats
  expect_color(mixed.sample({0.0, 1 - 2.5 / 4}), 0.5f * (im.at(0, 2) + im.at(7, 2)), 1e-6f);
  expect_color(mixed.sample({0.3, 1.4}), Color::Ones(), 1e-6f);                  // v ends
  expect_uv(mixed.map_uv({1.25, -0.5}), 0.25, -0.5);
}

// The image a clamping sampler takes for a border: the image inside a ring of the border color a
// sixteenth of its side wide (at least 2 texels), and for an image whose ring would pass an
// image file's largest side, the finest level that fits.
TEST(Sampling, BorderedImageIsTheImageInARingOfTheBorderColor) {
  TempDir dir;
  const Image im = random_image(40, 3, 6);
  TextureSpec spec = bordered_image(im, dir.path / "a.png", Color(1, 0, 0));
  const Texture t(spec);
  const BorderedImage& b = t.bordered();
  EXPECT_EQ(&b, &t.placed(spec).bordered());  // made once, shared by placed copies
  ASSERT_EQ(b.image.width, 40 + 2 * 3);       // ceil(40 / 16) = 3
  ASSERT_EQ(b.image.height, 3 + 2 * 2);       // at least 2
  for (int y = 0; y < b.image.height; ++y)
    for (int x = 0; x < b.image.width; ++x) {
      const bool inside = x >= 3 && x < 43 && y >= 2 && y < 5;
      ASSERT_EQ(b.image.at(x, y), inside ? im.at(x - 3, y - 2) : Color(1, 0, 0)) << x << " " << y;
    }
  // st maps onto the same texel centres: those of the image's first and last texels.
  const Vec2 first = b.scale.cwiseProduct(texel_center(0, 0, 40, 3)) + b.offset;
  EXPECT_NEAR(first.x(), texel_center(3, 2, 46, 7).x(), 1e-12);
  EXPECT_NEAR(first.y(), texel_center(3, 2, 46, 7).y(), 1e-12);
  const Vec2 last = b.scale.cwiseProduct(texel_center(39, 2, 40, 3)) + b.offset;
  EXPECT_NEAR(last.x(), texel_center(42, 4, 46, 7).x(), 1e-12);
  EXPECT_NEAR(last.y(), texel_center(42, 4, 46, 7).y(), 1e-12);
  // 15 000 texels wide: 15 000 + 2 · 938 passes 16 384, so level 1 (7 500) is ringed.
  write_png(random_image(15000, 2, 7), dir.path / "wide.png");
  spec.pattern = ImagePattern{dir.path / "wide.png"};
  const Texture wide(spec);
  EXPECT_EQ(wide.bordered().image.width, 7500 + 2 * 469);
  EXPECT_EQ(wide.bordered().image.height, 1 + 2 * 2);
}

// An image's alpha is composited over the texture's border color (its matte), in the stored
// values: c·a + m·(1 − a), to the nearest byte; without a matte it is dropped.
TEST(ImageIo, AlphaIsCompositedOverTheMatte) {
  const unsigned char rgba[] = {255, 0, 0, 128, 10, 20, 30, 255, 200, 100, 50, 0};
  const Image dropped = image_from_pixels(rgba, 3, 1, 4);
  EXPECT_EQ(dropped.rgb, (std::vector<unsigned char>{255, 0, 0, 10, 20, 30, 200, 100, 50}));
  const Image over = image_from_pixels(rgba, 3, 1, 4, Color(0, 0, 1));
  // 255·128/255 = 128; 255·(1 − 128/255) = 127.
  EXPECT_EQ(over.rgb, (std::vector<unsigned char>{128, 0, 127, 10, 20, 30, 0, 0, 255}));
  const unsigned char grey_alpha[] = {100, 51};  // grey 100 at alpha 0.2 over white
  EXPECT_EQ(image_from_pixels(grey_alpha, 1, 1, 2, Color::Ones()).rgb, (std::vector<unsigned char>{224, 224, 224}));
  TextureSpec spec;
  spec.pattern = CheckerPattern{};
  EXPECT_FALSE(spec.matte());
  spec.wrap = Wrap::border;
  EXPECT_EQ(*spec.matte(), Color::Ones());
  spec.wrap = Wrap::repeat;
  spec.border = Color(0, 1, 0);
  EXPECT_EQ(*spec.matte(), Color(0, 1, 0));
}

TEST(Sampling, TrilinearLevelChoice) {
  TempDir dir;
  const Image im = random_image(64, 32, 3);
  write_png(im, dir.path / "b.png");
  TextureSpec spec;
  spec.pattern = ImagePattern{dir.path / "b.png"};
  spec.scale = Vec2(2, 1);  // footprint in texels = footprint · max(2·64, 1·32) = 128 footprint
  const Texture t(spec);
  const Vec2 uv(0.23, 0.61), st = t.map_uv(uv);
  // Footprint of 1 texel or less: the finest level.
  expect_color(t.sample(uv, 1.0 / 128), t.sample_level(st, 0), 1e-6f);
  expect_color(t.sample(uv, 0.1 / 128), t.sample_level(st, 0), 1e-6f);
  // 4 texels → level 2; 2^1.5 → halfway between levels 1 and 2.
  expect_color(t.sample(uv, 4.0 / 128), t.sample_level(st, 2), 1e-6f);
  const Color mid = 0.5f * (t.sample_level(st, 1) + t.sample_level(st, 2));
  expect_color(t.sample(uv, std::pow(2.0, 1.5) / 128), mid, 1e-5f);
  // Level 1 at a texel centre of level 1 is that texel.
  expect_color(t.sample_level(texel_center(5, 3, 32, 16), 1), t.level(1).at(5, 3), 1e-6f);
}

TEST(ImageIo, PngRoundTrip) {
  TempDir dir;
  const Image im = random_image(17, 9, 4);
  const fs::path file = dir.path / "round.png";
  write_png(im, file);
  const Image back = read_image(file);
  EXPECT_EQ(back.width, 17);
  EXPECT_EQ(back.height, 9);
  EXPECT_EQ(back.rgb, im.rgb);
  // Overwriting replaces the file and leaves no temporary behind.
  write_png(random_image(3, 2, 5), file);
  EXPECT_EQ(read_image(file).width, 3);
  int entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir.path)) ++entries;
  EXPECT_EQ(entries, 1);
}

// encode_png (which write_png and the glTF textures use) must decode to its pixels exactly,
// whatever the size, for noise and for the smooth gradients renders are made of.
TEST(ImageIo, EncodedPngDecodesToTheSamePixels) {
  TempDir dir;
  int n = 0;
  for (const auto& [w, h] : {std::pair{1, 1}, {2, 1}, {1, 5}, {17, 9}, {255, 3}, {640, 2}}) {
    for (const bool smooth : {false, true}) {
      Image im = random_image(w, h, 7 + n);
      if (smooth)
        for (int y = 0; y < h; ++y)
          for (int x = 0; x < w; ++x) im.set(x, y, Color(float(x) / w, float(y) / h, 0.5f * float(x + y) / (w + h)));
      const std::vector<unsigned char> png = encode_png(im);
      ASSERT_GT(png.size(), 8u);
      EXPECT_EQ(std::vector<unsigned char>(png.begin(), png.begin() + 8),
                (std::vector<unsigned char>{137, 80, 78, 71, 13, 10, 26, 10}));  // the PNG signature
      const fs::path file = dir.path / ("e" + std::to_string(n++) + ".png");
      std::ofstream(file, std::ios::binary).write(reinterpret_cast<const char*>(png.data()), std::streamsize(png.size()));
      const Image back = read_image(file);
      ASSERT_EQ(back.width, w);
      ASSERT_EQ(back.height, h);
      EXPECT_EQ(back.rgb, im.rgb) << w << "x" << h << (smooth ? " smooth" : " noise");
    }
  }
  EXPECT_THROW(encode_png(Image{}), RunError);
}

TEST(ImageIo, SetAndAt) {
  Image im = Image::filled(2, 1, Color(1, 0, 0.5f));
  EXPECT_EQ(im.rgb, (std::vector<unsigned char>{255, 0, 128, 255, 0, 128}));
  im.set(1, 0, Color(-1, 2, 0.2f));
  EXPECT_EQ(im.rgb[3], 0);
  EXPECT_EQ(im.rgb[4], 255);
  EXPECT_EQ(im.rgb[5], 51);
  expect_color(im.at(1, 0), Color(0, 1, 0.2f), 1e-6f);
}

// filled() copies its first texel forward in doubling runs: every size must come out whole.
TEST(ImageIo, FilledWritesEveryTexel) {
  const Color c(0.2f, 0.6f, 1.0f);
  for (const auto& [w, h] : {std::pair{0, 0}, {1, 1}, {2, 1}, {3, 1}, {5, 3}, {7, 9}, {64, 33}, {1000, 7}}) {
    const Image im = Image::filled(w, h, c);
    ASSERT_EQ(im.rgb.size(), size_t(w) * h * 3);
    for (size_t i = 0; i < im.rgb.size(); i += 3)
      ASSERT_EQ((std::array<int, 3>{im.rgb[i], im.rgb[i + 1], im.rgb[i + 2]}), (std::array<int, 3>{51, 153, 255}))
          << w << "x" << h << " texel " << i / 3;
  }
}

TEST(ImageIo, WriteFailureLeavesNoFile) {
  TempDir dir;
  const fs::path file = dir.path / "missing" / "out.png";
  EXPECT_THROW(write_png(random_image(4, 4, 6), file), RunError);
  EXPECT_FALSE(fs::exists(file));
  EXPECT_FALSE(fs::exists(dir.path / "missing"));
  EXPECT_TRUE(fs::is_empty(dir.path));
  EXPECT_THROW(write_png(Image{}, dir.path / "empty.png"), RunError);
  EXPECT_TRUE(fs::is_empty(dir.path));
}

TEST(ImageIo, BadInputNamesTheFile) {
  TempDir dir;
  const fs::path garbage = dir.path / "garbage.png";
  std::ofstream(garbage) << "this is not an image at all";
  try {
    read_image(garbage);
    FAIL() << "no exception";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_EQ(what.rfind(garbage.string() + ": cannot read image: ", 0), 0u) << what;
  }
  try {
    image_texture(dir.path / "nope.png");
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("nope.png: cannot read image"), std::string::npos) << e.what();
  }
}

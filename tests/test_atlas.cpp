// Tests of texture atlas baking: charts that never read each other's texels, pairs along their
// shared edge, the layers' blend in every texel, the per-corner mesh, the atlas's size,
// progress and cancellation.
#include "blobtex/atlas.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <random>

using namespace blobtex;

namespace {

// `quads` quads of two triangles that share an edge, then `singles` lone triangles: part q's
// uvs lie inside cell q of a checker of (quads + singles) × 1 cells (colors alternate a, b, a,
// …), well away from the cell's edges, so that any lookup that strays from its chart's
// triangles into another's texels reads the other color.
struct CellMesh {
  TriangleMesh mesh;
  Texture texture;
  std::vector<int> part;  // of each triangle
  CellMesh(int quads, int singles)
      : texture([&] {
          TextureSpec spec;
          spec.pattern = CheckerPattern{quads + singles, 1, Color(0.9f, 0.1f, 0.2f), Color(0.1f, 0.3f, 0.9f)};
          spec.wrap = Wrap::clamp;
          return spec;
        }()) {
    const int n = quads + singles;
    for (int q = 0; q < n; ++q) {
      const int base = int(mesh.positions.size()), corners = q < quads ? 4 : 3;
      // v hardly varies: the mip level follows the texture's width (n cells) along v too.
      const Vec2 uv[4] = {{0.4, 0.5}, {0.6, 0.5004}, {0.6, 0.5008}, {0.45, 0.5006}};
      for (int k = 0; k < corners; ++k) {
        mesh.positions.emplace_back(q, k == 1 || k == 2, k >= 2);
        mesh.normals.emplace_back(0, 0, 1);
        mesh.uvs.emplace_back((q + uv[k].x()) / n, uv[k].y());
      }
      mesh.triangles.emplace_back(base, base + 1, base + 2);
      part.push_back(q);
      if (corners == 4) {
        mesh.triangles.emplace_back(base, base + 2, base + 3);
        part.push_back(q);
      }
    }
  }
  RasterInput input() const {
    RasterInput in;
    in.mesh = &mesh;
    TextureLayer layer;
    layer.texture = &texture;
    layer.periodic_u = false;
    in.layers = {layer};
    return in;
  }
};

std::array<unsigned char, 3> texel(const Image& im, int x, int y) {
  const unsigned char* p = &im.rgb[(std::size_t(y) * im.width + x) * 3];
  return {p[0], p[1], p[2]};
}

std::array<unsigned char, 3> bytes(const Color& c) {
  std::array<unsigned char, 3> out{};
  for (int k = 0; k < 3; ++k) out[k] = static_cast<unsigned char>(std::lround(std::clamp(c[k], 0.0f, 1.0f) * 255));
  return out;
}

// The texels a bilinear lookup at atlas uv `st` gives a weight above 1e-9 (texel centres at
// (i + 0.5) / width; v = 0 is the image's bottom row), as (x, image row) pairs.
std::vector<std::pair<int, int>> footprint(const Image& im, const Vec2& st) {
  const double x = st.x() * im.width - 0.5, y = st.y() * im.height - 0.5;
  const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
  const double fx = x - x0, fy = y - y0;
  std::vector<std::pair<int, int>> out;
  for (int dy = 0; dy < 2; ++dy)
    for (int dx = 0; dx < 2; ++dx) {
      const double w = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy);
      if (w > 1e-9) out.emplace_back(x0 + dx, im.height - 1 - (y0 + dy));
    }
  return out;
}

}  // namespace

// Every bilinear lookup on or inside a triangle's chart (its corners, edges and interior) reads
// only texels of its own color: no chart bleeds into the other one of its cell or into the
// next cell, at the smallest cells, the largest and those where the margin grows.
TEST(Atlas, ChartsNeverReadTheirNeighboursTexels) {
  const CellMesh cells(200, 101);  // 200 pairs, 101 cells of one triangle
  const Color a(0.9f, 0.1f, 0.2f), b(0.1f, 0.3f, 0.9f);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> unit(0, 1);
  for (const int cell : {5, 6, 9, 12, 13, 24, 32, 64}) {
    AtlasSettings s;
    s.min_cell = s.max_cell = cell;
    const BakedAtlas atlas = bake_atlas(cells.input(), s);
    ASSERT_EQ(atlas.cell, cell);
    ASSERT_EQ(atlas.image.width, 18 * cell);  // 301 cells: 18 × 17
    ASSERT_EQ(atlas.image.height, 17 * cell);
    long lookups = 0;
    for (std::size_t t = 0; t < cells.mesh.triangles.size(); ++t) {
      const auto expected = bytes(cells.part[t] % 2 == 0 ? a : b);
      const Vec2* uv = &atlas.mesh.uvs[3 * t];
      std::vector<std::array<double, 3>> points = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0.5, 0.5, 0},
                                                   {0, 0.5, 0.5}, {0.5, 0, 0.5}, {1 / 3., 1 / 3., 1 / 3.}};
      for (int r = 0; r < 12; ++r) {
        double p = unit(rng), q = unit(rng);
        if (p + q > 1) p = 1 - p, q = 1 - q;
        points.push_back({1 - p - q, p, q});
      }
      for (const auto& l : points)
        for (const auto& [x, y] : footprint(atlas.image, l[0] * uv[0] + l[1] * uv[1] + l[2] * uv[2])) {
          ASSERT_EQ(texel(atlas.image, x, y), expected) << "cell " << cell << " triangle " << t << " texel " << x << "," << y;
          ++lookups;
        }
    }
    EXPECT_GT(lookups, 501 * 19);
    // The 5 grid positions without a cell mirror a neighbour: no texel is left black.
    for (std::size_t i = 0; i < atlas.image.rgb.size(); i += 3)
      ASSERT_GT(atlas.image.rgb[i] + atlas.image.rgb[i + 1] + atlas.image.rgb[i + 2], 0) << "texel " << i / 3;
  }
}

// The two triangles of a quad share a cell, their common edge laid end to end along the
// cell's diagonal: each end of it has its two atlas points on the same side of the cell, the
// margin and a texel diagonal apart.
TEST(Atlas, TrianglesThatShareAnEdgeShareACellAlongIt) {
  const CellMesh cells(50, 0);
  AtlasSettings s;
  s.min_cell = s.max_cell = 24;  // margin 2: e = 4, the hypotenuses 2e + 1 = 9 apart in x + y
  const BakedAtlas atlas = bake_atlas(cells.input(), s);
  ASSERT_EQ(atlas.image.width, 8 * 24);  // 50 cells, not 100
  for (int q = 0; q < 50; ++q) {
    // Triangles 2q = (0, 1, 2) and 2q + 1 = (0, 2, 3) share the quad's corners 0 and 2.
    const Vec2 W(atlas.image.width, atlas.image.height);
    const Vec2 a0 = atlas.mesh.uvs[6 * q + 0].cwiseProduct(W), a2 = atlas.mesh.uvs[6 * q + 2].cwiseProduct(W);
    const Vec2 b0 = atlas.mesh.uvs[6 * q + 3].cwiseProduct(W), b2 = atlas.mesh.uvs[6 * q + 4].cwiseProduct(W);
    // Each end moves up the diagonal by e along one axis and e + 1 along the other (the second
    // chart's leg is a texel shorter).
    for (const Vec2& d : {Vec2(b0 - a0), Vec2(b2 - a2)}) {
      EXPECT_NEAR(std::min(d.x(), d.y()), 4, 1e-9) << q;
      EXPECT_NEAR(std::max(d.x(), d.y()), 5, 1e-9) << q;
    }
    EXPECT_NEAR(std::floor(a0.x() / 24), std::floor(b0.x() / 24), 0) << q;  // one cell
  }
}

// Inside a chart each texel holds Σ w_l·texture_l(uv_l) / Σ w_l at its centre, the weights
// interpolated over the triangle; where they vanish, the base color.
TEST(Atlas, TexelsTakeTheLayersWeightedBlend) {
  TriangleMesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  m.uvs.assign(4, Vec2(0.3, 0.3));  // uniform cells of both checkers
  m.triangles = {{0, 1, 2}, {1, 3, 2}};
  const std::vector<float> w0 = {1, 0, 0.5f, 0}, w1 = {0, 1, 0.5f, 0};  // vertex 3: no weight at all
  TextureSpec red, green;
  red.pattern = CheckerPattern{2, 2, Color(1, 0, 0), Color(0, 0, 0)};
  green.pattern = CheckerPattern{2, 2, Color(0, 1, 0), Color(0, 0, 0)};
  const Texture tr(red), tg(green);
  RasterInput in;
  in.mesh = &m;
  in.base_color = Color(0.2f, 0.2f, 1.0f);
  in.layers = {TextureLayer{nullptr, &w0, &tr, false, false}, TextureLayer{nullptr, &w1, &tg, false, false}};
  AtlasSettings s;
  s.min_cell = s.max_cell = 11;  // no margin: corners on texel centres
  const BakedAtlas atlas = bake_atlas(in, s);
  ASSERT_EQ(atlas.image.width, 11);
  ASSERT_EQ(atlas.image.height, 11);
  int inside = 0;
  for (int t = 0; t < 2; ++t) {
    const Eigen::Vector3i tri = m.triangles[t];
    Eigen::Matrix3d corners;  // atlas uvs in texels, homogeneous
    for (int k = 0; k < 3; ++k)
      corners.col(k) << atlas.mesh.uvs[3 * t + k].x() * 11, atlas.mesh.uvs[3 * t + k].y() * 11, 1;
    for (int y = 0; y < 11; ++y)
      for (int x = 0; x < 11; ++x) {
        const Eigen::Vector3d l = corners.inverse() * Eigen::Vector3d(x + 0.5, y + 0.5, 1);
        if ((l.array() < 0).any()) continue;
        ++inside;
        const double a = l[0] * w0[tri[0]] + l[1] * w0[tri[1]] + l[2] * w0[tri[2]];
        const double g = l[0] * w1[tri[0]] + l[1] * w1[tri[1]] + l[2] * w1[tri[2]];
        const Color want = a + g > 1e-12 ? Color(float(a / (a + g)), float(g / (a + g)), 0) : in.base_color;
        const auto got = texel(atlas.image, x, 10 - y);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], want[c] * 255, 0.51) << "triangle " << t << " texel " << x << "," << y;
      }
  }
  EXPECT_GT(inside, 2 * 20);
  // The second triangle's corner 1 (vertex 3) has no weight: base color there.
  const Vec2 corner = atlas.mesh.uvs[3 + 1];
  EXPECT_EQ(texel(atlas.image, int(corner.x() * 11), 10 - int(corner.y() * 11)), bytes(in.base_color));
}

// Each triangle gets three vertices of its own, copied from its corners, in triangle order;
// the atlas fits max_side, or grows past it when min_cell needs more.
TEST(Atlas, MeshCopiesCornersAndTheAtlasFitsItsSide) {
  const CellMesh cells(0, 1000);
  TriangleMesh& src = const_cast<TriangleMesh&>(cells.mesh);
  src.normals.clear();
  for (std::size_t v = 0; v < src.positions.size(); ++v) src.normals.push_back(Vec3(0, std::sin(double(v)), std::cos(double(v))));
  std::reverse(src.triangles.begin(), src.triangles.end());  // corners out of vertex order
  AtlasSettings s;
  const BakedAtlas atlas = bake_atlas(cells.input(), s);
  ASSERT_EQ(atlas.mesh.positions.size(), 3000u);
  ASSERT_EQ(atlas.mesh.triangles.size(), 1000u);
  for (std::size_t t = 0; t < 1000; ++t) {
    EXPECT_EQ(atlas.mesh.triangles[t], Eigen::Vector3i(int(3 * t), int(3 * t + 1), int(3 * t + 2)));
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(atlas.mesh.positions[3 * t + k], src.positions[src.triangles[t][k]]);
      EXPECT_EQ(atlas.mesh.normals[3 * t + k], src.normals[src.triangles[t][k]]);
      const Vec2 uv = atlas.mesh.uvs[3 * t + k];
      EXPECT_TRUE(uv.x() > 0 && uv.x() < 1 && uv.y() > 0 && uv.y() < 1) << uv.transpose();
    }
  }
  // 1000 cells (no triangle shares an edge): 32 × 32 of 2048 / 32 = 64 texels.
  EXPECT_EQ(atlas.cell, 64);
  EXPECT_EQ(atlas.image.width, 32 * 64);
  EXPECT_EQ(atlas.image.height, 32 * 64);
  s.max_cell = 40;  // capped
  EXPECT_EQ(bake_atlas(cells.input(), s).image.width, 32 * 40);
  s.max_side = 64;  // 64 / 32 = 2 < min_cell: the atlas grows to 32 cells of 5
  const BakedAtlas small = bake_atlas(cells.input(), s);
  EXPECT_EQ(small.cell, 5);
  EXPECT_EQ(small.image.width, 32 * 5);
  s.min_cell = 4;
  EXPECT_THROW(bake_atlas(cells.input(), s), std::invalid_argument);
  RasterInput bad = cells.input();
  bad.layers[0].texture = nullptr;
  EXPECT_THROW(bake_atlas(bad, {}), std::invalid_argument);
}

TEST(Atlas, ReportsProgressAndCancels) {
  const CellMesh cells(0, 200);
  AtlasSettings s;
  std::atomic<int> reports{0};
  std::atomic<double> last{0};
  s.progress.report = [&](double f) {
    ++reports;
    double seen = last.load();
    while (f > seen && !last.compare_exchange_weak(seen, f)) {}
  };
  bake_atlas(cells.input(), s);
  EXPECT_GE(reports.load(), 1);
  EXPECT_DOUBLE_EQ(last.load(), 1.0);
  std::atomic<bool> cancel{true};
  s.progress.cancel = &cancel;
  EXPECT_THROW(bake_atlas(cells.input(), s), Cancelled);
}

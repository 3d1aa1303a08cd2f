// Tests of texture atlas baking: charts that never read each other's texels (at the finest mip
// level and the next), flat charts without overlaps or turned triangles, folded charts split,
// the layers' blend in every texel, the chart mesh's vertices, the atlas's size, progress and
// cancellation.
#include "blobtex/atlas.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <functional>
#include <numbers>
#include <random>
#include <set>

using namespace blobtex;

namespace {

// `quads` quads of two triangles that share an edge, then `singles` lone triangles, each in a
// plane of its own (so each is a chart of its own): part q's uvs lie inside cell q of a
// checker of (quads + singles) × 1 cells (colors alternate a, b, a, …), well away from the
// cell's edges, so that any lookup that strays from its chart into another's texels reads the
// other color.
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
        mesh.normals.emplace_back(1, 0, 0);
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

// A closed, outward-facing latitude–longitude sphere of radius r about c.
TriangleMesh sphere(int rings, int sectors, double r = 1, const Vec3& c = Vec3::Zero()) {
  TriangleMesh m;
  m.positions.push_back(c + Vec3(0, 0, r));
  for (int i = 1; i < rings; ++i)
    for (int j = 0; j < sectors; ++j) {
      const double th = std::numbers::pi * i / rings, ph = 2 * std::numbers::pi * j / sectors;
      m.positions.push_back(c + r * Vec3(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)));
    }
  m.positions.push_back(c + Vec3(0, 0, -r));
  const int south = int(m.positions.size()) - 1;
  const auto at = [&](int i, int j) { return 1 + (i - 1) * sectors + (j % sectors); };
  for (int j = 0; j < sectors; ++j) {
    m.triangles.emplace_back(0, at(1, j), at(1, j + 1));
    m.triangles.emplace_back(south, at(rings - 1, j + 1), at(rings - 1, j));
    for (int i = 1; i + 1 < rings; ++i) {
      m.triangles.emplace_back(at(i, j), at(i + 1, j), at(i + 1, j + 1));
      m.triangles.emplace_back(at(i, j), at(i + 1, j + 1), at(i, j + 1));
    }
  }
  for (const Vec3& p : m.positions) m.normals.push_back((p - c).normalized());
  m.uvs.assign(m.positions.size(), Vec2(0.5, 0.5));
  return m;
}

// A ramp that winds 1.5 times about the z axis and climbs slowly: every normal is near +z, and
// seen along z its last half turn covers its first.
TriangleMesh helical_ramp() {
  TriangleMesh m;
  const int radial = 4, around = 180;
  for (int j = 0; j <= around; ++j)
    for (int i = 0; i <= radial; ++i) {
      const double th = 3 * std::numbers::pi * j / around, r = 1 + double(i) / radial;
      m.positions.emplace_back(r * std::cos(th), r * std::sin(th), 0.05 * th);
    }
  const auto at = [&](int i, int j) { return j * (radial + 1) + i; };
  for (int j = 0; j < around; ++j)
    for (int i = 0; i < radial; ++i) {  // ∂/∂r × ∂/∂θ points up: counter-clockwise from above
      m.triangles.emplace_back(at(i, j), at(i + 1, j), at(i + 1, j + 1));
      m.triangles.emplace_back(at(i, j), at(i + 1, j + 1), at(i, j + 1));
    }
  m.uvs.assign(m.positions.size(), Vec2(0.5, 0.5));
  return m;
}

// A flat plate (normal +z) with a short, steep ridge raised in its middle: the ridge's faces
// lean ~72° from +z (cos 0.32), too far to join the plate's chart, though few enough to be an
// island.
TriangleMesh ridged_plate() {
  TriangleMesh m;
  const int n = 12;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) m.positions.emplace_back(i, j, j == n / 2 && i >= 5 && i <= 7 ? 3.0 : 0.0);
  const auto at = [&](int i, int j) { return j * (n + 1) + i; };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      m.triangles.emplace_back(at(i, j), at(i + 1, j), at(i + 1, j + 1));
      m.triangles.emplace_back(at(i, j), at(i + 1, j + 1), at(i, j + 1));
    }
  m.uvs.assign(m.positions.size(), Vec2(0.5, 0.5));
  return m;
}

RasterInput plain_input(const TriangleMesh& m, const Texture& texture) {
  RasterInput in;
  in.mesh = &m;
  in.layers = {TextureLayer{nullptr, nullptr, &texture, false, false}};
  return in;
}

const Texture& grey() {
  static const Texture t([] {
    TextureSpec spec;
    spec.pattern = CheckerPattern{4, 4, Color(0.7f, 0.7f, 0.7f), Color(0.3f, 0.3f, 0.3f)};
    return spec;
  }());
  return t;
}

std::array<unsigned char, 3> texel(const Image& im, int x, int y) {
  const unsigned char* p = &im.rgb[(std::size_t(y) * im.width + x) * 3];
  return {p[0], p[1], p[2]};
}

std::array<unsigned char, 3> bytes(const Color& c) {
  std::array<unsigned char, 3> out{};
  for (int k = 0; k < 3; ++k) out[k] = static_cast<unsigned char>(std::lround(std::clamp(c[k], 0.0f, 1.0f) * 255));
  return out;
}

// The finest-level texels that a bilinear lookup at atlas uv `st` reads at mip level `level`
// (box-filtered 2^level × 2^level blocks, as viewers build them; texel centres at
// (i + 0.5) / width; v = 0 is the image's bottom row), as (x, image row) pairs.
std::vector<std::pair<int, int>> footprint(const Image& im, const Vec2& st, int level = 0) {
  const int s = 1 << level;
  const double x = st.x() * im.width / s - 0.5, y = st.y() * im.height / s - 0.5;
  const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
  const double fx = x - x0, fy = y - y0;
  std::vector<std::pair<int, int>> out;
  for (int dy = 0; dy < 2; ++dy)
    for (int dx = 0; dx < 2; ++dx) {
      const double w = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy);
      if (w <= 1e-9) continue;
      for (int by = 0; by < s; ++by)
        for (int bx = 0; bx < s; ++bx) {
          const int tx = std::clamp((x0 + dx) * s + bx, 0, im.width - 1), ty = std::clamp((y0 + dy) * s + by, 0, im.height - 1);
          out.emplace_back(tx, im.height - 1 - ty);
        }
    }
  return out;
}

// Barycentric points of a triangle: corners, edge midpoints, centroid and `random` more.
std::vector<std::array<double, 3>> probe_points(std::mt19937& rng, int random) {
  std::vector<std::array<double, 3>> points = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0.5, 0.5, 0},
                                               {0, 0.5, 0.5}, {0.5, 0, 0.5}, {1 / 3., 1 / 3., 1 / 3.}};
  std::uniform_real_distribution<double> unit(0, 1);
  for (int r = 0; r < random; ++r) {
    double p = unit(rng), q = unit(rng);
    if (p + q > 1) p = 1 - p, q = 1 - q;
    points.push_back({1 - p - q, p, q});
  }
  return points;
}

// The atlas triangle t's corners in texels.
std::array<Vec2, 3> texel_corners(const BakedAtlas& a, int t) {
  std::array<Vec2, 3> q;
  for (int k = 0; k < 3; ++k)
    q[size_t(k)] = a.mesh.uvs[size_t(a.mesh.triangles[size_t(t)][k])].cwiseProduct(Vec2(a.image.width, a.image.height));
  return q;
}

double signed_area(const std::array<Vec2, 3>& q) {
  const Vec2 e1 = q[1] - q[0], e2 = q[2] - q[0];
  return (e1.x() * e2.y() - e1.y() * e2.x()) / 2;
}

// How many atlas triangles hold each texel centre strictly inside (the largest count).
int most_covered(const BakedAtlas& a) {
  std::vector<int> count(std::size_t(a.image.width) * std::size_t(a.image.height), 0);
  int most = 0;
  for (std::size_t t = 0; t < a.mesh.triangles.size(); ++t) {
    const std::array<Vec2, 3> q = texel_corners(a, int(t));
    const double area2 = 2 * signed_area(q);
    if (!(std::abs(area2) > 1e-12)) continue;
    const Vec2 lo = q[0].cwiseMin(q[1]).cwiseMin(q[2]), hi = q[0].cwiseMax(q[1]).cwiseMax(q[2]);
    for (int y = std::max(0, int(lo.y()) - 1); y <= std::min(a.image.height - 1, int(hi.y()) + 1); ++y)
      for (int x = std::max(0, int(lo.x()) - 1); x <= std::min(a.image.width - 1, int(hi.x()) + 1); ++x) {
        const Vec2 p(x + 0.5, y + 0.5);
        bool in = true;
        for (int k = 0; k < 3 && in; ++k) {
          const Vec2 e = q[size_t((k + 1) % 3)] - q[size_t(k)], d = p - q[size_t(k)];
          in = (e.x() * d.y() - e.y() * d.x()) / area2 > 1e-7;
        }
        if (in) most = std::max(most, ++count[std::size_t(y) * a.image.width + x]);
      }
  }
  return most;
}

}  // namespace

// Every bilinear lookup on or inside a triangle's chart (its corners, edges and interior) reads
// only texels of its own color, at the finest level with any gutter and at the next level too
// with a gutter of 2 or more; and the background between charts holds no black.
TEST(Atlas, ChartsNeverReadTheirNeighboursTexels) {
  const CellMesh cells(200, 101);  // 200 quads, 101 lone triangles: 301 charts
  const Color a(0.9f, 0.1f, 0.2f), b(0.1f, 0.3f, 0.9f);
  std::mt19937 rng(7);
  struct Case {
    int gutter;
    double edge;  // texels along the median edge
  };
  for (const Case c : {Case{1, 3}, Case{1, 10}, Case{2, 5}, Case{4, 16}, Case{4, 64}, Case{8, 21}}) {
    AtlasSettings s;
    s.gutter = c.gutter;
    s.max_edge_texels = c.edge;
    const BakedAtlas atlas = bake_atlas(cells.input(), s);
    ASSERT_EQ(atlas.charts, 301);
    ASSERT_EQ(atlas.image.width % 4 + atlas.image.height % 4, 0);
    long lookups = 0;
    for (std::size_t t = 0; t < cells.mesh.triangles.size(); ++t) {
      const auto expected = bytes(cells.part[t] % 2 == 0 ? a : b);
      const Eigen::Vector3i& tri = atlas.mesh.triangles[t];
      const Vec2 uv[3] = {atlas.mesh.uvs[size_t(tri[0])], atlas.mesh.uvs[size_t(tri[1])], atlas.mesh.uvs[size_t(tri[2])]};
      for (const auto& l : probe_points(rng, 12))
        for (int level = 0; level <= (c.gutter >= 2 ? 1 : 0); ++level)
          for (const auto& [x, y] : footprint(atlas.image, l[0] * uv[0] + l[1] * uv[1] + l[2] * uv[2], level)) {
            ASSERT_EQ(texel(atlas.image, x, y), expected)
                << "gutter " << c.gutter << " level " << level << " triangle " << t << " texel " << x << "," << y;
            ++lookups;
          }
    }
    EXPECT_GT(lookups, 501 * 19);
    for (std::size_t i = 0; i < atlas.image.rgb.size(); i += 3)
      ASSERT_GT(atlas.image.rgb[i] + atlas.image.rgb[i + 1] + atlas.image.rgb[i + 2], 0) << "texel " << i / 3;
  }
}

// The charts lie flat: no atlas triangle turns over or covers another, none is stretched (an
// orthographic projection only shortens, keeping 0.35 of a width or more, here too where a small
// steep ridge could have joined its plate's chart), and a sphere needs about a chart per axis
// direction.
TEST(Atlas, ChartsLieFlatWithoutOverlapsOrTurnedTriangles) {
  TriangleMesh two = sphere(24, 48);
  const TriangleMesh other = sphere(16, 32, 0.6, Vec3(1.1, 0.2, 0));  // a second, intersecting body
  const int offset = int(two.positions.size());
  two.positions.insert(two.positions.end(), other.positions.begin(), other.positions.end());
  two.normals.insert(two.normals.end(), other.normals.begin(), other.normals.end());
  two.uvs.insert(two.uvs.end(), other.uvs.begin(), other.uvs.end());
  for (const Eigen::Vector3i& t : other.triangles) two.triangles.push_back(t + Eigen::Vector3i::Constant(offset));
  const std::vector<TriangleMesh> meshes = {sphere(24, 48), two, ridged_plate()};
  for (const TriangleMesh& mesh : meshes) {
    const TriangleMesh* m = &mesh;
    const BakedAtlas atlas = bake_atlas(plain_input(*m, grey()));
    if (m == &meshes[0]) {
      EXPECT_TRUE(atlas.charts >= 6 && atlas.charts <= 8) << atlas.charts;
    } else if (m == &meshes[1]) {
      EXPECT_TRUE(atlas.charts >= 12 && atlas.charts <= 20) << atlas.charts;
    } else {
      EXPECT_GE(atlas.charts, 3);  // the plate, and the ridge's two sides
    }
    for (std::size_t t = 0; t < m->triangles.size(); ++t) {
      const std::array<Vec2, 3> q = texel_corners(atlas, int(t));
      const Eigen::Vector3i& tri = m->triangles[t];
      const Vec3 n = (m->positions[size_t(tri[1])] - m->positions[size_t(tri[0])])
                         .cross(m->positions[size_t(tri[2])] - m->positions[size_t(tri[0])]);
      const double ratio = signed_area(q) / (n.norm() / 2 * atlas.density * atlas.density);
      EXPECT_GE(ratio, 0.35) << "triangle " << t << " (negative: turned over)";
      EXPECT_LE(ratio, 1 + 1e-9) << "triangle " << t;
      for (int k = 0; k < 3; ++k) {
        const double flat = (q[size_t((k + 1) % 3)] - q[size_t(k)]).norm();
        const double real = (m->positions[size_t(tri[(k + 1) % 3])] - m->positions[size_t(tri[k])]).norm();
        EXPECT_LE(flat, real * atlas.density * (1 + 1e-9)) << "triangle " << t << " edge " << k;
      }
    }
    EXPECT_EQ(most_covered(atlas), 1);
  }
}

// A surface that folds over itself along its charts' direction (a ramp winding 1.5 turns) is
// cut into charts that do not: no texel centre lies in two triangles.
TEST(Atlas, FoldedChartsAreSplit) {
  const TriangleMesh ramp = helical_ramp();
  const BakedAtlas atlas = bake_atlas(plain_input(ramp, grey()));
  EXPECT_GE(atlas.charts, 2);
  EXPECT_LE(atlas.charts, 8);
  EXPECT_EQ(most_covered(atlas), 1);
  for (std::size_t t = 0; t < ramp.triangles.size(); ++t) EXPECT_GT(signed_area(texel_corners(atlas, int(t))), 0) << t;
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
  s.max_edge_texels = 11;  // the median edge is 1: 11 texels a unit
  const BakedAtlas atlas = bake_atlas(in, s);
  ASSERT_EQ(atlas.charts, 1);
  ASSERT_DOUBLE_EQ(atlas.density, 11);
  ASSERT_EQ(atlas.image.width, 20);  // 11 + 2 × 4 gutter, rounded up to 4
  ASSERT_EQ(atlas.image.height, 20);
  const int H = atlas.image.height;
  int inside = 0;
  for (int t = 0; t < 2; ++t) {
    const Eigen::Vector3i tri = m.triangles[t];
    const std::array<Vec2, 3> q = texel_corners(atlas, t);
    Eigen::Matrix3d corners;  // homogeneous
    for (int k = 0; k < 3; ++k) corners.col(k) << q[size_t(k)], 1;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < atlas.image.width; ++x) {
        const Eigen::Vector3d l = corners.inverse() * Eigen::Vector3d(x + 0.5, y + 0.5, 1);
        if ((l.array() < 0).any()) continue;
        ++inside;
        const double a = l[0] * w0[tri[0]] + l[1] * w0[tri[1]] + l[2] * w0[tri[2]];
        const double g = l[0] * w1[tri[0]] + l[1] * w1[tri[1]] + l[2] * w1[tri[2]];
        const Color want = a + g > 1e-12 ? Color(float(a / (a + g)), float(g / (a + g)), 0) : in.base_color;
        const auto got = texel(atlas.image, x, H - 1 - y);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], want[c] * 255, 0.51) << "triangle " << t << " texel " << x << "," << y;
      }
  }
  EXPECT_EQ(inside, 121 + 11);  // 11 × 11 texel centres; the 11 on the shared diagonal in both
  // Past vertex 3 (no weight), in the gutter: the texels take its color, the base color.
  const Vec2 corner = atlas.mesh.uvs[size_t(atlas.mesh.triangles[1][1])].cwiseProduct(Vec2(atlas.image.width, H));
  EXPECT_EQ(texel(atlas.image, int(corner.x()) + 1, H - 1 - (int(corner.y()) + 1)), bytes(in.base_color));
}

// The mesh keeps the source's triangles in order, with a vertex per source vertex and chart
// (positions and normals copied); the atlas fits max_side at the largest density that does,
// takes max_edge_texels when that fits, grows past max_side for min_edge_texels, and refuses
// settings out of range.
TEST(Atlas, MeshSharesVerticesWithinChartsAndTheAtlasFitsItsSide) {
  const TriangleMesh src = sphere(20, 40);
  const BakedAtlas atlas = bake_atlas(plain_input(src, grey()));
  ASSERT_EQ(atlas.mesh.triangles.size(), src.triangles.size());
  EXPECT_GT(atlas.mesh.positions.size(), src.positions.size());
  EXPECT_LT(atlas.mesh.positions.size(), src.positions.size() * 5 / 4);
  std::set<std::pair<int, int>> copies;  // (source vertex, atlas vertex)
  for (std::size_t t = 0; t < src.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const int v = src.triangles[t][k], a = atlas.mesh.triangles[t][k];
      EXPECT_EQ(atlas.mesh.positions[size_t(a)], src.positions[size_t(v)]);
      EXPECT_EQ(atlas.mesh.normals[size_t(a)], src.normals[size_t(v)]);
      const Vec2 uv = atlas.mesh.uvs[size_t(a)];
      EXPECT_TRUE(uv.x() > 0 && uv.x() < 1 && uv.y() > 0 && uv.y() < 1) << uv.transpose();
      copies.emplace(v, a);
    }
  EXPECT_EQ(copies.size(), atlas.mesh.positions.size());  // each atlas vertex copies one source vertex
  // The default 2048 is not reached at 64 texels a median edge.
  double edges = 0;
  std::vector<double> lengths;
  for (const auto& t : src.triangles)
    for (int k = 0; k < 3; ++k) lengths.push_back((src.positions[size_t(t[k])] - src.positions[size_t(t[(k + 1) % 3])]).norm());
  std::nth_element(lengths.begin(), lengths.begin() + std::ptrdiff_t(lengths.size() / 2), lengths.end());
  edges = lengths[lengths.size() / 2];
  EXPECT_NEAR(atlas.density, 64 / edges, 1e-9 * atlas.density);
  EXPECT_LT(std::max(atlas.image.width, atlas.image.height), 2048);
  AtlasSettings s;
  s.max_side = 256;  // fits 256, and nearly fills it
  const BakedAtlas small = bake_atlas(plain_input(src, grey()), s);
  EXPECT_LE(std::max(small.image.width, small.image.height), 256);
  EXPECT_GE(std::max(small.image.width, small.image.height), 236);
  EXPECT_LT(small.density, atlas.density);
  s.max_side = 16;  // below 2 texels a median edge: grows past the side
  const BakedAtlas grown = bake_atlas(plain_input(src, grey()), s);
  EXPECT_NEAR(grown.density, 2 / edges, 1e-9 * grown.density);
  EXPECT_GT(std::max(grown.image.width, grown.image.height), 16);
  s.min_edge_texels = 1e4;  // would need far more than 16384²
  s.max_edge_texels = 1e4;
  EXPECT_THROW(bake_atlas(plain_input(src, grey()), s), std::invalid_argument);
  for (const auto& bad : std::vector<std::function<void(AtlasSettings&)>>{
           [](AtlasSettings& b) { b.gutter = 0; }, [](AtlasSettings& b) { b.gutter = 65; },
           [](AtlasSettings& b) { b.max_side = 15; }, [](AtlasSettings& b) { b.min_edge_texels = 0; },
           [](AtlasSettings& b) { b.min_edge_texels = 100; }, [](AtlasSettings& b) { b.max_edge_texels = NAN; }}) {
    AtlasSettings b;
    bad(b);
    EXPECT_THROW(bake_atlas(plain_input(src, grey()), b), std::invalid_argument);
  }
  RasterInput no_texture = plain_input(src, grey());
  no_texture.layers[0].texture = nullptr;
  EXPECT_THROW(bake_atlas(no_texture, {}), std::invalid_argument);
  const TriangleMesh empty;
  const BakedAtlas none = bake_atlas(plain_input(empty, grey()));
  EXPECT_EQ(none.charts, 0);
  EXPECT_TRUE(none.mesh.positions.empty());
  EXPECT_EQ(none.image.width * none.image.height, 16);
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

// Scene to outputs: seams and poles of exported meshes, glTF and layered PLY files.
#include "blobtex/pipeline.hpp"
#include "blobtex/scene.hpp"

#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <filesystem>
#include <fstream>

using namespace blobtex;
namespace fs = std::filesystem;

namespace {

Scene sphere_mapped_blob(const std::string& method = "single") {
  return parse_scene(R"({"blobtex": 1,
    "textures": {"c": {"checker": {"cells": [16, 8]}}, "d": {"checker": {"cells": [4, 4], "colors": ["#000000", "#00ff00"]}}},
    "model": {"blend": [{"point": {"center": [0, 0, 0], "radius": 1}},
                        {"point": {"center": [0.5, 0, 0], "radius": 0.8}}]},
    "texturing": {"method": ")" + method + R"(", "support": {"sphere": {"center": [0, 0, 0], "radius": 1.2}}, "texture": "c"},
    "mesh": {"resolution": 40}})",
                     "inline.json");
}

fs::path temp(const std::string& name) { return fs::temp_directory_path() / ("blobtex-pipeline-" + name); }

double u_span(const TriangleMesh& m, const Eigen::Vector3i& t) {
  const double a = m.uvs[t[0]].x(), b = m.uvs[t[1]].x(), c = m.uvs[t[2]].x();
  return std::max({a, b, c}) - std::min({a, b, c});
}

}  // namespace

TEST(Seams, ExportedAndRenderedTrianglesNeverSpanMoreThanHalfTheTexture) {
  const Scene scene = sphere_mapped_blob();
  const TexturedMesh t = build_textured_mesh(scene, {});
  ASSERT_TRUE(t.periodic);
  long straddling = 0;
  for (const auto& tri : t.mesh.triangles) straddling += u_span(t.mesh, tri) > 0.5;
  EXPECT_GT(straddling, 10);  // the raw map has a seam: the check below can fail
  const TriangleMesh split = split_seams(t.mesh, true);
  EXPECT_GT(split.positions.size(), t.mesh.positions.size());
  // The only triangles allowed a wide u span are the few the pole axis passes through, where
  // every u meets (no unwrapping can help there); they must sit at the poles.
  auto near_pole = [](const TriangleMesh& m, const Eigen::Vector3i& tri) {
    const double v = (m.uvs[tri[0]].y() + m.uvs[tri[1]].y() + m.uvs[tri[2]].y()) / 3;
    return v < 0.05 || v > 0.95;
  };
  int wide = 0;
  for (const auto& tri : split.triangles)
    if (u_span(split, tri) > 0.5) {
      ++wide;
      EXPECT_TRUE(near_pole(split, tri));
    }
  EXPECT_LE(wide, 8);
  // What the renderer draws: every triangle unwrapped per triangle.
  int wide_drawn = 0;
  for (const auto& tri : t.mesh.triangles) {
    std::array<Vec2, 3> uv = {t.mesh.uvs[tri[0]], t.mesh.uvs[tri[1]], t.mesh.uvs[tri[2]]};
    unwrap_triangle_uv(uv);
    const double lo = std::min({uv[0].x(), uv[1].x(), uv[2].x()}), hi = std::max({uv[0].x(), uv[1].x(), uv[2].x()});
    if (hi - lo > 0.5) {
      ++wide_drawn;
      EXPECT_TRUE(near_pole(t.mesh, tri));
    }
  }
  EXPECT_LE(wide_drawn, 8);
  // Splitting keeps the geometry: same triangle count and positions.
  EXPECT_EQ(split.triangles.size(), t.mesh.triangles.size());
  for (std::size_t k = 0; k < split.triangles.size(); ++k)
    for (int c = 0; c < 3; ++c)
      ASSERT_EQ(split.positions[split.triangles[k][c]], t.mesh.positions[t.mesh.triangles[k][c]]);
}

TEST(Export, GlbHoldsTheMeshUvsAndTexture) {
  const Scene scene = sphere_mapped_blob();
  const TexturedMesh t = build_textured_mesh(scene, {});
  const fs::path path = temp("mesh.glb");
  export_textured_mesh(scene, t, path);
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&model, &err, &warn, path.string())) << err;
  const TriangleMesh split = split_seams(t.mesh, true);
  ASSERT_EQ(model.meshes.size(), 1u);
  const auto& prim = model.meshes[0].primitives[0];
  EXPECT_EQ(model.accessors[prim.attributes.at("POSITION")].count, split.positions.size());
  EXPECT_EQ(model.accessors[prim.attributes.at("TEXCOORD_0")].count, split.positions.size());
  EXPECT_EQ(model.accessors[prim.indices].count, 3 * split.triangles.size());
  ASSERT_EQ(model.images.size(), 1u);
  EXPECT_EQ(model.images[0].width, Texture(scene.textures.at("c")).width());
  fs::remove(path);
}

TEST(Export, ColorBlendGoesToLayeredPlyAndObjIsRefused) {
  Scene scene = sphere_mapped_blob("color-blend");
  scene.model.children[1].texture = "d";
  const TexturedMesh t = build_textured_mesh(scene, {});
  ASSERT_EQ(t.texturing.layers.size(), 2u);
  EXPECT_THROW(export_textured_mesh(scene, t, temp("cb.obj")), InputError);
  EXPECT_FALSE(fs::exists(temp("cb.obj")));
  const fs::path ply = temp("cb.ply");
  export_textured_mesh(scene, t, ply);
  std::ifstream in(ply, std::ios::binary);
  std::string header, line;
  while (std::getline(in, line) && line != "end_header") header += line + "\n";
  for (const char* p : {"property float u0", "property float v0", "property float w0", "property float u1", "property float w1"})
    EXPECT_NE(header.find(p), std::string::npos) << p;
  EXPECT_NE(header.find("element vertex " + std::to_string(t.mesh.positions.size())), std::string::npos);
  // Vertex weights sum to 1.
  std::vector<float> row(12);
  for (std::size_t v = 0; v < t.mesh.positions.size(); ++v) {
    in.read(reinterpret_cast<char*>(row.data()), row.size() * sizeof(float));
    ASSERT_NEAR(row[8] + row[11], 1.0f, 1e-5f);
  }
  fs::remove(ply);
}

// Scene to outputs: seams and poles of exported meshes, glTF and layered PLY files.
#include "blobtex/atlas.hpp"
#include "blobtex/pipeline.hpp"
#include "blobtex/raytrace.hpp"
#include "blobtex/scene.hpp"
#include "pipeline/gltf.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <tiny_gltf.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <set>
#include <sstream>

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

// sphere_mapped_blob under color-blend with a texture of its own on the second point: two layers.
Scene two_layer_blob() {
  Scene scene = sphere_mapped_blob("color-blend");
  scene.model.children[1].texture = "d";
  return scene;
}

fs::path temp(const std::string& name) { return fs::temp_directory_path() / ("blobtex-pipeline-" + name); }

// The mesh as an export splits it for a texture that ends (clamp, border) on a sphere: each
// vertex's (u,v) at its copy nearest the texture's centre, then the seams split.
TriangleMesh split_at_nearest_copies(const TexturedMesh& t, const UvPlacement& placement) {
  TriangleMesh m = t.mesh;
  for (Vec2& uv : m.uvs) uv = nearest_copy(uv, placement_centre(placement), true, false);
  return split_seams(m, t.periodic, t.poles);
}

// Reads a .glb back with tinygltf; false (and the loader's message as a test failure) when it cannot.
bool load_glb(const fs::path& path, tinygltf::Model& model) {
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  const bool ok = loader.LoadBinaryFromFile(&model, &err, &warn, path.string());
  EXPECT_TRUE(ok) << path << ": " << err;
  return ok;
}

double u_span(const TriangleMesh& m, const Eigen::Vector3i& t) {
  const double a = m.uvs[t[0]].x(), b = m.uvs[t[1]].x(), c = m.uvs[t[2]].x();
  return std::max({a, b, c}) - std::min({a, b, c});
}

}  // namespace

// A cylinder support has no poles, and its v runs past 0 and 1 (a segment's end caps send their
// particles far along the axis): the seam split must not take those vertices for poles, or the
// triangles around a cap's tip keep a u span of most of the texture (a viewer then shows the
// whole texture squeezed into each of them).
// Only the textures something uses are built (a fuzzed scene defined 5 000 unused checkers, ~1 MB
// each): texturing's and the nodes'.
TEST(Texturing, OnlyUsedTexturesAreBuilt) {
  std::string defined;
  for (int i = 0; i < 50; ++i) defined += R"("unused)" + std::to_string(i) + R"(": {"checker": {}}, )";
  const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {)" + defined + R"("c": {"checker": {}}, "d": {"checker": {}}},
      "model": {"blend": [{"point": {"center": [0, 0, 0], "radius": 1}, "texture": "d"},
                          {"point": {"center": [1, 0, 0], "radius": 1}}]},
      "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 2}}, "texture": "c"}})",
                                  "used.json");
  const TextureSet textures = load_textures(scene);
  EXPECT_EQ(textures.size(), 2u);
  EXPECT_EQ(textures.count("c") + textures.count("d"), 2u);
}

// A support that neither encloses any of the surface nor lies inside it is bad input (DESIGN
// §5): one error naming the file and the support's pointer, before any particle runs; one that
// lies inside the object, or cuts it, is fine.
TEST(Texturing, ASupportThatNoParticleCanReachIsAnInputError) {
  const auto expect_error = [](const std::string& text, const std::string& pointer) {
    const Scene scene = parse_scene(text, "far.json");
    for (const bool ray : {false, true}) {  // the mesh's pipeline and the ray tracer's
      try {
        if (ray) render_ray_traced(scene, 0, 16, 12);
        else build_textured_mesh(scene, {});
        ADD_FAILURE() << "no error for " << pointer << (ray ? " (ray tracer)" : "");
      } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find("far.json: " + pointer + ": the support neither encloses"), std::string::npos)
            << e.what();
      }
    }
  };
  const std::string point = R"({"point": {"center": [0, 0, 0], "radius": 1}})";
  const std::string head = R"({"blobtex": 1, "textures": {"c": {"checker": {}}}, "mesh": {"resolution": 24}, )";
  expect_error(head + R"("model": )" + point +
                   R"(, "texturing": {"support": {"sphere": {"center": [100, 100, 100], "radius": 1}}, "texture": "c"}})",
               "/texturing/support");
  expect_error(head + R"("model": )" + point +
                   R"(, "texturing": {"support": {"plane": {"point": [0, 0, -100], "normal": [0, 0, 1], "extent": 1}}, "texture": "c"}})",
               "/texturing/support");
  expect_error(head + R"("model": {"blend": [
      {"point": {"center": [-0.8, 0, 0], "radius": 1.8}, "texture": "c", "support": {"sphere": {"center": [-0.8, 0, 0], "radius": 1.6}}},
      {"point": {"center": [0.8, 0, 0], "radius": 1.8}, "texture": "c", "support": {"sphere": {"center": [50, 50, 50], "radius": 0.1}}}]},
    "texturing": {"method": "color-blend"}})",
               "/model/blend/1/support");
  expect_error(head + R"("model": )" + point +
                   R"(, "texturing": {"method": "transform-blend", "support": {"sphere": {"center": [9, 0, 0], "radius": 1}}, "texture": "c"}})",
               "/texturing/support");
  // Inside the object (a small sphere at its centre), and cutting it: no error.
  for (const char* support : {R"({"sphere": {"center": [0, 0, 0], "radius": 0.2}})",
                              R"({"plane": {"point": [0, 0, 0], "normal": [0, 0, 1], "extent": 1}})"}) {
    const Scene scene = parse_scene(head + R"("model": )" + point + R"(, "texturing": {"support": )" + support +
                                        R"(, "texture": "c"}})",
                                    "near.json");
    const TexturedMesh t = build_textured_mesh(scene, {});
    EXPECT_GT(t.texturing.counts.reached, 0) << support;
  }
}

// Nothing in the pipeline has an absolute length (found by fuzzing): a point 1e-20 across is
// meshed and textured as one of radius 1 is, none lost, where an absolute pad on its bounds left
// the grid one cell across it and rk45's fixed 1e-12 floor on its steps lost its particles.
TEST(Texturing, ATinySceneIsTexturedAsALargeOne) {
  const auto scene = [](double size) {
    const auto text = [](double x) {
      std::ostringstream out;
      out << x;
      return out.str();
    };
    const std::string r = text(size), c = text(0.3 * size), s = text(0.1 * size);
    return parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}}}, "mesh": {"resolution": 24},
        "model": {"point": {"center": [)" + c + R"(, 0, 0], "radius": )" + r + R"(}},
        "texturing": {"support": {"sphere": {"center": [)" + c + R"(, 0, 0], "radius": )" + s + R"(}}, "texture": "c"}})",
                       "tiny.json");
  };
  const TexturedMesh large = build_textured_mesh(scene(1), PipelineSettings{});
  const TexturedMesh tiny = build_textured_mesh(scene(1e-20), PipelineSettings{});
  EXPECT_EQ(tiny.mesh.positions.size(), large.mesh.positions.size());
  EXPECT_EQ(tiny.texturing.counts.lost, 0);
}

// A particle coasting from 1e10 away towards a small part's capsule meets it on a stride's chord
// (found by fuzzing: the giraffe with a leg's radius 1e11): where its entry point was asked again
// along the unit direction, rounding missed the capsule and put the hit, and the exported (u,v)
// of that part, at infinity.
TEST(Texturing, ACoastingParticleFarFromASmallSupportHitsItAtAFinitePoint) {
  const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"a": {"skin": {}}, "b": {"skin": {}}},
      "model": {"blend": [
        {"segment": {"a": [-0.75, -0.28, -0.1], "b": [-0.75, -0.28, -2], "radius": 1e11, "radius_b": 0.16}, "texture": "a",
         "support": {"capsule": {"a": [-0.75, -0.28, -0.1], "b": [-0.75, -0.28, -2], "radius": 0.048}}},
        {"segment": {"a": [-0.95, 0, 0.1], "b": [-1.35, 0, -0.8], "radius": 0.08}, "texture": "b",
         "support": {"capsule": {"a": [-0.95, 0, 0.1], "b": [-1.35, 0, -0.8], "radius": 0.024}}}]},
      "texturing": {"method": "color-blend"}, "mesh": {"resolution": 24}})",
                                  "far-leg.json");
  const TexturedMesh t = build_textured_mesh(scene, PipelineSettings{});
  ASSERT_EQ(t.texturing.layers.size(), 2u);
  for (const UvLayer& layer : t.texturing.layers)
    for (const Vec2& uv : layer.uvs) ASSERT_TRUE(uv.allFinite()) << layer.texture;
}

// A thin part's own cylinder inside it (a limb's, under color-blend) lies inside the object,
// though a cylinder is infinite for crossings and its points nearest the rest of the surface
// lie far outside: reachable, for both pipelines, at any mesh resolution.
TEST(Texturing, AThinPartsOwnCylinderInsideItIsReachable) {
  const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}}}, "mesh": {"resolution": 24},
      "model": {"blend": [
        {"point": {"center": [0, 0, 0], "radius": 1}, "texture": "c", "support": {"sphere": {"center": [0, 0, 0], "radius": 0.3}}},
        {"segment": {"a": [1.2, 0, 0], "b": [2.2, 0, 1], "radius": 0.2}, "texture": "c",
         "support": {"cylinder": {"center": [1.7, 0, 0.5], "axis": [1, 0, 1], "radius": 0.02, "height": 1.6}}}]},
      "texturing": {"method": "color-blend", "trace_field": "own"}})",
                                  "limb.json");
  for (const int resolution : {24, 32, 64}) {
    PipelineSettings ps;
    ps.resolution = resolution;
    const TexturedMesh t = build_textured_mesh(scene, ps);
    EXPECT_EQ(t.texturing.counts.lost, 0) << resolution;
  }
  const RayImage r = render_ray_traced(scene, 0, 32, 24);  // its check meshes the surface at 32 cells
  EXPECT_GT(r.stats.hits, 0);
}

TEST(Seams, CylinderCapsAreSplitWithoutThePoleRule) {
  Scene scene = load_scene(fs::path(BLOBTEX_SOURCE_DIR) / "scenes/primitives/segment.json");
  PipelineSettings ps;
  ps.resolution = 40;
  const TexturedMesh t = build_textured_mesh(scene, ps);
  ASSERT_TRUE(t.periodic);
  ASSERT_FALSE(t.poles);
  long outside = 0;
  for (const Vec2& uv : t.mesh.uvs) outside += uv.y() < 0 || uv.y() > 1;
  EXPECT_GT(outside, 20);  // the caps' particles reach T beyond the cylinder's height
  const auto wide = [](const TriangleMesh& m) {
    long n = 0;
    for (const auto& tri : m.triangles) n += u_span(m, tri) > 0.5;
    return n;
  };
  EXPECT_GT(wide(split_seams(t.mesh, true, true)), 10);  // the pole rule leaves them unsplit
  EXPECT_EQ(wide(split_seams(t.mesh, t.periodic, t.poles)), 0);
  // And the exported file is split the same way.
  const fs::path obj = temp("segment.obj");
  export_textured_mesh(scene, t, obj);
  std::ifstream in(obj);
  std::vector<double> u;
  long wide_faces = 0, faces = 0;
  for (std::string line; std::getline(in, line);) {
    std::istringstream ls(line);
    std::string tag;
    ls >> tag;
    if (tag == "vt") {
      double a = 0;
      ls >> a;
      u.push_back(a);
    } else if (tag == "f") {
      double lo = 1e300, hi = -1e300;
      for (std::string corner; ls >> corner;) {
        const double a = u.at(std::stoul(corner.substr(corner.find('/') + 1)) - 1);
        lo = std::min(lo, a), hi = std::max(hi, a);
      }
      ++faces;
      wide_faces += hi - lo > 0.5;
    }
  }
  EXPECT_EQ(faces, long(t.mesh.triangles.size()));
  EXPECT_EQ(wide_faces, 0);
  for (const char* f : {"segment.obj", "segment.mtl", "segment_texture.png"}) fs::remove(temp(f));
}

TEST(Seams, ExportedAndRenderedTrianglesNeverSpanMoreThanHalfTheTexture) {
  const Scene scene = sphere_mapped_blob();
  const TexturedMesh t = build_textured_mesh(scene, {});
  ASSERT_TRUE(t.periodic);
  long straddling = 0;
  for (const auto& tri : t.mesh.triangles) straddling += u_span(t.mesh, tri) > 0.5;
  EXPECT_GT(straddling, 10);  // the raw map has a seam: the check below can fail
  const TriangleMesh split = split_seams(t.mesh, true, true);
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
  ASSERT_TRUE(load_glb(path, model));
  const TriangleMesh split = split_seams(t.mesh, true, true);
  ASSERT_EQ(model.meshes.size(), 1u);
  const auto& prim = model.meshes[0].primitives[0];
  EXPECT_EQ(model.accessors[prim.attributes.at("POSITION")].count, split.positions.size());
  EXPECT_EQ(model.accessors[prim.attributes.at("TEXCOORD_0")].count, split.positions.size());
  const tinygltf::Accessor& indices = model.accessors[prim.indices];
  EXPECT_EQ(indices.count, 3 * split.triangles.size());
  // Fewer than 65 535 vertices: 16-bit indices, the triangles' own.
  ASSERT_EQ(indices.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
  const tinygltf::BufferView& iv = model.bufferViews[indices.bufferView];
  const auto* index = reinterpret_cast<const std::uint16_t*>(model.buffers[iv.buffer].data.data() + iv.byteOffset +
                                                             indices.byteOffset);
  for (std::size_t t = 0; t < split.triangles.size(); ++t)
    for (int c = 0; c < 3; ++c) ASSERT_EQ(index[3 * t + c], split.triangles[t][c]) << t;
  ASSERT_EQ(model.images.size(), 1u);
  EXPECT_EQ(model.images[0].width, Texture(scene.textures.at("c")).width());
  // The container (written by us around tinygltf's JSON, glTF 2.0 §4.4): "glTF", version 2, the
  // file's length; a JSON chunk padded to 4 bytes, whose buffer is the BIN chunk that follows.
  std::ifstream file(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  const auto word = [&](std::size_t at) {
    std::uint32_t w = 0;
    std::memcpy(&w, bytes.data() + at, 4);
    return w;
  };
  ASSERT_GT(bytes.size(), 28u);
  EXPECT_EQ(bytes.substr(0, 4), "glTF");
  EXPECT_EQ(word(4), 2u);
  EXPECT_EQ(word(8), bytes.size());
  const std::uint32_t json_bytes = word(12);
  EXPECT_EQ(json_bytes % 4, 0u);
  EXPECT_EQ(word(16), 0x4E4F534Au);
  const nlohmann::json json = nlohmann::json::parse(bytes.substr(20, json_bytes));
  const std::size_t bin = 20 + std::size_t(json_bytes);
  ASSERT_EQ(word(bin + 4), 0x004E4942u);
  EXPECT_EQ(word(bin) % 4, 0u);
  EXPECT_EQ(bin + 8 + word(bin), bytes.size());
  const std::size_t length = json.at("buffers").at(0).at("byteLength");
  EXPECT_LE(length, word(bin));
  EXPECT_GT(length + 4, word(bin));
  EXPECT_EQ(length, model.buffers[0].data.size());
  EXPECT_FALSE(json["buffers"][0].contains("uri"));
  fs::remove(path);
}

// 65 535 vertices and more: 32-bit indices (glTF forbids an index of the type's largest value).
TEST(Export, GlbOfALargeMeshKeeps32BitIndices) {
  TexturedMesh t;
  const int nu = 300, nv = 219;  // 65 700 vertices
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      t.mesh.positions.emplace_back(i, j, 0);
      t.mesh.normals.emplace_back(0, 0, 1);
    }
  for (int j = 0; j + 1 < nv; ++j)
    for (int i = 0; i + 1 < nu; ++i) t.mesh.triangles.emplace_back(j * nu + i, j * nu + i + 1, (j + 1) * nu + i + 1);
  const fs::path path = temp("large.glb");
  export_textured_mesh(parse_scene(R"({"blobtex": 1, "model": {"point": {"center": [0, 0, 0], "radius": 1}}})", "x.json"),
                       t, path);
  tinygltf::Model model;
  ASSERT_TRUE(load_glb(path, model));
  const tinygltf::Accessor& a = model.accessors[model.meshes.at(0).primitives.at(0).indices];
  ASSERT_EQ(a.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT);
  const tinygltf::BufferView& v = model.bufferViews[a.bufferView];
  const auto* index = reinterpret_cast<const std::uint32_t*>(model.buffers[v.buffer].data.data() + v.byteOffset + a.byteOffset);
  ASSERT_EQ(a.count, 3 * t.mesh.triangles.size());
  for (std::size_t k = 0; k < t.mesh.triangles.size(); ++k)
    for (int c = 0; c < 3; ++c) ASSERT_EQ(index[3 * k + c], std::uint32_t(t.mesh.triangles[k][c])) << k;
  fs::remove(path);
}

TEST(Export, GlbOfAnEmptySurfaceIsAValidFileWithoutMesh) {
  Scene scene = sphere_mapped_blob();
  scene.iso = 5;  // above the field's maximum: no surface
  const TexturedMesh t = build_textured_mesh(scene, {});
  ASSERT_TRUE(t.mesh.triangles.empty());
  const fs::path path = temp("empty.glb");
  export_textured_mesh(scene, t, path);
  tinygltf::Model model;
  ASSERT_TRUE(load_glb(path, model));
  EXPECT_TRUE(model.meshes.empty());
  EXPECT_TRUE(model.accessors.empty());  // glTF forbids accessors with count 0
  EXPECT_TRUE(model.bufferViews.empty());
  fs::remove(path);
}

TEST(Export, ColorBlendGoesToLayeredPly) {
  Scene scene = two_layer_blob();
  const TexturedMesh t = build_textured_mesh(scene, {});
  ASSERT_EQ(t.texturing.layers.size(), 2u);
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

namespace {

// TEXCOORD_0 of a .glb's one primitive, as read back, and its sampler's wrap (S, T).
struct GlbUvs {
  std::vector<Vec2> st;
  int wrap_s = -1, wrap_t = -1;
};
GlbUvs read_glb_uvs(const fs::path& path) {
  tinygltf::Model model;
  GlbUvs out;
  if (!load_glb(path, model)) return out;
  const tinygltf::Accessor& a = model.accessors[model.meshes[0].primitives[0].attributes.at("TEXCOORD_0")];
  const tinygltf::BufferView& view = model.bufferViews[a.bufferView];
  const auto* f = reinterpret_cast<const float*>(model.buffers[view.buffer].data.data() + view.byteOffset + a.byteOffset);
  for (std::size_t k = 0; k < a.count; ++k) out.st.emplace_back(f[2 * k], f[2 * k + 1]);
  if (!model.samplers.empty()) out.wrap_s = model.samplers[0].wrapS, out.wrap_t = model.samplers[0].wrapT;
  return out;
}

// The `vt` lines of an OBJ.
std::vector<Vec2> read_obj_uvs(const fs::path& path) {
  std::ifstream in(path);
  std::vector<Vec2> out;
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("vt ", 0) == 0) {
      std::istringstream s(line.substr(3));
      double u = 0, v = 0;
      s >> u >> v;
      out.emplace_back(u, v);
    }
  return out;
}

std::string text_of(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

// A ring on a torus support (scenes/primitives/ring_torus.json): the ring's field depends only on
// the distance from its circle, so every particle runs straight to the circle and meets T at
// the torus's own (u,v) of its start, none lost. Both coordinates wrap: the mesh has a u seam
// and a v seam (the inner equator), and split, exported and drawn triangles straddle neither.
TEST(Seams, TorusSupportMapsARingExactlyAndWrapsBothWays) {
  const Scene scene = load_scene(fs::path(BLOBTEX_SOURCE_DIR) / "scenes/primitives/ring_torus.json");
  PipelineSettings ps;
  ps.resolution = 40;
  const TexturedMesh t = build_textured_mesh(scene, ps);
  ASSERT_TRUE(t.periodic);
  ASSERT_TRUE(t.periodic_v);
  ASSERT_FALSE(t.poles);
  EXPECT_EQ(t.texturing.counts.lost, 0);
  EXPECT_EQ(t.texturing.counts.coasted, 0);
  const SupportSurface torus = global_support(scene, 0);
  double worst = 0;
  for (std::size_t v = 0; v < t.mesh.positions.size(); ++v) {
    Vec2 d = t.mesh.uvs[v] - torus.uv(t.mesh.positions[v]);
    d -= d.array().round().matrix();  // the same point of the circle either side of a seam
    worst = std::max(worst, d.cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst, 1e-6);
  const auto spans = [](const TriangleMesh& m, const Eigen::Vector3i& tri, int c) {
    const double a = m.uvs[tri[0]][c], b = m.uvs[tri[1]][c], d = m.uvs[tri[2]][c];
    return std::max({a, b, d}) - std::min({a, b, d});
  };
  const auto wide = [&](const TriangleMesh& m, int c) {
    long n = 0;
    for (const auto& tri : m.triangles) n += spans(m, tri, c) > 0.5;
    return n;
  };
  EXPECT_GT(wide(t.mesh, 0), 10);  // the raw map has both seams: the checks below can fail
  EXPECT_GT(wide(t.mesh, 1), 10);
  EXPECT_GT(wide(split_seams(t.mesh, true, false), 1), 10);  // u only: the v seam stays
  const TriangleMesh split = split_seams(t.mesh, t.periodic, t.poles, t.periodic_v);
  EXPECT_EQ(wide(split, 0), 0);
  EXPECT_EQ(wide(split, 1), 0);
  EXPECT_EQ(split.triangles.size(), t.mesh.triangles.size());
  for (const auto& tri : t.mesh.triangles) {  // what the rasterizer draws
    std::array<Vec2, 3> uv = {t.mesh.uvs[tri[0]], t.mesh.uvs[tri[1]], t.mesh.uvs[tri[2]]};
    unwrap_triangle_uv(uv, t.poles, t.periodic_v);
    for (int c = 0; c < 2; ++c)
      ASSERT_LE(std::max({uv[0][c], uv[1][c], uv[2][c]}) - std::min({uv[0][c], uv[1][c], uv[2][c]}), 0.5);
  }
  // The exported file holds the split mesh (its texture's u scale of 4 applied).
  const fs::path obj = temp("torus.obj");
  export_textured_mesh(scene, t, obj);
  const std::vector<Vec2> vt = read_obj_uvs(obj);
  ASSERT_EQ(vt.size(), split.uvs.size());
  for (std::size_t k = 0; k < vt.size(); ++k) {
    ASSERT_NEAR(vt[k].x(), 4 * split.uvs[k].x(), 1e-6) << k;
    ASSERT_NEAR(vt[k].y(), split.uvs[k].y(), 1e-6) << k;
  }
  for (const char* f : {"torus.obj", "torus.mtl", "torus_texture.png"}) fs::remove(temp(f));
}

// The drilled ball's rim is a crease: by default build_textured_mesh puts it on the mesh (and the
// files split its vertices per sheet); "creases": false leaves marching cubes' mesh, whose exported
// vertices are then exactly its own. Both textured meshes are closed and have the handle.
TEST(Pipeline, CreasesAreOnTheMeshUnlessTurnedOff) {
  Scene scene = load_scene(fs::path(BLOBTEX_SOURCE_DIR) / "scenes/operators/drilled.json");
  PipelineSettings settings;
  settings.resolution = 48;
  const TexturedMesh on = build_textured_mesh(scene, settings);
  scene.mesh.creases = false;
  const TexturedMesh off = build_textured_mesh(scene, settings);
  EXPECT_GT(on.creases.edges_split, 100);
  EXPECT_EQ(off.creases.edges_split, 0);
  EXPECT_TRUE(off.mesh.sheet_normals.empty());
  EXPECT_EQ(on.mesh.positions.size(), off.mesh.positions.size() + on.creases.edges_split);
  EXPECT_EQ(on.mesh.uvs.size(), on.mesh.positions.size());
  for (const TexturedMesh* t : {&on, &off}) {
    const MeshMeasures m = measure(t->mesh);
    EXPECT_EQ(m.boundary_edges, 0);
    EXPECT_EQ(m.euler_characteristic, 0);  // one handle
  }
  // The exported file's vertices: the mesh's, with each rim vertex once more for its second sheet
  // (the projection's seam copies aside, as in both files).
  const MeshFile file_on = export_textured_mesh(scene, on, temp("drilled_on.ply"));
  const MeshFile file_off = export_textured_mesh(scene, off, temp("drilled_off.ply"));
  const long long extra_on = static_cast<long long>(file_on.vertices) - static_cast<long long>(on.mesh.positions.size());
  const long long extra_off = static_cast<long long>(file_off.vertices) - static_cast<long long>(off.mesh.positions.size());
  EXPECT_GE(extra_on - extra_off, on.creases.edges_split - on.creases.held_back);
  EXPECT_LE(extra_on - extra_off, on.creases.edges_split + 8);  // seam copies of rim vertices
  for (const char* f : {"drilled_on.ply", "drilled_on_texture.png", "drilled_off.ply", "drilled_off_texture.png"})
    fs::remove(temp(f));
}

// Under color-blend each part traces to its own support, and the hint names the parts that lost
// particles, with their pointers and counts: here a bent tail on a straight capsule that misses
// its bend loses some, the body on its own capsule none.
TEST(Pipeline, LostParticlesHintNamesTheColorBlendPartsThatLostThem) {
  const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}}},
      "model": {"blend": [
        {"name": "body", "segment": {"a": [-1.5, 0, 0], "b": [1.5, 0, 0], "radius": 1.4}, "texture": "c",
         "support": {"capsule": {"a": [-1.5, 0, 0], "b": [1.5, 0, 0], "radius": 0.2}}},
        {"name": "tail", "polyline": {"points": [[-1.5, 0, 0], [-2.8, 0.4, 0], [-3.8, -0.2, 0]], "radii": [1.0, 0.6, 0.35]},
         "texture": "c", "support": {"capsule": {"a": [-1.6, 0, 0], "b": [-3.7, 0, 0], "radius": 0.1}}}]},
      "texturing": {"method": "color-blend", "trace_field": "own"}, "mesh": {"resolution": 48}})",
                                  "lizard.json");
  const TexturedMesh t = build_textured_mesh(scene, PipelineSettings{});
  ASSERT_EQ(t.texturing.primitive_lost.size(), 2u);
  EXPECT_EQ(t.texturing.primitive_lost[0], 0);
  ASSERT_GT(t.texturing.primitive_lost[1], 0);
  EXPECT_EQ(t.texturing.primitive_lost[1], t.texturing.counts.lost);
  EXPECT_EQ(lost_particles_hint(scene, t),
            "lost by 'tail' (/model/blend/1): " + std::to_string(t.texturing.primitive_lost[1]) + " of its " +
                std::to_string(t.texturing.primitive_particles[1]) +
                "; a part loses particles where its own support does not fit it (docs/method.md §5)");
}

// Across the crease where two bars meet (a union, transform-blend: each side moves with its own
// bar) the mapping jumps. Each crease vertex gets each side's own uv (sheet_uvs), so a triangle
// next to the crease no longer stretches over the other side's: the uv spread of those triangles
// (the largest distance between their corners' uvs) falls well below what one uv per vertex gives.
TEST(Pipeline, CreaseVerticesTakeEachSidesOwnUv) {
  const Scene scene = load_scene(fs::path(BLOBTEX_SOURCE_DIR) / "scenes/operators/union.json");
  PipelineSettings settings;
  settings.time = 0.6;
  const TexturedMesh t = build_textured_mesh(scene, settings);
  const TriangleMesh& m = t.mesh;
  ASSERT_EQ(m.sheet_uvs.size(), m.positions.size());
  double with_sides = 0, without = 0;
  int triangles = 0;
  for (const Eigen::Vector3i& tri : m.triangles) {
    const auto& p = m.positions;
    Vec3 face = (p[tri[1]] - p[tri[0]]).cross(p[tri[2]] - p[tri[0]]);
    if (face.dot(m.normals[tri[0]] + m.normals[tri[1]] + m.normals[tri[2]]) < 0) face = -face;
    std::array<Vec2, 3> own{m.uvs[tri[0]], m.uvs[tri[1]], m.uvs[tri[2]]}, picked = own;
    bool crease = false;
    for (int k = 0; k < 3; ++k)
      if (const int s = corner_sheet(m, tri, k, face); s >= 0) picked[k] = m.sheet_uvs[tri[k]][s], crease = true;
    if (!crease) continue;
    ++triangles;
    const auto spread = [](std::array<Vec2, 3> uv) {
      unwrap_triangle_uv(uv, true, false);
      return std::max({(uv[0] - uv[1]).norm(), (uv[1] - uv[2]).norm(), (uv[2] - uv[0]).norm()});
    };
    with_sides += spread(picked);
    without += spread(own);
  }
  ASSERT_GT(triangles, 200);
  EXPECT_LT(with_sides, 0.5 * without) << with_sides << " against " << without << " over " << triangles;
  // Files get them too: each side's copy of a crease vertex holds that side's uv.
  TriangleMesh file = m;
  split_creases(file);
  for (std::size_t f = 0; f < m.triangles.size(); ++f) {
    const Eigen::Vector3i& tri = m.triangles[f];
    const auto& p = m.positions;
    Vec3 face = (p[tri[1]] - p[tri[0]]).cross(p[tri[2]] - p[tri[0]]);
    if (face.dot(m.normals[tri[0]] + m.normals[tri[1]] + m.normals[tri[2]]) < 0) face = -face;
    for (int k = 0; k < 3; ++k) {
      const int s = corner_sheet(m, tri, k, face);
      ASSERT_EQ(file.uvs[file.triangles[f][k]], s < 0 ? m.uvs[tri[k]] : m.sheet_uvs[tri[k]][s]) << f << " " << k;
    }
  }
}

// lost_particles_hint reads the genus from the surface's Euler characteristic: ring.json's ring on
// its sphere has one handle and loses particles; on a torus (or with none lost) there is no hint;
// two fused rings have two handles, which one torus cannot map either. The ray tracer's form
// meshes the surface itself and gives the raster's words.
TEST(Pipeline, LostParticlesHintNamesTheSurfacesHandles) {
  const fs::path scenes = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/primitives";
  const Scene ring = load_scene(scenes / "ring.json");
  TexturedMesh t = build_textured_mesh(ring, PipelineSettings{});  // its 64 cells (at 40 none is lost)
  ASSERT_GT(t.texturing.counts.lost, 0);
  const std::string one = lost_particles_hint(ring, t);
  EXPECT_EQ(one, "the surface has 1 handle (genus 1), which a sphere support cannot map without faults; a torus "
                 "support can (docs/method.md §2)");
  EXPECT_EQ(lost_particles_hint(ring, 0.0, t.texturing.counts), one);
  t.texturing.counts.lost = 0;
  EXPECT_EQ(lost_particles_hint(ring, t), "");
  EXPECT_EQ(lost_particles_hint(ring, 0.0, t.texturing.counts), "");
  TraceCounts lost;
  lost.lost = 1;
  EXPECT_EQ(lost_particles_hint(load_scene(scenes / "ring_torus.json"), 0.0, lost), "");
  EXPECT_EQ(lost_particles_hint(sphere_mapped_blob(), 0.0, lost), "");  // genus 0: no cause to name

  // A checker-textured blend of `parts` on one `support`, at 48 cells.
  const auto blend_on = [](const std::string& parts, const std::string& support, const char* file) {
    return parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}}}, "model": {"blend": [)" + parts +
                           R"(]}, "texturing": {"support": )" + support + R"(, "texture": "c"},
                           "mesh": {"resolution": 48}})",
                       file);
  };
  Scene two = blend_on(R"({"ring": {"center": [-1.2, 0, 0], "normal": [0, 0, 1], "major": 1.5, "radius": 0.8}},
                          {"ring": {"center": [1.2, 0, 0], "normal": [0, 0, 1], "major": 1.5, "radius": 0.8}})",
                       R"({"cylinder": {"center": [0, 0, 0], "axis": [0, 0, 1], "radius": 4, "height": 2}})", "two.json");
  EXPECT_EQ(lost_particles_hint(two, 0.0, lost),
            "the surface has 2 handles (genus 2), which a cylinder support cannot map without faults; color-blend "
            "with a torus support on each ring can (docs/method.md §2)");
  two.texturing.method = Method::color_blend;  // each primitive's own support: no one shape to blame
  EXPECT_EQ(lost_particles_hint(two, 0.0, lost), "");

  // One handle from a ring on a body (the review's mug): one torus cannot map the body too, so
  // the ring gets its own under color-blend. A loop of segments is still one torus's.
  const Scene mug = blend_on(R"({"segment": {"a": [0, 0, 0], "b": [0, 0, 2], "radius": 2}},
                          {"ring": {"center": [1.3, 0, 1], "normal": [0, 1, 0], "major": 0.7, "radius": 0.5}})",
                             R"({"cylinder": {"center": [0, 0, 1], "axis": [0, 0, 1], "radius": 0.5, "height": 2}})",
                             "mug.json");
  EXPECT_EQ(lost_particles_hint(mug, 0.0, lost),
            "the surface has 1 handle (genus 1), which a cylinder support cannot map without faults; color-blend "
            "with a torus support on the ring (and the other primitives' own supports) can (docs/method.md §2)");
  const Scene loop = blend_on(R"({"segment": {"a": [-2, -2, 0], "b": [2, -2, 0], "radius": 0.8}},
                          {"segment": {"a": [2, -2, 0], "b": [2, 2, 0], "radius": 0.8}},
                          {"segment": {"a": [2, 2, 0], "b": [-2, 2, 0], "radius": 0.8}},
                          {"segment": {"a": [-2, 2, 0], "b": [-2, -2, 0], "radius": 0.8}})",
                              R"({"sphere": {"center": [0, 0, 0], "radius": 4}})", "loop.json");
  EXPECT_EQ(lost_particles_hint(loop, 0.0, lost),
            "the surface has 1 handle (genus 1), which a sphere support cannot map without faults; a torus support "
            "can (docs/method.md §2)");
}

// A plane through a lens (the review's lens_plane.json): auto sends the particles that start
// behind the plane outward, away from it (its inside is the half-space behind it), and half are
// lost; the hint proposes "direction": "inward", with which none is. A plane beside the surface,
// or inward already, has no such cause to name.
TEST(Pipeline, LostParticlesHintProposesInwardForAPlaneThroughTheSurface) {
  const auto lens = [](const std::string& texturing) {
    return parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}}},
        "model": {"intersection": [{"point": {"center": [0, 0, -1.2], "radius": 4}},
                                   {"point": {"center": [0, 0, 1.2], "radius": 4}}]},
        "texturing": {"texture": "c", )" + texturing + R"(},
        "mesh": {"resolution": 32}})", "lens.json");
  };
  const std::string plane = R"("support": {"plane": {"point": [0, 0, 0], "normal": [0, 0, 1], "extent": [3, 1.5]}})";
  const std::string advice = "\"direction\": \"inward\" (/texturing/direction) sends every particle in towards the plane";
  const Scene automatic = lens(plane);
  const TexturedMesh t = build_textured_mesh(automatic, PipelineSettings{});
  EXPECT_GT(t.texturing.counts.lost, t.texturing.counts.particles() / 3);
  const std::string hint = lost_particles_hint(automatic, t);
  EXPECT_EQ(hint, "the surface lies on both sides of the plane support, and \"direction\": \"auto\" sends the "
                  "particles that start behind it away from it (auto moves a particle outward where it starts inside "
                  "the support, and a plane's inside is the half-space behind its normal); " + advice);
  EXPECT_EQ(lost_particles_hint(automatic, 0.0, t.texturing.counts), hint);  // the ray tracer's form
  const Scene outward = lens(plane + R"(, "direction": "outward")");
  EXPECT_NE(lost_particles_hint(outward, build_textured_mesh(outward, PipelineSettings{})).find(
                "\"direction\": \"outward\" sends the particles away from it; " + advice),
            std::string::npos);
  const Scene inward = lens(plane + R"(, "direction": "inward")");
  EXPECT_EQ(build_textured_mesh(inward, PipelineSettings{}).texturing.counts.lost, 0);
  TraceCounts lost;
  lost.lost = 1;
  EXPECT_EQ(lost_particles_hint(inward, 0.0, lost), "");
  const Scene beside = lens(R"("support": {"plane": {"point": [0, 0, -5], "normal": [0, 0, 1], "extent": [3, 1.5]}})");
  EXPECT_EQ(lost_particles_hint(beside, 0.0, lost), "");
  // transform-blend: the plane as each primitive carries it.
  const Scene blended = lens(plane + R"(, "method": "transform-blend")");
  EXPECT_EQ(lost_particles_hint(blended, 0.0, lost), hint);
}

// scenes/textures/giraffe.json: each part's own field runs its particles straight to its
// skeleton, so on an untapered part (the body, the tail) every vertex the part dominates takes
// its own capsule's (u,v) of itself, caps included: the skin sits on the part like a sleeve.
// No particle is lost, at the scene's 128 cells nor at 96.
TEST(Texturing, GiraffesPartsWearTheirSkinsAsSleeves) {
  const Scene scene = load_scene(fs::path(BLOBTEX_SOURCE_DIR) / "scenes/textures/giraffe.json");
  PipelineSettings coarser;
  coarser.resolution = 96;
  EXPECT_EQ(build_textured_mesh(scene, coarser).texturing.counts.lost, 0);
  const TexturedMesh t = build_textured_mesh(scene, PipelineSettings{});
  EXPECT_EQ(t.texturing.counts.lost, 0);
  const std::vector<PrimitiveSupport> supports = primitive_supports(scene, 0);
  int checked = 0, on_caps = 0;
  for (const UvLayer& layer : t.texturing.layers) {
    if (layer.texture != "body" && layer.texture != "tail") continue;
    const SupportSurface capsule(supports[layer.primitive].support->shape, supports[layer.primitive].placement);
    const double half = capsule.size() - std::get<CapsuleShape>(capsule.shape()).radius;
    for (std::size_t e = 0; e < layer.points.size(); ++e) {
      const Vec3& x = t.mesh.positions[layer.points[e]];
      if (layer.weights[e] < 0.5f) continue;
      Vec2 d = layer.uvs[e] - capsule.uv(x);
      d.x() -= std::round(d.x());  // the same angle either side of the seam
      ASSERT_LT(d.cwiseAbs().maxCoeff(), 1e-6) << layer.texture << " " << x.transpose();
      ++checked;
      on_caps += std::abs(capsule.to_canonical(x).z()) > half;
    }
  }
  EXPECT_GT(checked, 1000);
  EXPECT_GT(on_caps, 100);
}

// A segment on a capsule support about its own skeleton (scenes/primitives/segment_capsule.json):
// the field depends only on the distance from the segment, so every particle runs straight out
// from it and meets the capsule at the capsule's own (u,v) of its start, the caps included; the
// cap tips are the map's poles. On segment.json's cylinder the caps' particles run far along
// its axis instead: some never meet it.
TEST(Seams, CapsuleSupportMapsASegmentExactlyCapsIncluded) {
  const fs::path scenes = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/primitives";
  const Scene scene = load_scene(scenes / "segment_capsule.json");
  const TexturedMesh t = build_textured_mesh(scene, PipelineSettings{});
  ASSERT_TRUE(t.periodic);
  ASSERT_TRUE(t.poles);
  ASSERT_FALSE(t.periodic_v);
  EXPECT_EQ(t.texturing.counts.lost, 0);
  EXPECT_EQ(t.texturing.counts.coasted, 0);
  const SupportSurface capsule = global_support(scene, 0);
  double worst = 0, v_min = 1, v_max = 0;
  int on_caps = 0;
  for (std::size_t k = 0; k < t.mesh.positions.size(); ++k) {
    const Vec3& x = t.mesh.positions[k];
    Vec2 d = t.mesh.uvs[k] - capsule.uv(x);
    d.x() -= std::round(d.x());
    worst = std::max(worst, d.cwiseAbs().maxCoeff());
    on_caps += std::abs(x.x()) > 1.5;
    v_min = std::min(v_min, t.mesh.uvs[k].y()), v_max = std::max(v_max, t.mesh.uvs[k].y());
  }
  EXPECT_LT(worst, 1e-6);
  EXPECT_GT(on_caps, 200);
  EXPECT_LT(v_min, 0.02);  // the caps reach (nearly) to the poles
  EXPECT_GT(v_max, 0.98);
  // Exported and drawn triangles span no seam, and none near a pole smears u.
  const TriangleMesh split = split_seams(t.mesh, t.periodic, t.poles);
  EXPECT_EQ(split.triangles.size(), t.mesh.triangles.size());
  for (const auto& tri : split.triangles) {
    double lo = 1e9, hi = -1e9;
    for (int c = 0; c < 3; ++c) lo = std::min(lo, split.uvs[tri[c]].x()), hi = std::max(hi, split.uvs[tri[c]].x());
    ASSERT_LE(hi - lo, 0.5);
  }
  const TexturedMesh cylinder = build_textured_mesh(load_scene(scenes / "segment.json"), PipelineSettings{});
  EXPECT_GT(cylinder.texturing.counts.coasted + cylinder.texturing.counts.lost, 1000);
}

// The review's arm (two segments on one capsule, transform-blend rigid, 96 cells): marching cubes
// closes each tip with flat triangles whose vertices share one v. Their uv area is rounding
// error; counted as degenerate, they no longer send conformal_max to 1e17 and l2 to 1e13.
TEST(Seams, CapsuleTipsFlatCapsAreDegenerateNotHugeStretch) {
  const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"grid": {"checker": {"cells": [16, 12]}}},
      "model": {"blend": [{"segment": {"a": [0, 0, 0], "b": [2, 0, 0], "radius": 1.2}},
                          {"segment": {"a": [2, 0, 0], "b": [4, 0, 0], "radius": 1.0}}]},
      "texturing": {"method": "transform-blend", "blend": "rigid", "texture": "grid",
                    "support": {"capsule": {"a": [0, 0, 0], "b": [4, 0, 0], "radius": 0.25}}},
      "mesh": {"resolution": 96}})", "arm.json");
  const TexturedMesh t = build_textured_mesh(scene, PipelineSettings{});
  const StretchMeasures s = measure_stretch(t.mesh, t.periodic, t.poles, t.periodic_v);
  EXPECT_GE(s.degenerate, 1);
  EXPECT_LT(s.conformal_max, 1e3);
  EXPECT_LT(s.conformal_mean, 10);
  EXPECT_LT(s.l2, 10);
  EXPECT_LT(s.linf, 100);
}

// Figure 3's fault: refinement halves the triangles across it four times, which multiplied the
// flipped count (222 to 1 787) though the folds shrank. Now the triangles still across the fault
// are counted apart, and the folded share of the area falls. Which side of the fault the
// particles nearest it reach is chaotic (the flow parts along a ridge there): over tolerances
// 5e-8 to 2e-7 one tolerance's folded area ranged from 0.002 to 0.019 refined, and was 0.014 or
// 0.028 plain, in the builds before and after PI step control alike (twenty-sixth session). So
// five tolerances are taken together.
TEST(Stretch, RefinementShrinksTheFoldsAndSetsTheFaultApart) {
  Scene scene = load_scene(std::string(BLOBTEX_SOURCE_DIR) + "/scenes/paper/fig03.json");
  const auto stretch = [&](int levels) {
    PipelineSettings settings;
    settings.refine = levels;
    const TexturedMesh t = build_textured_mesh(scene, settings);
    const std::vector<StretchMeasures> s = texture_stretch(t);
    EXPECT_EQ(s.size(), 1u);
    EXPECT_EQ(s[0].measured + s[0].fault + s[0].seam + s[0].degenerate, static_cast<long long>(t.mesh.triangles.size()));
    EXPECT_EQ(s[0].fault, static_cast<long long>(t.faults.straddling.size()));
    return s[0];
  };
  double plain_area = 0, refined_area = 0;
  long long faults = 0;
  for (double tolerance : {5e-8, 8e-8, 1e-7, 1.25e-7, 2e-7}) {
    scene.texturing.tolerance = tolerance;
    const StretchMeasures plain = stretch(0), refined = stretch(4);
    EXPECT_EQ(plain.fault, 0);
    EXPECT_GT(plain.flipped_area, 0.005) << tolerance;
    EXPECT_LT(refined.flipped_area, plain.flipped_area) << tolerance;
    plain_area += plain.flipped_area, refined_area += refined.flipped_area, faults += refined.fault;
  }
  EXPECT_GT(faults, 500);
  EXPECT_LT(refined_area, 0.5 * plain_area);
}

// Color-blend's stats: a stretch per part, named as in the file.
TEST(Stretch, ColorBlendIsMeasuredPerPart) {
  const Scene scene = load_scene(std::string(BLOBTEX_SOURCE_DIR) + "/scenes/paper/fig05.json");
  const TexturedMesh t = build_textured_mesh(scene, PipelineSettings{});
  const std::vector<StretchMeasures> s = texture_stretch(t);
  ASSERT_EQ(s.size(), t.texturing.layers.size());
  ASSERT_EQ(s.size(), 2u);
  long long measured = 0;
  for (const StretchMeasures& part : s) {
    EXPECT_GT(part.measured, 100);
    EXPECT_GT(part.l2, 1);
    EXPECT_LT(part.l2, 10);
    measured += part.measured + part.seam + part.degenerate;
  }
  // Each triangle has one dominating part at most (two at α = ½ exactly).
  EXPECT_LE(measured, static_cast<long long>(t.mesh.triangles.size()));
}

// A binary PLY's vertex element (float properties only, as blobtex writes them): one row of
// values per vertex, and the property names.
struct PlyVertices {
  std::vector<std::string> names;
  std::vector<std::vector<float>> rows;
};
PlyVertices read_ply_vertices(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  PlyVertices out;
  std::string line;
  std::size_t count = 0;
  bool in_vertex = false;
  while (std::getline(in, line) && line != "end_header") {
    std::istringstream s(line);
    std::string word, type, name;
    s >> word;
    if (word == "element") {
      s >> name >> count;
      in_vertex = name == "vertex";
      if (!in_vertex) continue;
      out.rows.resize(count);
    } else if (word == "property" && in_vertex) {
      s >> type >> name;
      EXPECT_EQ(type, "float") << name;
      out.names.push_back(name);
    }
  }
  for (auto& row : out.rows) {
    row.resize(out.names.size());
    in.read(reinterpret_cast<char*>(row.data()), std::streamsize(row.size() * 4));
  }
  EXPECT_TRUE(in.good()) << path;
  return out;
}

// Other tools know nothing of a scene's texture transform: exported uvs carry it (scale,
// rotation, offset, applied after the seam split), and the wrap goes to the glTF sampler and the
// MTL's -clamp option, so the exported files show the texture as blobtex renders it.
// A large offset under a repeating wrap (found by fuzzing: 1e9 left every exported uv equal, the
// floats' step there being 64): the files' uvs are moved by whole periods near 0, where they
// keep their precision, and differ from the placed ones by whole periods only. Offsets within
// ±64 stay as placed (the test above).
TEST(Export, LargeOffsetsKeepTheExportedUvsApart) {
  Scene scene = sphere_mapped_blob();
  const TexturedMesh t = build_textured_mesh(scene, {});
  const TriangleMesh split = split_seams(t.mesh, t.periodic, t.poles);
  for (const Wrap wrap : {Wrap::repeat, Wrap::mirror}) {
    TextureSpec& spec = scene.textures.at("c");
    spec.wrap = wrap;
    spec.offset = Vec2(1e9 + 0.25, -3e8);
    const UvPlacement placement(spec);
    const fs::path obj = temp("far.obj");
    export_textured_mesh(scene, t, obj);
    const std::vector<Vec2> vt = read_obj_uvs(obj);
    ASSERT_EQ(vt.size(), split.uvs.size());
    // The period is 1 either way: OBJ halves mirrored uvs onto a texture of two mirrored tiles.
    const double halve = wrap == Wrap::mirror ? 0.5 : 1;
    for (std::size_t k = 0; k < vt.size(); ++k) {
      ASSERT_LT(vt[k].cwiseAbs().maxCoeff(), 64) << k;
      const Vec2 apart = halve * placement(split.uvs[k]) - vt[k];
      ASSERT_NEAR(apart.x(), std::round(apart.x()), 1e-5) << k;
      ASSERT_NEAR(apart.y(), std::round(apart.y()), 1e-5) << k;
    }
    std::set<std::pair<float, float>> distinct;
    for (const Vec2& uv : vt) distinct.insert({float(uv.x()), float(uv.y())});
    EXPECT_GT(distinct.size(), vt.size() / 2);
    for (const char* f : {"far.obj", "far.mtl", "far_texture.png"}) fs::remove(temp(f));
  }
}

TEST(Export, TexturePlacementIsBakedIntoTheUvsAndWrapIntoTheSampler) {
  Scene scene = sphere_mapped_blob();
  TextureSpec& spec = scene.textures.at("c");
  spec.scale = Vec2(2, -1);
  spec.rotation_degrees = 30;
  spec.offset = Vec2(0.1, 0.25);
  spec.wrap = Wrap::clamp;
  const TexturedMesh t = build_textured_mesh(scene, {});
  const UvPlacement placement(spec);
  const TriangleMesh split = split_at_nearest_copies(t, placement);
  ASSERT_NEAR(placement(Vec2(1, 0)).x(), 2 * std::cos(std::numbers::pi / 6) + 0.1, 1e-15);
  const fs::path glb = temp("placed.glb"), obj = temp("placed.obj");
  export_textured_mesh(scene, t, glb);
  const GlbUvs g = read_glb_uvs(glb);
  ASSERT_EQ(g.st.size(), split.uvs.size());
  for (std::size_t k = 0; k < g.st.size(); ++k) {
    const Vec2 want = placement(split.uvs[k]);
    ASSERT_NEAR(g.st[k].x(), want.x(), 1e-6) << k;
    ASSERT_NEAR(g.st[k].y(), 1 - want.y(), 1e-6) << k;  // glTF's t runs down the image
  }
  EXPECT_EQ(g.wrap_s, TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE);
  EXPECT_EQ(g.wrap_t, TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE);
  export_textured_mesh(scene, t, obj);
  const std::vector<Vec2> vt = read_obj_uvs(obj);
  ASSERT_EQ(vt.size(), split.uvs.size());
  for (std::size_t k = 0; k < vt.size(); ++k) ASSERT_NEAR((vt[k] - placement(split.uvs[k])).norm(), 0, 1e-6) << k;
  EXPECT_NE(text_of(temp("placed.mtl")).find("map_Kd -clamp on " + texture_image_path(obj).filename().string() + "\n"), std::string::npos);
  // A PLY takes the same uvs (under u v and s t) and names the same image.
  const fs::path ply = temp("placed.ply");
  export_textured_mesh(scene, t, ply);
  const PlyVertices p = read_ply_vertices(ply);
  ASSERT_EQ(p.names, (std::vector<std::string>{"x", "y", "z", "nx", "ny", "nz", "u", "v", "s", "t"}));
  ASSERT_EQ(p.rows.size(), vt.size());
  for (std::size_t k = 0; k < vt.size(); ++k) {
    ASSERT_EQ(p.rows[k][6], float(vt[k].x())) << k;
    ASSERT_EQ(p.rows[k][7], float(vt[k].y())) << k;
    ASSERT_EQ(p.rows[k][8], p.rows[k][6]) << k;
    ASSERT_EQ(p.rows[k][9], p.rows[k][7]) << k;
  }
  EXPECT_NE(text_of(ply).find("\ncomment TextureFile " + texture_image_path(ply).filename().string() +
                              "\ncomment TextureWrap clamp\n"),
            std::string::npos);  // PLY has no sampler: our comment says how to read the image
  EXPECT_EQ(read_image(temp("placed_texture.png")).rgb, Texture(spec).level(0).rgb);
  spec.wrap = Wrap::repeat;
  export_textured_mesh(scene, t, glb);
  EXPECT_EQ(read_glb_uvs(glb).wrap_s, TINYGLTF_TEXTURE_WRAP_REPEAT);
  for (const char* f : {"placed.glb", "placed.obj", "placed.mtl", "placed.ply", "placed_texture.png"}) fs::remove(temp(f));
}

// MTL has no mirrored repeat: an OBJ's mirror-wrapped texture is written as the image beside its
// mirror images (2 × 2) for halved uvs, and that repeating image samples what the mirrored one
// does. glTF has MIRRORED_REPEAT.
TEST(Export, MirroredTextureOfAnObjIsTiledAndSamplesTheSame) {
  Scene scene = sphere_mapped_blob();
  TextureSpec& spec = scene.textures.at("c");
  spec.pattern = UvGridPattern{5, 3};  // asymmetric cells: a wrong flip would show
  spec.scale = Vec2(3, 1.5);
  spec.wrap = Wrap::mirror;
  const TexturedMesh t = build_textured_mesh(scene, {});
  const fs::path obj = temp("mirror.obj"), glb = temp("mirror.glb");
  export_textured_mesh(scene, t, obj);
  const std::vector<Vec2> vt = read_obj_uvs(obj);
  const TriangleMesh split = split_seams(t.mesh, t.periodic, t.poles);
  const UvPlacement placement(spec);
  ASSERT_EQ(vt.size(), split.uvs.size());
  for (std::size_t k = 0; k < vt.size(); ++k) ASSERT_NEAR((vt[k] - 0.5 * placement(split.uvs[k])).norm(), 0, 1e-6) << k;
  const Texture mirrored(spec);
  TextureSpec tiled_spec;
  tiled_spec.pattern = ImagePattern{temp("mirror_texture.png")};
  const Texture tiled(tiled_spec);  // repeat, no placement
  ASSERT_EQ(tiled.width(), 2 * mirrored.width());
  ASSERT_EQ(tiled.height(), 2 * mirrored.height());
  // Every exported vertex, and points across the mirror lines, sample alike at the finest level.
  std::vector<Vec2> uvs(split.uvs.begin(), split.uvs.end());
  for (double u = -0.4; u < 1.4; u += 0.0137) uvs.emplace_back(u, 0.37 * u + 0.05);
  int compared = 0;
  for (const Vec2& uv : uvs) {
    const Color a = mirrored.sample(uv), b = tiled.sample(0.5 * placement(uv));
    ASSERT_LT((a - b).cwiseAbs().maxCoeff(), 2e-3f) << uv.transpose();
    ++compared;
  }
  EXPECT_GT(compared, 1000);
  export_textured_mesh(scene, t, glb);
  EXPECT_EQ(read_glb_uvs(glb).wrap_s, TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT);
  // PLY has no sampler either: the same tiles, the same halved uvs.
  const fs::path ply = temp("mirror-ply.ply");
  export_textured_mesh(scene, t, ply);
  EXPECT_EQ(read_image(temp("mirror-ply_texture.png")).rgb, read_image(temp("mirror_texture.png")).rgb);
  const PlyVertices p = read_ply_vertices(ply);
  ASSERT_EQ(p.rows.size(), vt.size());
  for (std::size_t k = 0; k < vt.size(); ++k) ASSERT_EQ(p.rows[k][6], float(vt[k].x())) << k;
  for (const char* f : {"mirror.glb", "mirror.obj", "mirror.mtl", "mirror_texture.png", "mirror-ply.ply",
                        "mirror-ply_texture.png"})
    fs::remove(temp(f));
}

// glTF, MTL and PLY have no border wrap: a border-wrapped texture goes out as its image inside a
// ring of the border color, at uvs moved into the ring's inside, clamped; that samples what
// blobtex renders, on the label and around it.
TEST(Export, BorderedTextureIsItsImageInARingSampledClamped) {
  Scene scene = sphere_mapped_blob();
  TextureSpec& spec = scene.textures.at("c");
  spec.pattern = UvGridPattern{5, 3};
  spec.scale = Vec2(2.5, 1.5);
  spec.offset = Vec2(-0.7, -0.2);  // placed u in [-0.7, 1.8]: the label and the border
  spec.wrap = Wrap::border;
  spec.border = Color(0.2f, 0.4f, 0.6f);
  const TexturedMesh t = build_textured_mesh(scene, {});
  const UvPlacement placement(spec);
  const TriangleMesh split = split_at_nearest_copies(t, placement);
  const Texture label(spec);
  const BorderedImage& ring = label.bordered();
  const int rx = (ring.image.width - label.width()) / 2, ry = (ring.image.height - label.height()) / 2;
  EXPECT_EQ(rx, std::max(2, (label.width() + 15) / 16));
  EXPECT_EQ(ry, std::max(2, (label.height() + 15) / 16));
  const fs::path obj = temp("border.obj"), glb = temp("border.glb"), ply = temp("border-ply.ply");
  export_textured_mesh(scene, t, obj);
  const std::vector<Vec2> vt = read_obj_uvs(obj);
  ASSERT_EQ(vt.size(), split.uvs.size());
  const auto in_ring = [&](const Vec2& uv) -> Vec2 { return ring.scale.cwiseProduct(placement(uv)) + ring.offset; };
  for (std::size_t k = 0; k < vt.size(); ++k) ASSERT_NEAR((vt[k] - in_ring(split.uvs[k])).norm(), 0, 1e-6) << k;
  EXPECT_NE(text_of(temp("border.mtl")).find("map_Kd -clamp on " + texture_image_path(obj).filename().string() + "\n"),
            std::string::npos);
  TextureSpec file_spec;
  file_spec.pattern = ImagePattern{texture_image_path(obj)};
  file_spec.wrap = Wrap::clamp;
  const Texture file(file_spec);
  ASSERT_EQ(file.level(0).rgb, ring.image.rgb);
  // The vertices, and a grid over the support's (u,v) that reaches well beyond the label.
  std::vector<Vec2> uvs(split.uvs.begin(), split.uvs.end());
  for (double u = 0; u <= 1; u += 0.0173)
    for (double v = 0; v <= 1; v += 0.0311) uvs.emplace_back(u, v);
  int border = 0;
  for (const Vec2& uv : uvs) {
    const Color want = label.sample(uv), got = file.sample(in_ring(uv));
    ASSERT_LT((want - got).cwiseAbs().maxCoeff(), 2e-3f) << uv.transpose();
    border += (want - *spec.border).cwiseAbs().maxCoeff() < 1e-6f;
  }
  EXPECT_GT(border, int(uvs.size()) / 5);  // the border is really sampled
  export_textured_mesh(scene, t, glb);
  const GlbUvs g = read_glb_uvs(glb);
  EXPECT_EQ(g.wrap_s, TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE);
  EXPECT_EQ(g.wrap_t, TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE);
  ASSERT_EQ(g.st.size(), vt.size());
  for (std::size_t k = 0; k < vt.size(); ++k) {
    ASSERT_NEAR(g.st[k].x(), vt[k].x(), 1e-6) << k;
    ASSERT_NEAR(g.st[k].y(), 1 - vt[k].y(), 1e-6) << k;
  }
  tinygltf::Model model;
  ASSERT_TRUE(load_glb(glb, model));
  ASSERT_EQ(model.images.size(), 1u);
  EXPECT_EQ(model.images[0].width, ring.image.width);
  EXPECT_EQ(model.images[0].height, ring.image.height);
  export_textured_mesh(scene, t, ply);
  EXPECT_EQ(read_image(texture_image_path(ply)).rgb, ring.image.rgb);
  EXPECT_NE(text_of(ply).find("\ncomment TextureWrap clamp\n"), std::string::npos);
  for (const fs::path& f : {obj, temp("border.mtl"), texture_image_path(obj), glb, ply, texture_image_path(ply)}) fs::remove(f);
}

namespace {

// An OBJ read back: positions, uvs and triangles (the writer gives each vertex its own uv).
struct ObjMesh {
  std::vector<Vec3> positions;
  std::vector<Vec2> uvs;
  std::vector<Eigen::Vector3i> triangles;
};
ObjMesh read_obj(const fs::path& path) {
  std::ifstream in(path);
  ObjMesh m;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream s(line.substr(std::min<std::size_t>(line.size(), 2)));
    if (line.rfind("v ", 0) == 0) {
      Vec3 p;
      s >> p.x() >> p.y() >> p.z();
      m.positions.push_back(p);
    } else if (line.rfind("vt ", 0) == 0) {
      s.str(line.substr(3));
      Vec2 uv;
      s >> uv.x() >> uv.y();
      m.uvs.push_back(uv);
    } else if (line.rfind("f ", 0) == 0) {
      Eigen::Vector3i t;
      for (int k = 0; k < 3; ++k) {
        std::string corner;
        s >> corner;
        t[k] = std::stoi(corner) - 1;
      }
      m.triangles.push_back(t);
    }
  }
  return m;
}

}  // namespace

// A texture that ends (border, clamp) is read, on a support whose u wraps, at each point's copy
// of u nearest the texture's centre: a label placed across the support's seam shows whole, in
// blobtex's lookup and in the exported file, as it does away from the seam. (It showed half.)
TEST(Export, ATextureThatEndsIsWholeAcrossTheSupportsSeam) {
  Scene scene = parse_scene(R"({"blobtex": 1,
    "textures": {"label": {"checker": {"cells": 1, "colors": ["#ff0000", "#ff0000"]}, "wrap": "border",
                           "border": "#0000ff", "scale": [4, 2]}},
    "model": {"point": {"center": [0, 0, 0], "radius": 1}},
    "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 1.2}}, "texture": "label"},
    "mesh": {"resolution": 40}})", "seam.json");
  const TexturedMesh t = build_textured_mesh(scene, {});
  const fs::path obj = temp("seam-label.obj");
  // The label's area: in blobtex's lookup over the mesh, and in the OBJ with its image, clamped.
  const auto label_area = [&](double centre_u) {
    TextureSpec& spec = scene.textures.at("label");
    spec.offset = Vec2(0.5 - 4 * centre_u, -0.5);  // the label's centre at (centre_u, ½)
    const Texture label(spec);
    const auto red = [](const Color& c) { return c.x() > 0.5f && c.z() < 0.5f; };
    std::pair<double, double> area{0, 0};
    for (const Eigen::Vector3i& tri : t.mesh.triangles) {
      std::array<Vec2, 3> uv{t.mesh.uvs[tri[0]], t.mesh.uvs[tri[1]], t.mesh.uvs[tri[2]]};
      unwrap_triangle_uv(uv, t.poles);
      const Vec3 &a = t.mesh.positions[tri[0]], &b = t.mesh.positions[tri[1]], &c = t.mesh.positions[tri[2]];
      if (red(label.sample((uv[0] + uv[1] + uv[2]) / 3, 0, true, false))) area.first += 0.5 * (b - a).cross(c - a).norm();
    }
    export_textured_mesh(scene, t, obj);
    const ObjMesh m = read_obj(obj);
    TextureSpec file_spec;
    file_spec.pattern = ImagePattern{texture_image_path(obj)};
    file_spec.wrap = Wrap::clamp;
    const Texture file(file_spec);
    for (const Eigen::Vector3i& tri : m.triangles) {
      const Vec3 &a = m.positions[tri[0]], &b = m.positions[tri[1]], &c = m.positions[tri[2]];
      if (red(file.sample((m.uvs[tri[0]] + m.uvs[tri[1]] + m.uvs[tri[2]]) / 3)))
        area.second += 0.5 * (b - a).cross(c - a).norm();
    }
    return area;
  };
  const auto across = label_area(0.0), away = label_area(0.5);  // on the seam, and opposite it
  ASSERT_GT(away.first, 0.1);
  EXPECT_NEAR(across.first, away.first, 0.03 * away.first);
  EXPECT_NEAR(across.second, away.second, 0.03 * away.second);
  EXPECT_NEAR(away.second, away.first, 0.03 * away.first);
  for (const fs::path& f : {obj, temp("seam-label.mtl"), texture_image_path(obj)}) fs::remove(f);
}

// A wrap per axis: a label all the way round a cylinder, repeating along u (its ends meet with no
// seam) and bordered along v. glTF takes a sampler per axis; OBJ and PLY, whose sampler clamps or
// repeats both, get the ringed image tiled along u over the mesh's range of u, clamped. Each file
// samples what blobtex does at every vertex and triangle centre.
TEST(Export, AWrapPerAxisGoesToEveryFormat) {
  for (const char* wrap : {R"(["repeat", "border"])", R"(["mirror", "border"])", R"(["border", "repeat"])",
                           R"(["clamp", "mirror"])"}) {
    SCOPED_TRACE(wrap);
    Scene scene = parse_scene(R"({"blobtex": 1,
      "textures": {"label": {"uvgrid": {"cells": [6, 2]}, "wrap": )" + std::string(wrap) +
                              (std::string(wrap).find("border") != std::string::npos ? R"(, "border": "#204060")" : "") + R"(,
                             "scale": [2, 3], "offset": [0.25, -1]}},
      "model": {"segment": {"a": [0, 0, -1], "b": [0, 0, 1], "radius": 1}},
      "texturing": {"support": {"cylinder": {"center": [0, 0, 0], "axis": [0, 0, 1], "radius": 1.2, "height": 3}},
                    "texture": "label"},
      "mesh": {"resolution": 32}})", "axes.json");
    const TextureSpec& spec = scene.textures.at("label");
    const TexturedMesh t = build_textured_mesh(scene, {});
    const Texture label(spec);
    const UvPlacement placement(spec);
    // Where u ends, the seam is split opposite the texture's centre.
    const TriangleMesh split = ends_along(placement, spec.wrap, 0) ? split_at_nearest_copies(t, placement)
                                                                    : split_seams(t.mesh, t.periodic, t.poles);
    const auto same = [&](const std::vector<Vec2>& file_uvs, const Texture& file, const char* what) {
      ASSERT_EQ(file_uvs.size(), split.uvs.size()) << what;
      for (std::size_t k = 0; k < split.uvs.size(); ++k)
        ASSERT_LT((label.sample(split.uvs[k]) - file.sample(file_uvs[k])).cwiseAbs().maxCoeff(), 2e-3f)
            << what << " vertex " << k;
      for (const Eigen::Vector3i& tri : split.triangles) {
        const Vec2 at = (split.uvs[tri[0]] + split.uvs[tri[1]] + split.uvs[tri[2]]) / 3;
        const Vec2 in_file = (file_uvs[tri[0]] + file_uvs[tri[1]] + file_uvs[tri[2]]) / 3;
        ASSERT_LT((label.sample(at) - file.sample(in_file)).cwiseAbs().maxCoeff(), 2e-3f) << what << " " << at.transpose();
      }
    };
    const fs::path obj = temp("axes.obj"), glb = temp("axes.glb");
    export_textured_mesh(scene, t, obj);
    EXPECT_NE(text_of(temp("axes.mtl")).find("map_Kd -clamp on "), std::string::npos);
    TextureSpec file_spec;
    file_spec.pattern = ImagePattern{texture_image_path(obj)};
    file_spec.wrap = Wrap::clamp;
    same(read_obj_uvs(obj), Texture(file_spec), "obj");
    export_textured_mesh(scene, t, glb);
    const GlbUvs g = read_glb_uvs(glb);
    const auto sampled = [](Wrap w) { return w == Wrap::border ? Wrap::clamp : w; };
    const auto gl = [](Wrap w) {
      return w == Wrap::repeat ? TINYGLTF_TEXTURE_WRAP_REPEAT
                               : w == Wrap::mirror ? TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT : TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
    };
    EXPECT_EQ(g.wrap_s, gl(spec.wrap.u));
    EXPECT_EQ(g.wrap_t, gl(spec.wrap.v));
    TextureSpec glb_spec;
    write_png(spec.wrap.any(Wrap::border) ? label.bordered().image : label.level(0), temp("axes-ring.png"));
    glb_spec.pattern = ImagePattern{temp("axes-ring.png")};
    glb_spec.wrap = WrapModes(sampled(spec.wrap.u), sampled(spec.wrap.v));
    std::vector<Vec2> st;
    for (const Vec2& p : g.st) st.emplace_back(p.x(), 1 - p.y());  // glTF's t runs down the image
    same(st, Texture(glb_spec), "glb");
    for (const fs::path& f : {obj, temp("axes.mtl"), texture_image_path(obj), glb, temp("axes-ring.png")}) fs::remove(f);
  }
}

// A color-blend PLY is not seam-split: its layers keep their supports' (u,v), whose u has
// period 1 for a reader's per-triangle unwrap, and each layer's comment gives its placement.
TEST(Export, LayeredPlyKeepsSupportUvsAndNamesEachLayersPlacement) {
  Scene scene = two_layer_blob();
  scene.textures.at("d").scale = Vec2(4, 2);
  scene.textures.at("d").offset = Vec2(0.5, 0);
  scene.textures.at("d").rotation_degrees = 15;
  scene.textures.at("d").wrap = Wrap::mirror;
  const TexturedMesh t = build_textured_mesh(scene, {});
  ASSERT_EQ(t.texturing.layers.size(), 2u);
  const fs::path ply = temp("placed-cb.ply");
  export_textured_mesh(scene, t, ply);
  std::ifstream in(ply, std::ios::binary);
  std::string header, line;
  while (std::getline(in, line) && line != "end_header") header += line + "\n";
  EXPECT_NE(header.find("texture c scale 1 1 rotation 0 offset 0 0 wrap repeat\n"), std::string::npos) << header;
  EXPECT_NE(header.find("texture d scale 4 2 rotation 15 offset 0.5 0 wrap mirror\n"), std::string::npos) << header;
  std::vector<float> row(12);
  for (std::size_t v = 0; v < t.mesh.positions.size(); ++v) {
    in.read(reinterpret_cast<char*>(row.data()), row.size() * sizeof(float));
    const UvLayer &l0 = t.texturing.layers[0], &l1 = t.texturing.layers[1];
    const Vec2 u0 = l0.uv_at(v), u1 = l1.uv_at(v);
    ASSERT_EQ(row[6], float(u0.x())) << v;
    ASSERT_EQ(row[7], float(u0.y())) << v;
    ASSERT_EQ(row[8], l0.weight_at(v)) << v;
    ASSERT_EQ(row[9], float(u1.x())) << v;
    ASSERT_EQ(row[10], float(u1.y())) << v;
    ASSERT_EQ(row[11], l1.weight_at(v)) << v;
    ASSERT_TRUE(row[9] >= 0 && row[9] <= 1) << v;  // a support's u, not a placed one
  }
  in.close();
  // A border wrap names its color, as the scene writes it.
  scene.textures.at("c").wrap = Wrap::border;
  scene.textures.at("c").border = Color(0x33 / 255.0f, 0x66 / 255.0f, 0x99 / 255.0f);
  export_textured_mesh(scene, t, ply);
  EXPECT_NE(text_of(ply).find("texture c scale 1 1 rotation 0 offset 0 0 wrap border border #336699\n"), std::string::npos);
  fs::remove(ply);
}

// glTF is +Y up; scenes are +Z up unless their camera says otherwise. The mesh's node turns the
// camera's up to +Y, and the vertex data stay in scene coordinates.
TEST(Export, GlbNodeTurnsTheScenesUpToPlusY) {
  Scene scene = sphere_mapped_blob();
  const TexturedMesh t = build_textured_mesh(scene, {});
  const fs::path glb = temp("up.glb");
  const auto node_turn = [&] {
    tinygltf::Model model;
    EXPECT_TRUE(load_glb(glb, model));
    EXPECT_EQ(model.nodes.size(), 1u);
    const std::vector<double>& r = model.nodes[0].rotation;
    return r.empty() ? Eigen::Quaterniond::Identity() : Eigen::Quaterniond(r[3], r[0], r[1], r[2]);
  };
  for (const Vec3& up : {Vec3(0, 0, 1), Vec3(0, 1, 0), Vec3(0, -1, 0), Vec3(1, 1, 0).normalized()}) {
    if (up == Vec3(0, 0, 1)) {
      scene.camera.reset();  // the default camera's up
    } else {
      scene.camera = Camera{};
      scene.camera->up = up;
    }
    export_textured_mesh(scene, t, glb);
    const Eigen::Quaterniond q = node_turn();
    EXPECT_NEAR(q.norm(), 1, 1e-12);
    EXPECT_LT((q * up - Vec3::UnitY()).norm(), 1e-7) << up.transpose();
  }
  const GlbUvs g = read_glb_uvs(glb);  // the data itself is untouched
  EXPECT_EQ(g.st.size(), split_seams(t.mesh, t.periodic, t.poles).positions.size());
  fs::remove(glb);
}


// The `v` and `vn` lines of an OBJ, in order.
std::vector<Vec3> read_obj_vectors(const fs::path& path, const std::string& tag) {
  std::ifstream in(path);
  std::vector<Vec3> out;
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(tag + " ", 0) == 0) {
      std::istringstream s(line.substr(tag.size() + 1));
      Vec3 v;
      s >> v.x() >> v.y() >> v.z();
      out.push_back(v);
    }
  return out;
}

// The POSITION or NORMAL floats of a .glb's first primitive, as 3-vectors.
std::vector<Vec3> read_glb_vectors(const tinygltf::Model& model, const std::string& attribute) {
  const tinygltf::Accessor& a = model.accessors.at(model.meshes.at(0).primitives.at(0).attributes.at(attribute));
  const tinygltf::BufferView& view = model.bufferViews[a.bufferView];
  const auto* f = reinterpret_cast<const float*>(model.buffers[view.buffer].data.data() + view.byteOffset + a.byteOffset);
  std::vector<Vec3> out;
  for (std::size_t k = 0; k < a.count; ++k) out.emplace_back(f[3 * k], f[3 * k + 1], f[3 * k + 2]);
  return out;
}

void expect_turned(const std::vector<Vec3>& plain, const std::vector<Vec3>& turned, const Eigen::Matrix3d& r,
                   double tol, const std::string& what) {
  ASSERT_EQ(plain.size(), turned.size()) << what;
  ASSERT_FALSE(plain.empty()) << what;
  double worst = 0;
  for (std::size_t k = 0; k < plain.size(); ++k) worst = std::max(worst, (r * plain[k] - turned[k]).norm());
  EXPECT_LT(worst, tol) << what;
}

// --y-up: every format's positions and normals turned by the rotation that takes the camera's up
// to +Y, everything else as without it (a .glb's node then turns nothing).
TEST(Export, YUpTurnsTheVertexDataOfEveryFormat) {
  for (const bool layered : {false, true}) {
    Scene scene = layered ? two_layer_blob() : sphere_mapped_blob();
    scene.camera = Camera{};
    scene.camera->up = Vec3(1, 1, 0).normalized();
    const TexturedMesh t = build_textured_mesh(scene, {});
    const Eigen::Matrix3d r = turn_up_to_y(scene).toRotationMatrix();
    ASSERT_LT((r * scene.camera->up - Vec3::UnitY()).norm(), 1e-12);
    MeshExportSettings y_up;
    y_up.y_up = true;
    const std::string tag = layered ? "yup-layered" : "yup";
    const fs::path obj = temp(tag + ".obj"), obj_up = temp(tag + "-up.obj");
    export_textured_mesh(scene, t, obj);
    export_textured_mesh(scene, t, obj_up, y_up);
    for (const char* v : {"v", "vn"})
      expect_turned(read_obj_vectors(obj, v), read_obj_vectors(obj_up, v), r, 1e-6, tag + " obj " + v);
    EXPECT_EQ(read_obj_uvs(obj), read_obj_uvs(obj_up));
    const fs::path glb = temp(tag + ".glb"), glb_up = temp(tag + "-up.glb");
    export_textured_mesh(scene, t, glb);
    export_textured_mesh(scene, t, glb_up, y_up);
    tinygltf::Model plain, turned;
    ASSERT_TRUE(load_glb(glb, plain) && load_glb(glb_up, turned));
    EXPECT_EQ(plain.nodes.at(0).rotation.size(), 4u);
    EXPECT_TRUE(turned.nodes.at(0).rotation.empty());
    for (const char* attr : {"POSITION", "NORMAL"})
      expect_turned(read_glb_vectors(plain, attr), read_glb_vectors(turned, attr), r, 1e-6, tag + " glb " + attr);
    const fs::path ply = temp(tag + ".ply"), ply_up = temp(tag + "-up.ply");
    export_textured_mesh(scene, t, ply);
    export_textured_mesh(scene, t, ply_up, y_up);
    const PlyVertices a = read_ply_vertices(ply), b = read_ply_vertices(ply_up);
    ASSERT_EQ(a.names, b.names);
    ASSERT_EQ(a.rows.size(), b.rows.size());
    std::vector<Vec3> pa, pb, na, nb;
    for (std::size_t k = 0; k < a.rows.size(); ++k) {
      pa.emplace_back(a.rows[k][0], a.rows[k][1], a.rows[k][2]);
      pb.emplace_back(b.rows[k][0], b.rows[k][1], b.rows[k][2]);
      na.emplace_back(a.rows[k][3], a.rows[k][4], a.rows[k][5]);
      nb.emplace_back(b.rows[k][3], b.rows[k][4], b.rows[k][5]);
      EXPECT_TRUE(std::equal(a.rows[k].begin() + 6, a.rows[k].end(), b.rows[k].begin() + 6)) << k;  // uvs, weights
    }
    expect_turned(pa, pb, r, 1e-6, tag + " ply positions");
    expect_turned(na, nb, r, 1e-6, tag + " ply normals");
    for (const fs::path& p : {obj, obj_up, glb, glb_up, ply, ply_up}) fs::remove(p);
    for (const std::string& f : {tag + ".mtl", tag + "_texture.png", tag + "-up.mtl", tag + "-up_texture.png"})
      fs::remove(temp(f));
  }
}

// A color-blend surface of one primitive has one uv set, exported as a single support's is, with
// that primitive's texture and placement: they had been `texturing`'s (here another texture).
TEST(Export, ColorBlendOfOnePrimitiveCarriesThatPrimitivesTexture) {
  Scene scene = parse_scene(R"({"blobtex": 1,
    "textures": {"own": {"checker": {"cells": [8, 4], "colors": ["#ff0000", "#ffffff"]}, "scale": [2, 1]},
                 "global": {"checker": {"cells": [8, 4], "colors": ["#0000ff", "#ffffff"]}}},
    "model": {"point": {"center": [0, 0, 0], "radius": 1.5},
              "support": {"sphere": {"center": [0, 0, 0], "radius": 2}}, "texture": "own"},
    "texturing": {"method": "color-blend", "support": {"sphere": {"center": [0, 0, 0], "radius": 2}}, "texture": "global"},
    "mesh": {"resolution": 24}})",
                            "one.json");
  const TexturedMesh t = build_textured_mesh(scene, {});
  ASSERT_EQ(t.texturing.layers.size(), 1u);
  const Image own = Texture(scene.textures.at("own")).level(0);
  const fs::path obj = temp("one.obj"), ply = temp("one.ply"), glb = temp("one.glb");
  export_textured_mesh(scene, t, obj);
  EXPECT_EQ(read_image(texture_image_path(obj)).rgb, own.rgb);
  export_textured_mesh(scene, t, ply);
  EXPECT_EQ(read_image(texture_image_path(ply)).rgb, own.rgb);
  export_textured_mesh(scene, t, glb);
  tinygltf::Model model;
  ASSERT_TRUE(load_glb(glb, model));
  ASSERT_EQ(model.images.size(), 1u);
  std::vector<unsigned char> rgba;  // tinygltf decodes to RGBA
  for (std::size_t i = 0; i < own.rgb.size(); i += 3) rgba.insert(rgba.end(), {own.rgb[i], own.rgb[i + 1], own.rgb[i + 2], 255});
  EXPECT_EQ(model.images[0].image, rgba);
  // The uvs take "own"'s scale: u spans twice the support's.
  const std::vector<Vec2> vt = read_obj_uvs(obj);
  const TriangleMesh split = split_seams(t.mesh, t.periodic, t.poles);
  ASSERT_EQ(vt.size(), split.uvs.size());
  for (std::size_t k = 0; k < vt.size(); ++k) ASSERT_NEAR(vt[k].x(), 2 * split.uvs[k].x(), 1e-6) << k;
  for (const fs::path& p : {obj, ply, glb, texture_image_path(obj), texture_image_path(ply), temp("one.mtl")})
    fs::remove(p);
}

// An accessor's values as doubles, `normalized` integers divided by their type's largest value
// (KHR_mesh_quantization), in the bufferView's stride.
std::vector<double> accessor_values(const tinygltf::Model& m, int index) {
  const tinygltf::Accessor& a = m.accessors[size_t(index)];
  const tinygltf::BufferView& v = m.bufferViews[size_t(a.bufferView)];
  const unsigned char* base = m.buffers[size_t(v.buffer)].data.data() + v.byteOffset + a.byteOffset;
  const int n = tinygltf::GetNumComponentsInType(a.type), size = tinygltf::GetComponentSizeInBytes(a.componentType);
  const size_t stride = v.byteStride ? v.byteStride : size_t(n * size);
  std::vector<double> out;
  for (size_t i = 0; i < a.count; ++i)
    for (int c = 0; c < n; ++c) {
      const unsigned char* p = base + i * stride + size_t(c * size);
      double x = 0;
      switch (a.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT: { float f; std::memcpy(&f, p, 4); x = f; break; }
        case TINYGLTF_COMPONENT_TYPE_SHORT: { std::int16_t s; std::memcpy(&s, p, 2); x = a.normalized ? s / 32767.0 : s; break; }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { std::uint16_t s; std::memcpy(&s, p, 2); x = a.normalized ? s / 65535.0 : s; break; }
        case TINYGLTF_COMPONENT_TYPE_BYTE: { std::int8_t s; std::memcpy(&s, p, 1); x = a.normalized ? s / 127.0 : s; break; }
        default: ADD_FAILURE() << "component type " << a.componentType;
      }
      out.push_back(x);
    }
  return out;
}

// --quantize (KHR_mesh_quantization, required): 16-bit positions on the mesh's box, which the
// node scales back (one factor for all axes) and moves; byte normals; 16-bit uvs, on their own
// box where they leave [0, 1] (KHR_texture_transform, then required, maps them back). Decoded,
// every value is within its grid step of the float file's.
TEST(Export, QuantizedGlbDecodesToTheFloatMeshWithinItsGrid) {
  TriangleMesh mesh;
  mesh.positions = {Vec3(-1, 2, 0.5), Vec3(3, 2.5, 0.25), Vec3(0.5, 4, 1), Vec3(1.2, 2.2, 0.4)};
  for (const Vec3& n : {Vec3(0, 0, 1), Vec3(1, 2, 3), Vec3(-1, 0, 0.2), Vec3(0.3, -0.7, 0.5)}) mesh.normals.push_back(n.normalized());
  mesh.triangles = {Eigen::Vector3i(0, 1, 2), Eigen::Vector3i(0, 3, 1)};
  const Image image = Image::filled(4, 4, Color(1, 0, 0));
  const Vec3 up(0, 0, 1);
  for (const double reach : {1.0, 1.5}) {  // uvs within [0, 1], then past it
    SCOPED_TRACE(reach);
    mesh.uvs = {Vec2(0, 0), Vec2(reach, 0.25), Vec2(0.5, 1), Vec2(0.125, 0.5)};
    const GlbMesh g = encode_glb_mesh(mesh, {borrowed(image), Wrap::repeat, true});
    const fs::path plain = temp("plain.glb"), packed = temp("quantized.glb");
    write_glb(g, up, plain, false);
    write_glb(g, up, packed, true);
    tinygltf::Model f, q;
    ASSERT_TRUE(load_glb(plain, f));
    ASSERT_TRUE(load_glb(packed, q));
    const std::vector<std::string> required =
        reach <= 1 ? std::vector<std::string>{"KHR_mesh_quantization"}
                   : std::vector<std::string>{"KHR_mesh_quantization", "KHR_texture_transform"};
    EXPECT_EQ(q.extensionsRequired, required);
    EXPECT_EQ(q.extensionsUsed, required);
    const tinygltf::Primitive &pf = f.meshes[0].primitives[0], &pq = q.meshes[0].primitives[0];
    const tinygltf::Node& node = q.nodes[0];
    ASSERT_EQ(node.scale.size(), 3u);
    EXPECT_EQ(node.scale[0], node.scale[1]);  // one factor: normals keep their directions
    EXPECT_EQ(node.scale[0], node.scale[2]);
    EXPECT_EQ(node.rotation, f.nodes[0].rotation);
    const double half = node.scale[0];
    EXPECT_DOUBLE_EQ(half, 2.0);  // the box's largest half side (x: −1 … 3)
    // The node maps q to T + R (half · q): undo T and R to compare in the mesh's own frame.
    const Eigen::Quaterniond r = turn_to_y(up);
    const Vec3 t(node.translation[0], node.translation[1], node.translation[2]);
    const std::vector<double> a = accessor_values(f, pf.attributes.at("POSITION")),
                              b = accessor_values(q, pq.attributes.at("POSITION"));
    ASSERT_EQ(a.size(), b.size());
    for (size_t v = 0; v < a.size() / 3; ++v) {
      const Vec3 local = r.inverse() * t + half * Vec3(b[3 * v], b[3 * v + 1], b[3 * v + 2]);
      EXPECT_LT((local - Vec3(a[3 * v], a[3 * v + 1], a[3 * v + 2])).cwiseAbs().maxCoeff(), half / 32767 + 1e-6) << v;
    }
    EXPECT_EQ(q.accessors[size_t(pq.attributes.at("POSITION"))].componentType, TINYGLTF_COMPONENT_TYPE_SHORT);
    const std::vector<double> na = accessor_values(f, pf.attributes.at("NORMAL")), nb = accessor_values(q, pq.attributes.at("NORMAL"));
    for (size_t k = 0; k < na.size(); ++k) EXPECT_NEAR(nb[k], na[k], 0.5 / 127 + 1e-9) << k;
    const tinygltf::Accessor& uv = q.accessors[size_t(pq.attributes.at("TEXCOORD_0"))];
    EXPECT_EQ(uv.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
    // The material's transform: none in [0, 1]; else the uvs' box, u over [0, 1.5] (t = 1 − v
    // spans [0, 1]), and uv = offset + scale · q.
    const tinygltf::ExtensionMap& ext = q.materials.at(0).pbrMetallicRoughness.baseColorTexture.extensions;
    double offset[2] = {0, 0}, scale[2] = {1, 1};
    if (reach > 1) {
      ASSERT_EQ(ext.count("KHR_texture_transform"), 1u);
      const tinygltf::Value& tt = ext.at("KHR_texture_transform");
      for (int c = 0; c < 2; ++c) {
        offset[c] = tt.Get("offset").Get(c).GetNumberAsDouble();
        scale[c] = tt.Get("scale").Get(c).GetNumberAsDouble();
      }
      EXPECT_EQ(offset[0], 0.0);
      EXPECT_EQ(offset[1], 0.0);
      EXPECT_EQ(scale[0], 1.5);
      EXPECT_EQ(scale[1], 1.0);
      EXPECT_FALSE(tt.Has("rotation"));
    } else {
      EXPECT_TRUE(ext.empty());
    }
    const std::vector<double> ua = accessor_values(f, pf.attributes.at("TEXCOORD_0")),
                              ub = accessor_values(q, pq.attributes.at("TEXCOORD_0"));
    for (size_t k = 0; k < ua.size(); ++k)
      EXPECT_NEAR(offset[k % 2] + scale[k % 2] * ub[k], ua[k], 0.5 * scale[k % 2] / 65535 + 1e-9) << k;
    EXPECT_EQ(accessor_values(q, pq.indices), accessor_values(f, pf.indices));
    fs::remove(plain);
    fs::remove(packed);
  }
  // uvs over more than 16384 texels of their image (here 4 texels a unit, u over 4200 units)
  // would step more than a quarter texel in 16 bits: they stay floats, with no transform.
  {
    mesh.uvs = {Vec2(0, 0), Vec2(4200, 0.25), Vec2(0.5, 1), Vec2(0.125, 0.5)};
    const fs::path packed = temp("coarse.glb");
    write_glb(encode_glb_mesh(mesh, {borrowed(image), Wrap::repeat, true}), up, packed, true);
    tinygltf::Model q;
    ASSERT_TRUE(load_glb(packed, q));
    EXPECT_EQ(q.extensionsRequired, std::vector<std::string>{"KHR_mesh_quantization"});
    const int uv = q.meshes[0].primitives[0].attributes.at("TEXCOORD_0");
    EXPECT_EQ(q.accessors[size_t(uv)].componentType, TINYGLTF_COMPONENT_TYPE_FLOAT);
    EXPECT_EQ(accessor_values(q, uv)[2], 4200.0);
    EXPECT_TRUE(q.materials.at(0).pbrMetallicRoughness.baseColorTexture.extensions.empty());
    fs::remove(packed);
  }
  // A real surface's file: positions 12 → 8 bytes and normals 12 → 4 a vertex.
  const Scene scene = sphere_mapped_blob();
  const TexturedMesh t = build_textured_mesh(scene, {});
  MeshExportSettings quantized;
  quantized.quantize = true;
  const fs::path plain = temp("blob.glb"), packed = temp("blob-quantized.glb");
  export_textured_mesh(scene, t, plain);
  const MeshFile file = export_textured_mesh(scene, t, packed, quantized);
  EXPECT_EQ(file.vertices, export_textured_mesh(scene, t, plain).vertices);
  const double saved = double(fs::file_size(plain) - fs::file_size(packed)) / double(file.vertices);
  EXPECT_GT(saved, 11.5) << saved << " bytes a vertex";  // 12 less, but for the JSON's few more
  fs::remove(plain);
  fs::remove(packed);
}

// A color-blend mesh to .glb and .obj: its layers baked into one atlas of charts (vertices shared
// inside each chart), sampled clamped and mipmapped.
TEST(Export, ColorBlendGoesToGlbAndObjThroughABakedAtlas) {
  Scene scene = two_layer_blob();
  const TexturedMesh t = build_textured_mesh(scene, {});
  ASSERT_EQ(t.texturing.layers.size(), 2u);
  const BakedAtlas atlas = bake_atlas(raster_input(scene, t, load_textures(scene)));
  const std::size_t corners = atlas.mesh.positions.size();
  EXPECT_LT(corners, t.mesh.positions.size() + t.mesh.positions.size() / 4);  // border copies only

  const fs::path glb = temp("cb.glb");
  export_textured_mesh(scene, t, glb);
  tinygltf::Model model;
  ASSERT_TRUE(load_glb(glb, model));
  const auto& prim = model.meshes.at(0).primitives.at(0);
  EXPECT_EQ(model.accessors[prim.attributes.at("POSITION")].count, corners);
  EXPECT_EQ(model.accessors[prim.attributes.at("TEXCOORD_0")].count, corners);
  ASSERT_EQ(model.images.size(), 1u);
  EXPECT_EQ(model.images[0].width, atlas.image.width);
  EXPECT_EQ(model.images[0].height, atlas.image.height);
  EXPECT_EQ(model.images[0].image, atlas.image.rgb.size() == 0 ? std::vector<unsigned char>{} : [&] {
    std::vector<unsigned char> rgba;  // tinygltf decodes to RGBA
    for (std::size_t i = 0; i < atlas.image.rgb.size(); i += 3)
      rgba.insert(rgba.end(), {atlas.image.rgb[i], atlas.image.rgb[i + 1], atlas.image.rgb[i + 2], 255});
    return rgba;
  }());
  ASSERT_EQ(model.samplers.size(), 1u);
  EXPECT_EQ(model.samplers[0].wrapS, TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE);
  EXPECT_EQ(model.samplers[0].wrapT, TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE);
  EXPECT_EQ(model.samplers[0].minFilter, TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_LINEAR);

  const fs::path obj = temp("cb.obj"), mtl = temp("cb.mtl"), png = temp("cb_texture.png");
  export_textured_mesh(scene, t, obj);
  std::ifstream in(obj);
  std::size_t v = 0, vt = 0, f = 0;
  for (std::string line; std::getline(in, line);) {
    v += line.rfind("v ", 0) == 0, vt += line.rfind("vt ", 0) == 0, f += line.rfind("f ", 0) == 0;
  }
  EXPECT_EQ(v, corners);
  EXPECT_EQ(vt, corners);
  EXPECT_EQ(f, t.mesh.triangles.size());
  std::ifstream m(mtl);
  const std::string material((std::istreambuf_iterator<char>(m)), {});
  // No option: the uvs lie inside the charts, and three.js reads any other option as the file name.
  EXPECT_NE(material.find("map_Kd " + png.filename().string() + "\n"), std::string::npos) << material;
  EXPECT_EQ(read_image(png).rgb, atlas.image.rgb);
  for (const fs::path& p : {glb, obj, mtl, png}) fs::remove(p);
  // An atlas that cannot be made (here: no gutter) is a RunError naming the file, with nothing
  // written.
  MeshExportSettings bad;
  bad.atlas.gutter = 0;
  const fs::path none = temp("cb-none.glb");
  try {
    export_textured_mesh(scene, t, none, bad);
    ADD_FAILURE() << "no error";
  } catch (const RunError& e) {
    EXPECT_NE(std::string(e.what()).find(none.string() + ": bake_atlas"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(none));
}

namespace {

// How far a render of the baked mesh, with its atlas as its one texture, is from a render of the
// layered mesh: close up (480 × 360) and minified (120 × 90, where the renderer reads the atlas's
// coarser mip levels).
struct AtlasDifference {
  struct Pixels {
    double mean = 0, far = 0;  // largest channel difference over the surface; share beyond 64
    long surface = 0;
  } close, small;
  int width = 0, height = 0;  // the atlas's
};
AtlasDifference atlas_difference(const Scene& scene, const AtlasSettings& s) {
  const TexturedMesh t = build_textured_mesh(scene, {});
  const TextureSet textures = load_textures(scene);
  const RasterInput layered = raster_input(scene, t, textures);
  const BakedAtlas atlas = bake_atlas(layered, s);
  const fs::path png = temp("atlas.png");
  write_png(atlas.image, png);
  TextureSpec spec;
  spec.pattern = ImagePattern{png};
  spec.wrap = Wrap::clamp;
  const Texture texture(spec);
  fs::remove(png);
  RasterInput baked;
  baked.mesh = &atlas.mesh;
  baked.layers = {TextureLayer{nullptr, nullptr, &texture, false, false}};
  Aabb box;
  for (const Vec3& p : t.mesh.positions) box.extend(p);
  const auto compare = [&](int width, int height) {
    RenderSettings view = render_settings(scene, box);
    view.image.width = width, view.image.height = height;
    view.camera = frame_bounds(box, double(width) / height);
    const Image a = rasterize(layered, view), b = rasterize(baked, view);
    AtlasDifference::Pixels out;
    long far = 0;
    for (std::size_t i = 0; i < a.rgb.size(); i += 3) {
      int d = 0;
      for (int c = 0; c < 3; ++c) d = std::max(d, std::abs(int(a.rgb[i + c]) - int(b.rgb[i + c])));
      const bool background = a.rgb[i] == b.rgb[i] && d == 0 && a.rgb[i] == a.rgb[0];
      if (background) continue;
      ++out.surface;
      out.mean += d;
      far += d > 64;
    }
    out.mean /= double(std::max(1L, out.surface));
    out.far = double(far) / double(std::max(1L, out.surface));
    return out;
  };
  return {compare(480, 360), compare(120, 90), atlas.image.width, atlas.image.height};
}

}  // namespace

// The baked mesh, rendered with its atlas as its one texture, shows what the layered mesh
// shows: the same colors up to the atlas's resampling, close up and minified.
TEST(Export, BakedAtlasRendersAsTheLayeredMesh) {
  AtlasSettings s;
  s.max_edge_texels = 32;  // denser than the render: its coarser mip levels are read too
  // Measured (a 1152 × 1204 atlas of 6 charts): 480 × 360 0.83 and no pixel beyond 64 (the
  // per-triangle cells of the atlas before this one: 1.58 and 7 of 42 880); 120 × 90, where the
  // atlas is minified ~10×, 2.93 and none.
  const AtlasDifference d = atlas_difference(two_layer_blob(), s);
  ASSERT_GT(d.close.surface, 40000);
  ASSERT_GT(d.small.surface, 2500);
  EXPECT_LT(d.close.mean, 1.2) << "mean largest channel difference, of 255";
  EXPECT_LT(d.close.far, 1e-4) << "share of pixels that differ by more than a quarter";
  EXPECT_LT(d.small.mean, 3.5);
  EXPECT_LT(d.small.far, 2e-3);
}

// An atlas holds no more texels than its textures have detail for: with coarse textures (a 2 × 1
// checker, 128 × 64 texels, and a 4 × 4 one, 256²) the default bound of twice their density
// makes a far smaller atlas than the mesh's median edge asks for, which renders as close to the
// layered mesh as the edge's.
TEST(Export, CoarseTexturesBakeIntoASmallerAtlasThatRendersAlike) {
  Scene scene = two_layer_blob();
  std::get<CheckerPattern>(scene.textures.at("c").pattern).cells_u = 2;
  std::get<CheckerPattern>(scene.textures.at("c").pattern).cells_v = 1;
  AtlasSettings edge_only;
  edge_only.texture_texels = 0;
  const AtlasDifference by_edge = atlas_difference(scene, edge_only), by_texture = atlas_difference(scene, {});
  const double texels_edge = double(by_edge.width) * by_edge.height, texels = double(by_texture.width) * by_texture.height;
  EXPECT_LT(texels, 0.25 * texels_edge) << by_texture.width << "x" << by_texture.height << " against " << by_edge.width
                                        << "x" << by_edge.height;
  // Measured: 1968 × 2048 by the edge, 648 × 680 by the textures; mean differences 0.29 and 0.31
  // close up, 0.81 and 1.08 minified, no pixel beyond 64 in either.
  for (const AtlasDifference* d : {&by_edge, &by_texture}) {
    EXPECT_LT(d->close.mean, 0.6) << d->width;
    EXPECT_LT(d->close.far, 1e-4) << d->width;
    EXPECT_LT(d->small.mean, 2.0) << d->width;
    EXPECT_LT(d->small.far, 1e-3) << d->width;
  }
  EXPECT_LT(by_texture.close.mean, by_edge.close.mean + 0.2);
}

// A texture shows no seam on a support whose u wraps only when its placement steps that seam by
// whole periods of its wrap (the review's label, keyed to turn 5°, broke along the cylinder's
// seam: half the band 0.35 of a period above the other).
TEST(Warnings, ATextureThatCannotWrapItsSupportsSeamIsNamed) {
  const auto warnings = [](const std::string& texture, const std::string& support) {
    return texture_seam_warnings(parse_scene(R"({"blobtex": 1, "textures": {"t": {)" + texture + R"(}},
        "model": {"point": {"center": [0, 0, 0], "radius": 1}},
        "texturing": {"support": )" + support + R"(, "texture": "t"}, "animation": {"frames": 2}})", "seam.json"));
  };
  const std::string cylinder = R"({"cylinder": {"center": [0, 0, 0], "axis": [0, 0, 1], "radius": 0.5, "height": 2}})";
  const std::string torus = R"({"torus": {"center": [0, 0, 0], "axis": [0, 0, 1], "major": 0.5, "minor": 0.2}})";
  const std::string plane = R"({"plane": {"point": [0, 0, 0], "normal": [0, 0, 1], "extent": 1}})";
  EXPECT_TRUE(warnings(R"("uvgrid": {}, "scale": [4, 1.5], "offset": [0.3, 0.1])", cylinder).empty());
  EXPECT_TRUE(warnings(R"("uvgrid": {}, "rotation": 90, "scale": 2)", cylinder).empty());
  EXPECT_TRUE(warnings(R"("uvgrid": {}, "wrap": "clamp", "scale": [2.5, 1])", cylinder).empty());
  EXPECT_TRUE(warnings(R"("uvgrid": {}, "wrap": "border", "scale": [2.5, 1], "rotation": 5)", cylinder).empty());
  EXPECT_TRUE(warnings(R"("uvgrid": {}, "scale": [2.5, 1], "rotation": 5)", plane).empty());
  EXPECT_TRUE(warnings(R"("uvgrid": {}, "wrap": "mirror", "scale": [4, 1])", cylinder).empty());

  const std::vector<std::string> turned = warnings(R"("uvgrid": {}, "scale": [4, 1], "rotation": 5)", cylinder);
  ASSERT_EQ(turned.size(), 1u);
  EXPECT_NE(turned[0].find("seam.json: /textures/t on the support at /texturing/support: its placement moves the "
                           "texture by (3.98478, 0.348623) across the support's u seam"),
            std::string::npos)
      << turned[0];
  EXPECT_NE(turned[0].find("a rotation other than a multiple of 90° never wraps"), std::string::npos);
  const std::vector<std::string> scaled = warnings(R"("uvgrid": {}, "scale": [2.5, 1])", cylinder);
  ASSERT_EQ(scaled.size(), 1u);
  EXPECT_NE(scaled[0].find("by (2.5, 0)"), std::string::npos) << scaled[0];
  EXPECT_NE(scaled[0].find("use a whole-number scale along u"), std::string::npos) << scaled[0];
  const std::vector<std::string> mirrored = warnings(R"("uvgrid": {}, "wrap": "mirror", "scale": [3, 1])", cylinder);
  ASSERT_EQ(mirrored.size(), 1u);
  EXPECT_NE(mirrored[0].find("not whole pairs of periods (mirror)"), std::string::npos) << mirrored[0];
  // A torus's v wraps too.
  const std::vector<std::string> tube = warnings(R"("uvgrid": {}, "scale": [2, 1.5])", torus);
  ASSERT_EQ(tube.size(), 1u);
  EXPECT_NE(tube[0].find("across the support's v seam"), std::string::npos) << tube[0];
  // Keys that turn the texture by 90° pass through 22.5° a quarter of the way.
  const std::vector<std::string> keyed =
      warnings(R"("uvgrid": {}, "keys": [{"time": 0, "rotation": 0}, {"time": 1, "rotation": 90}])", cylinder);
  ASSERT_EQ(keyed.size(), 1u);
  EXPECT_NE(keyed[0].find("its placement at t = 0.25 moves"), std::string::npos) << keyed[0];
  EXPECT_TRUE(warnings(R"("uvgrid": {}, "keys": [{"time": 0, "offset": [0, 0]}, {"time": 1, "offset": [-1, 0.5]}])", cylinder).empty());
  // Whole periods at every time checked, fractions between them: a scale keyed from 2 to 6 is 3,
  // 4 and 5 at the quarter points, and 2.1 at t = 0.025; a whole turn is a quarter turn at each.
  for (const char* keys : {R"([{"time": 0, "scale": 2}, {"time": 1, "scale": 6}])",
                           R"([{"time": 0, "rotation": 0}, {"time": 2, "rotation": 360}])"}) {
    const std::vector<std::string> w = warnings(std::string(R"("uvgrid": {}, "keys": )") + keys, cylinder);
    ASSERT_EQ(w.size(), 1u) << keys;
    EXPECT_NE(w[0].find("whole periods at both but fractions in between"), std::string::npos) << w[0];
  }
  const std::vector<std::string> changing = warnings(R"("uvgrid": {}, "keys": [{"time": 0, "scale": 2}, {"time": 1, "scale": 6}])", cylinder);
  EXPECT_NE(changing[0].find("seam by (2, 0) at t = 0 and (3, 0) at t = 0.25"), std::string::npos) << changing[0];
  // A checker looks the same two cells on: 8 cells at scale 1.5 step by 12 cells (the review's
  // false alarm), 7 cells at 1.5 by 10.5.
  EXPECT_TRUE(warnings(R"("checker": {"cells": 8}, "scale": [1.5, 1])", cylinder).empty());
  EXPECT_EQ(warnings(R"("checker": {"cells": 7}, "scale": [1.5, 1])", cylinder).size(), 1u);
  EXPECT_EQ(warnings(R"("checker": {"cells": 8}, "scale": [1.5, 1], "wrap": "mirror")", cylinder).size(), 1u);
}

// Under color-blend each part's support and texture are checked, named by the part's support.
TEST(Warnings, EachPartsTextureIsCheckedOnItsOwnSupport) {
  const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"a": {"checker": {}}, "b": {"uvgrid": {}, "scale": [1.5, 1]}},
      "model": {"blend": [
        {"point": {"center": [0, 0, 0], "radius": 1}, "texture": "a",
         "support": {"sphere": {"center": [0, 0, 0], "radius": 0.3}}},
        {"point": {"center": [1, 0, 0], "radius": 1}, "texture": "b",
         "support": {"sphere": {"center": [1, 0, 0], "radius": 0.3}}}]},
      "texturing": {"method": "color-blend"}})", "parts.json");
  const std::vector<std::string> w = texture_seam_warnings(scene);
  ASSERT_EQ(w.size(), 1u);
  EXPECT_NE(w[0].find("/textures/b on the support at /model/blend/1/support"), std::string::npos) << w[0];
}

// Slerp takes the shorter arc (DESIGN §2): keys written 360° apart do not turn, 270° apart turn
// 90° back. Said, with both keys' pointers; keys under 180° apart are not.
TEST(Warnings, KeysThatTurnTheShortWayRoundAreNamed) {
  const auto warnings = [](const std::string& a, const std::string& b) {
    return keyframe_warnings(parse_scene(R"({"blobtex": 1, "model": {"blend": [
        {"point": {"center": [0, 0, 0], "radius": 1}},
        {"point": {"center": [1, 0, 0], "radius": 1}, "keys": [
          {"time": 0, "rotate": {"axis": [0, 0, 1], "degrees": )" + a + R"(}},
          {"time": 1, "rotate": {"axis": [0, 0, 1], "degrees": )" + b + R"(}}]}]}})", "turn.json"));
  };
  EXPECT_TRUE(warnings("0", "170").empty());
  EXPECT_TRUE(warnings("-80", "90").empty());
  EXPECT_TRUE(warnings("30", "30").empty());
  const std::vector<std::string> full = warnings("0", "360");
  ASSERT_EQ(full.size(), 1u);
  EXPECT_EQ(full[0], "turn.json: /model/blend/1/keys/0 to /model/blend/1/keys/1: the rotations are 180° or more apart "
                     "as written; keys turn by the shorter arc (no turn at all), so put keys less than 180° apart "
                     "along the turn you mean");
  const std::vector<std::string> back = warnings("0", "270");
  ASSERT_EQ(back.size(), 1u);
  EXPECT_NE(back[0].find("(90°)"), std::string::npos) << back[0];
  EXPECT_EQ(warnings("0", "180").size(), 1u);
}

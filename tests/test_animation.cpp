// Animation (issue 6): sliding of the paper's Figure 3, the split of Figure 11, rigid blending of
// Figure 10, frame slices of `animate`, video assembly and image strips.
#include "blobtex/animation.hpp"
#include "blobtex/pipeline.hpp"
#include "pipeline/gltf.hpp"
#include "scratch_dir.hpp"

#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <numbers>
#include <fstream>
#include <set>
#include <sstream>
#include <sys/wait.h>
#include <unistd.h>

using namespace blobtex;
namespace fs = std::filesystem;

namespace {

Scene paper(const std::string& name) { return load_scene(fs::path(BLOBTEX_SOURCE_DIR) / "scenes/paper" / name); }

MethodVariant variant(Method m, BlendMode b = BlendMode::linear) {
  MethodVariant v;
  v.method = m;
  v.blend = b;
  return v;
}

const fs::path& scratch() { return blobtex::test::scratch_dir("blobtex-anim-"); }

int run_cli(const std::string& args, std::string* err = nullptr, const std::string& env = "") {
  const fs::path log = scratch() / "stderr.txt";
  const std::string cmd = env + " " + BLOBTEX_CLI + " " + args + " 2>" + log.string() + " >/dev/null";
  const int status = std::system(cmd.c_str());
  if (err) {
    std::ifstream in(log);
    std::stringstream ss;
    ss << in.rdbuf();
    *err = ss.str();
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::set<std::string> names(const fs::path& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.insert(e.path().filename().string());
  return out;
}

// A small animated scene: a point moving past another, 5 frames of 40×30 pixels. No camera: the
// one framing the whole animation must come out the same for a slice.
fs::path tiny_scene() {
  const fs::path p = scratch() / "tiny.json";
  std::ofstream(p) << R"({"blobtex": 1,
    "textures": {"c": {"checker": {"cells": [8, 4]}}},
    "model": {"blend": [{"point": {"center": [0, 0, 0], "radius": 2}},
                        {"point": {"center": [1, 0, 0], "radius": 1.5},
                         "keys": [{"time": 0}, {"time": 1, "translate": [0, 0, 1]}]}]},
    "texturing": {"method": "transform-blend", "support": {"sphere": {"center": [0, 0, 0], "radius": 2}},
                  "texture": "c"},
    "mesh": {"resolution": 16},
    "image": {"width": 40, "height": 30, "samples": 1},
    "animation": {"frames": 5, "fps": 10}})";
  return p;
}

}  // namespace

// Reads a .glb back with tinygltf (a failed load is a test failure).
tinygltf::Model load_glb(const fs::path& path) {
  tinygltf::TinyGLTF loader;
  tinygltf::Model model;
  std::string err, warn;
  EXPECT_TRUE(loader.LoadBinaryFromFile(&model, &err, &warn, path.string())) << path << ": " << err;
  return model;
}

// The floats an accessor holds (tightly packed, as blobtex writes them).
std::vector<float> floats(const tinygltf::Model& m, int accessor) {
  const tinygltf::Accessor& a = m.accessors.at(accessor);
  const tinygltf::BufferView& v = m.bufferViews.at(a.bufferView);
  const int per = a.type == TINYGLTF_TYPE_VEC3 ? 3 : a.type == TINYGLTF_TYPE_VEC2 ? 2 : 1;
  std::vector<float> out(a.count * per);
  std::memcpy(out.data(), m.buffers.at(v.buffer).data.data() + v.byteOffset + a.byteOffset, out.size() * 4);
  return out;
}

// The scale (x component) that node `node`'s STEP scale channel gives at time t: the last key at
// or before t, or the first key before any.
double step_scale(const tinygltf::Model& m, int node, double t) {
  const tinygltf::Animation& a = m.animations.at(0);
  for (const auto& c : a.channels) {
    if (c.target_node != node || c.target_path != "scale") continue;
    const tinygltf::AnimationSampler& s = a.samplers.at(c.sampler);
    EXPECT_EQ(s.interpolation, "STEP");
    const std::vector<float> times = floats(m, s.input), scales = floats(m, s.output);
    EXPECT_EQ(scales.size(), 3 * times.size());
    EXPECT_TRUE(std::is_sorted(times.begin(), times.end()));
    std::size_t k = 0;
    while (k + 1 < times.size() && times[k + 1] <= t) ++k;
    return scales[3 * k];
  }
  ADD_FAILURE() << "no scale channel for node " << node;
  return -1;
}

// Figure 3: one fixed support under a moving part slides; supports carried by the primitives don't.
TEST(Sliding, Figure3FixedSupportSlidesPerPrimitiveSupportsDoNot) {
  const Scene scene = paper("fig03.json");
  SlidingSettings s;
  s.resolution = 40;
  s.max_points = 300;
  s.max_frames = 5;
  const std::vector<MethodVariant> variants = {variant(Method::single), variant(Method::color_blend),
                                               variant(Method::transform_blend),
                                               variant(Method::transform_blend, BlendMode::rigid)};
  const std::vector<MethodReport> r = compare_methods(scene, variants, s);
  ASSERT_EQ(r.size(), 4u);
  for (const MethodReport& m : r) {
    ASSERT_TRUE(m.available) << m.error;
    EXPECT_EQ(m.sliding.first_frame, 0);
    EXPECT_EQ(m.sliding.frames, 5);
    EXPECT_GT(m.sliding.samples, 1000);
    EXPECT_LE(m.sliding.p95, m.sliding.max);
  }
  const double single = r[0].sliding.mean;
  EXPECT_GT(single, 1.0);
  for (std::size_t k = 1; k < r.size(); ++k) {
    SCOPED_TRACE(r[k].variant.label);
    EXPECT_LT(r[k].sliding.mean, 0.5);
    EXPECT_LT(10 * r[k].sliding.mean, single);
  }
}

// A lone primitive turning rigidly with its support (transform-blend) does not slide at all.
TEST(Sliding, RigidMotionOfALonePrimitiveIsZero) {
  Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}}},
    "model": {"segment": {"a": [-1, 0, 0], "b": [1, 0, 0], "radius": 1.5},
              "keys": [{"time": 0}, {"time": 1, "rotate": {"axis": [0, 0, 1], "degrees": 50}, "translate": [0.5, 0, 0]}]},
    "texturing": {"method": "transform-blend", "support": {"sphere": {"center": [0, 0, 0], "radius": 2}}, "texture": "c"},
    "animation": {"frames": 4}})",
                               "lone.json");
  SlidingSettings s;
  s.resolution = 24;
  const SlidingMeasure m = measure_sliding(scene, s);
  EXPECT_EQ(m.frames, 3);
  EXPECT_GT(m.samples, 100);
  EXPECT_LT(m.max, 1e-3);
  // The same support held still instead (single) slides by many texels.
  const SlidingMeasure fixed = measure_sliding(with_method(scene, variant(Method::single)), s);
  EXPECT_GT(fixed.mean, 10);
}

// A support that follows a node away from the identity at the start (here the whole model, keyed
// from x = −2): the blend methods carry it with each primitive, whose motion already holds the
// node's, so the comparison must not place it by the node as well (it did: at x = −4, where no
// particle reached it, and the three blend rows were "unavailable"). Rigid motion: nothing slides.
TEST(Sliding, BlendMethodsCompareOnASupportThatFollowsAMovedNode) {
  const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}}},
    "model": {"name": "bottle", "keys": [{"time": 0, "translate": [-2, 0, 0]},
                                         {"time": 1, "translate": [2, 0, 0], "rotate": {"axis": [0, 0, 1], "degrees": 60}}],
              "blend": [{"segment": {"a": [0, 0, -1], "b": [0, 0, 1], "radius": 1.5}},
                        {"point": {"center": [0, 0, 1.6], "radius": 1.2}}]},
    "texturing": {"follow": "bottle", "support": {"cylinder": {"center": [0, 0, 0], "axis": [0, 0, 1], "radius": 0.4, "height": 3}},
                  "texture": "c"},
    "animation": {"frames": 3}})",
                                  "follow.json");
  SlidingSettings s;
  s.resolution = 24;
  s.max_points = 200;
  const std::vector<MethodReport> r = compare_methods(scene, comparison_variants(scene), s);
  int blends = 0;
  for (const MethodReport& m : r) {
    SCOPED_TRACE(m.variant.label);
    ASSERT_TRUE(m.available) << m.error;
    EXPECT_GT(m.sliding.samples, 100);
    if (m.variant.fixed_support && m.variant.method == Method::single) {
      EXPECT_GT(m.sliding.mean, 10);  // held still while the bottle moves 4 units
      continue;
    }
    blends += m.variant.method == Method::color_blend || m.variant.method == Method::transform_blend;
    if (m.variant.method == Method::projection || m.variant.method == Method::solid) continue;  // no follow there
    EXPECT_LT(m.sliding.max, 0.05);  // texels: the carried points' projection onto S(t), 0.008 here
  }
  EXPECT_EQ(blends, 3);
}

// A drop that comes out of a blob is sampled from the first frame where it dominates (it used
// to be left out: only the first frame with any dominated point was sampled, so a method that
// smeared the drop could score best). A blob buried inside the other dominates nowhere: named.
TEST(Sliding, APartIsSampledFromTheFrameItFirstDominates) {
  const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}}},
    "model": {"blend": [{"name": "top", "point": {"center": [0, 0, 0], "radius": 2}},
                        {"name": "drop", "point": {"center": [0, 0, -0.3], "radius": 1},
                         "keys": [{"time": 0}, {"time": 1, "translate": [0, 0, -3.2]}]},
                        {"name": "core", "point": {"center": [0, 0, 0.2], "radius": 0.3}}]},
    "texturing": {"method": "transform-blend", "support": {"sphere": {"center": [0, 0, 0], "radius": 0.5}}, "texture": "c"},
    "mesh": {"bounds": {"min": [-3, -3, -6], "max": [3, 3, 3]}},
    "animation": {"frames": 6}})",
                                  "drop.json");
  SlidingSettings s;
  s.resolution = 32;
  s.max_points = 300;
  const SlidingSamples samples = sliding_samples(scene, s);
  ASSERT_FALSE(samples.points.empty());
  EXPECT_EQ(samples.first_frame, 0);
  EXPECT_TRUE(std::is_sorted(samples.frame.begin(), samples.frame.end()));
  int drop_frame = -1;
  for (std::size_t k = 0; k < samples.points.size(); ++k) {
    if (samples.primitive[k] == 1 && drop_frame < 0) drop_frame = samples.frame[k];
    if (samples.primitive[k] == 1) {
      EXPECT_EQ(samples.frame[k], drop_frame);  // one reference frame a part
    }
  }
  EXPECT_GT(drop_frame, 0);
  EXPECT_LT(drop_frame, 5);
  EXPECT_EQ(samples.unsampled, std::vector<int>{2});
  const SlidingMeasure m = measure_sliding(scene, samples, s);
  ASSERT_EQ(m.reference_frames.size(), 2u);
  EXPECT_EQ(m.reference_frames[1].first, drop_frame);
  EXPECT_EQ(m.reference_frames[0].second + m.reference_frames[1].second, m.points);
  EXPECT_EQ(m.unsampled, std::vector<int>{2});
  // Every point counts once per frame after its own.
  long long pairs = 0;
  for (const auto& [frame, points] : m.reference_frames) pairs += static_cast<long long>(points) * (5 - frame);
  EXPECT_EQ(m.samples + m.skipped, pairs);
}

// Texture keys move the texture itself over the surface, and the sliding measure counts it: a
// lone blob in a concentric sphere (a still mapping) under a texture whose offset runs u from 0
// to 0.25 over the animation slides by 0.25·t·sin(πv)·width texels at a point of latitude v.
TEST(Sliding, TextureKeysSlideByTheirOffset) {
  Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {"cells": [8, 4]},
      "keys": [{"time": 0, "offset": [0, 0]}, {"time": 1, "offset": [0.25, 0]}]}},
    "model": {"point": {"center": [0, 0, 0], "radius": 1}},
    "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 1.5}}, "texture": "c"},
    "animation": {"frames": 5}})",
                            "keyed.json");
  SlidingSettings s;
  s.resolution = 24;
  const SlidingSamples samples = sliding_samples(scene, s);
  ASSERT_GT(samples.points.size(), 100u);
  const SlidingMeasure m = measure_sliding(scene, samples, s);
  ASSERT_EQ(m.frames, 4);
  const Field field(scene.model, scene.iso, 0);
  const TexturingResult uv = compute_texture_coordinates(scene, field, 0, samples.points);
  const double width = Texture(scene.textures.at("c")).width();
  double sum = 0, top = 0;
  for (int f = 1; f <= 4; ++f)
    for (const Vec2& p : uv.layers[0].uvs) {
      const double d = 0.25 * (f / 4.0) * std::sin(std::numbers::pi * p.y()) * width;
      sum += d;
      top = std::max(top, d);
    }
  EXPECT_EQ(m.samples, 4 * static_cast<long long>(samples.points.size()));
  EXPECT_NEAR(m.mean, sum / double(m.samples), 1e-9 * width);
  EXPECT_NEAR(m.max, top, 1e-9 * width);
  // Without the keys the same mapping does not slide.
  scene.textures.at("c").keys.clear();
  EXPECT_LT(measure_sliding(scene, samples, s).max, 1e-6);
}

TEST(Sliding, NeedsAnAnimation) {
  const Scene scene = paper("fig08.json");
  EXPECT_THROW(measure_sliding(scene, SlidingSettings{}), InputError);
}

// Figure 11: two sources split the surface in two; the texture follows, no particle is lost.
TEST(Figure11, SplitsIntoTwoComponentsWithEveryVertexTextured) {
  const Scene scene = paper("fig11.json");
  for (double t : {0.0, 1.0}) {
    SCOPED_TRACE(t);
    PipelineSettings p;
    p.time = t;
    p.resolution = 48;
    const TexturedMesh mesh = build_textured_mesh(scene, p);
    EXPECT_EQ(measure(mesh.mesh).components, t == 0 ? 1 : 2);
    ASSERT_EQ(mesh.mesh.uvs.size(), mesh.mesh.positions.size());
    for (const Vec2& uv : mesh.mesh.uvs) ASSERT_TRUE(uv.allFinite());
    EXPECT_EQ(mesh.texturing.counts.lost, 0);
    // One particle per vertex, plus those fault refinement tested and did not keep.
    EXPECT_EQ(mesh.texturing.counts.particles(),
              static_cast<long long>(mesh.mesh.positions.size()) + mesh.faults.tested - mesh.faults.vertices_added);
  }
}

// Figure 10: blending the elbow's transforms rigidly keeps det(M_c) = 1; linearly it shrinks.
TEST(Figure10, RigidKeepsDeterminantOneLinearDoesNot) {
  const Scene scene = paper("fig10.json");
  const AnimationSettings anim = animation_of(scene);
  double linear_min = 1;
  for (int f = 0; f < anim.frames; f += 4) {
    const int frame = f + 4 >= anim.frames ? anim.frames - 1 : f;
    PipelineSettings p;
    p.time = anim.time_of_frame(frame);
    p.resolution = 28;
    const TexturedMesh rigid = build_textured_mesh(with_method(scene, variant(Method::transform_blend, BlendMode::rigid)), p);
    EXPECT_NEAR(rigid.texturing.blend.det_min, 1, 1e-6) << "frame " << frame;
    EXPECT_NEAR(rigid.texturing.blend.det_max, 1, 1e-6) << "frame " << frame;
    const TexturedMesh linear = build_textured_mesh(with_method(scene, variant(Method::transform_blend)), p);
    linear_min = std::min(linear_min, linear.texturing.blend.det_min);
    if (frame == anim.frames - 1) break;
  }
  EXPECT_LT(linear_min, 0.75);  // a 50/50 blend of 0° and 90° turns has det 1/2
}

// The comparison variants of a file and what with_method changes.
TEST(Methods, VariantsOfAKeyedSingleSupport) {
  const Scene scene = paper("fig04.json");
  const std::vector<MethodVariant> v = comparison_variants(scene);
  ASSERT_GE(v.size(), 6u);
  EXPECT_EQ(v[0].label, "single");
  EXPECT_EQ(v[1].label, "single fixed");
  const Scene held = with_method(scene, v[1]);
  EXPECT_FALSE(held.texturing.support->transform.animated());
  const Scene tb = with_method(scene, variant(Method::transform_blend, BlendMode::rigid));
  EXPECT_EQ(tb.texturing.method, Method::transform_blend);
  EXPECT_EQ(tb.texturing.blend, BlendMode::rigid);
  Scene none = scene;
  none.texturing.support.reset();
  EXPECT_THROW(with_method(none, variant(Method::single)), InputError);
}

// `animate --frames 2:4` writes exactly frames 2 and 3, byte for byte those of a full run.
// render_frames builds the scene's textures once and hands them to every frame: a frame so made
// is the frame that builds its own, byte for byte, and the set holds the scene's one texture.
TEST(Frames, SharedTexturesGiveTheSameFrame) {
  const Scene scene = load_scene(tiny_scene());
  const TextureSet textures = load_textures(scene);
  ASSERT_EQ(textures.size(), 1u);
  EXPECT_EQ(textures.begin()->second.width(), 8 * 64);
  for (double t : {0.0, 0.5}) {
    const Image own = render_frame(scene, t, Renderer::raster, 40, 30);
    const Image shared = render_frame(scene, t, Renderer::raster, 40, 30, {}, nullptr, &textures);
    ASSERT_EQ(own.width, 40);
    EXPECT_EQ(own.rgb, shared.rgb) << "t = " << t;
    EXPECT_GT(std::count_if(own.rgb.begin(), own.rgb.end(), [](unsigned char c) { return c > 200; }), 30);
  }
}

// The PLY header of a file, up to end_header.
std::string ply_header(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::string header, line;
  while (std::getline(in, line) && line != "end_header") header += line + "\n";
  return header;
}

// A mesh sequence holds, per frame, the mesh export_textured_mesh writes for that frame's time:
// the seam-split textured mesh, vertex for vertex; the frames share one texture image.
TEST(Frames, MeshSequenceHoldsEachFramesTexturedMesh) {
  const Scene scene = load_scene(tiny_scene());
  FrameSettings s;
  s.first = 1;
  s.last = 3;
  s.mesh_format = ".ply";
  s.output_dir = scratch() / "plys";
  const FramesResult r = render_frames(scene, s);
  EXPECT_EQ(names(s.output_dir), (std::set<std::string>{"frame_0001.ply", "frame_0002.ply", "frames_texture.png"}));
  ASSERT_EQ(r.files.size(), 2u);
  long long particles = 0;
  for (int k = 0; k < 2; ++k) {
    PipelineSettings ps;
    ps.time = animation_of(scene).time_of_frame(1 + k);
    const TexturedMesh m = build_textured_mesh(scene, ps);
    particles += m.texturing.counts.particles();
    const std::size_t vertices = split_seams(m.mesh, m.periodic, m.poles).positions.size();
    const std::string header = ply_header(r.files[k]);
    EXPECT_NE(header.find("element vertex " + std::to_string(vertices) + "\n"), std::string::npos) << header;
    EXPECT_NE(header.find("property float u\n"), std::string::npos) << header;
  }
  EXPECT_EQ(r.counts.particles(), particles);
  EXPECT_NE(bytes(r.files[0]), bytes(r.files[1]));  // it moves
}

// Color-blend meshes carry a uv set a primitive: .ply holds every layer, .glb their bake.
TEST(Frames, ColorBlendMeshSequencesKeepLayersInPlyAndBakeThemInGlb) {
  Scene scene = load_scene(tiny_scene());
  scene.texturing.method = Method::color_blend;
  FrameSettings s;
  s.last = 1;
  s.mesh_format = ".glb";
  s.output_dir = scratch() / "blend-glb";
  const FramesResult g = render_frames(scene, s);
  ASSERT_EQ(g.files.size(), 1u);
  const std::string glb = bytes(g.files[0]);
  EXPECT_EQ(glb.substr(0, 4), "glTF");
  EXPECT_NE(glb.find("TEXCOORD_0"), std::string::npos);
  EXPECT_NE(glb.find("image/png"), std::string::npos);
  s.mesh_format = ".ply";
  s.output_dir = scratch() / "blend-ply";
  const FramesResult r = render_frames(scene, s);
  ASSERT_EQ(r.files.size(), 1u);
  const std::string header = ply_header(r.files[0]);
  for (const char* p : {"property float u0\n", "property float w0\n", "property float u1\n", "property float w1\n"})
    EXPECT_NE(header.find(p), std::string::npos) << p << header;
}

TEST(AnimateCli, MeshesWriteGlbFramesAndRefuseImageOptions) {
  const fs::path scene = tiny_scene(), dir = scratch() / "glbs";
  ASSERT_EQ(run_cli("animate " + scene.string() + " -o " + dir.string() + " --meshes glb --frames 3: -q"), 0);
  EXPECT_EQ(names(dir), (std::set<std::string>{"frame_0003.glb", "frame_0004.glb"}));
  for (const char* f : {"frame_0003.glb", "frame_0004.glb"}) {
    const std::string b = bytes(dir / f);
    EXPECT_EQ(b.substr(0, 4), "glTF") << f;
    EXPECT_NE(b.find("TEXCOORD_0"), std::string::npos) << f;
  }
  const fs::path none = scratch() / "glbs-refused";
  for (const char* extra : {"--meshes fbx", "--meshes glb --video a.gif", "--meshes glb --renderer ray",
                            "--meshes glb --width 20", "--meshes glb --resolution 0"}) {
    std::string err;
    EXPECT_EQ(run_cli("animate " + scene.string() + " -o " + none.string() + " " + extra + " -q", &err), 2) << extra;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  }
  EXPECT_FALSE(fs::exists(none));
}

// A flipbook .glb: a node a frame under one root, each frame's mesh the one the single-frame
// .glb export writes for that time (the same floats), shown exactly during its own 1/fps by STEP
// scale keys, with the one texture image shared.
TEST(Flipbook, ShowsEachFrameInTurnAtTheAnimationsFps) {
  const Scene scene = load_scene(tiny_scene());  // 5 frames at 10 fps
  const fs::path path = scratch() / "flipbook.glb";
  MeshAnimationSettings s;
  s.first = 1;
  s.last = 4;
  const MeshAnimationFile f = export_mesh_animation(scene, path, s);
  EXPECT_EQ(f.frames, 3);
  EXPECT_EQ(f.images, 1);
  EXPECT_DOUBLE_EQ(f.duration, 0.3);
  const tinygltf::Model m = load_glb(path);
  ASSERT_EQ(m.nodes.size(), 4u);
  EXPECT_EQ(m.scenes.at(0).nodes, std::vector<int>{0});
  EXPECT_EQ(m.nodes[0].children, (std::vector<int>{1, 2, 3}));
  EXPECT_EQ(m.images.size(), 1u);
  EXPECT_EQ(m.materials.size(), 1u);
  ASSERT_EQ(m.animations.size(), 1u);
  // The root turns the camera's up (here the default camera's) to glTF's +Y.
  const std::vector<double>& q = m.nodes[0].rotation;
  ASSERT_EQ(q.size(), 4u);
  const Vec3 up = (Eigen::Quaterniond(q[3], q[0], q[1], q[2]) * Camera{}.up.normalized());
  EXPECT_NEAR((up - Vec3::UnitY()).norm(), 0, 1e-12);
  long long particles = 0, vertices = 0;
  for (int k = 0; k < 3; ++k) {
    const tinygltf::Node& node = m.nodes[1 + k];
    EXPECT_EQ(node.name, "frame_000" + std::to_string(1 + k));
    PipelineSettings ps;
    ps.time = animation_of(scene).time_of_frame(1 + k);
    const TexturedMesh one = build_textured_mesh(scene, ps);
    particles += one.texturing.counts.particles();
    const fs::path single = scratch() / ("single-" + std::to_string(k) + ".glb");
    export_textured_mesh(scene, one, single);
    const tinygltf::Model o = load_glb(single);
    const auto& got = m.meshes.at(node.mesh).primitives.at(0).attributes;
    const auto& want = o.meshes.at(0).primitives.at(0).attributes;
    for (const char* attr : {"POSITION", "NORMAL", "TEXCOORD_0"})
      EXPECT_EQ(floats(m, got.at(attr)), floats(o, want.at(attr))) << attr << " of frame " << 1 + k;
    vertices += static_cast<long long>(m.accessors.at(got.at("POSITION")).count);
    // Frame k (the file's) shows from k/10 s to (k+1)/10 s, and the last frame holds after the end.
    for (int j = 0; j < 3; ++j) EXPECT_EQ(step_scale(m, 1 + k, (j + 0.5) / 10), j == k ? 1 : 0) << k << " at " << j;
    EXPECT_EQ(step_scale(m, 1 + k, 0.35), k == 2 ? 1 : 0);
    // Without playback only the first frame shows.
    EXPECT_EQ(node.scale.empty() ? 1.0 : node.scale.at(0), k == 0 ? 1 : 0);
  }
  EXPECT_EQ(f.counts.particles(), particles);
  EXPECT_EQ(static_cast<long long>(f.vertices), vertices);
  EXPECT_NE(floats(m, m.meshes[0].primitives[0].attributes.at("POSITION")),
            floats(m, m.meshes[2].primitives[0].attributes.at("POSITION")));  // it moves
  // y_up: the root turns nothing, and the data are turned instead.
  s.y_up = true;
  export_mesh_animation(scene, path, s);
  const tinygltf::Model turned = load_glb(path);
  EXPECT_TRUE(turned.nodes.at(0).rotation.empty());
  const Eigen::Matrix3d r = turn_up_to_y(scene).toRotationMatrix();
  const std::vector<float> a = floats(m, m.meshes[1].primitives[0].attributes.at("POSITION")),
                           b = floats(turned, turned.meshes[1].primitives[0].attributes.at("POSITION"));
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t k = 0; k < a.size(); k += 3)
    ASSERT_LT((r * Vec3(a[k], a[k + 1], a[k + 2]) - Vec3(b[k], b[k + 1], b[k + 2])).norm(), 1e-6) << k;
}

// A frame whose surface is empty (here: the blob has left the mesh's bounds) gets no node; the
// clip still lasts frames/fps, and the others show in their own time.
TEST(Flipbook, EmptyFramesGetNoNodeAndTheClipKeepsItsLength) {
  const Scene scene = parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}}},
    "model": {"point": {"center": [0, 0, 0], "radius": 1},
              "keys": [{"time": 0}, {"time": 0.5}, {"time": 1, "translate": [10, 0, 0]}]},
    "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 2}}, "texture": "c"},
    "mesh": {"resolution": 16, "bounds": {"min": [-1.5, -1.5, -1.5], "max": [1.5, 1.5, 1.5]}},
    "animation": {"frames": 6, "fps": 6}})",
                                  scratch() / "vanish.json");
  const fs::path path = scratch() / "vanish.glb";
  const MeshAnimationFile f = export_mesh_animation(scene, path, {});
  EXPECT_EQ(f.frames, 6);
  const tinygltf::Model m = load_glb(path);
  std::vector<std::string> shown;
  for (std::size_t k = 1; k < m.nodes.size(); ++k) shown.push_back(m.nodes[k].name);
  ASSERT_GE(shown.size(), 2u);
  ASSERT_LT(shown.size(), 6u);  // the last frames are empty
  EXPECT_EQ(shown.front(), "frame_0000");
  ASSERT_EQ(m.animations.size(), 1u);
  for (const auto& sampler : m.animations[0].samplers) EXPECT_FLOAT_EQ(floats(m, sampler.input).back(), 1.0f);
  for (std::size_t k = 1; k < m.nodes.size(); ++k) {
    const int frame = std::stoi(m.nodes[k].name.substr(6));
    for (int j = 0; j < 6; ++j) EXPECT_EQ(step_scale(m, int(k), (j + 0.5) / 6), j == frame ? 1 : 0) << frame << " " << j;
  }
}

// A color-blend flipbook bakes an atlas a frame: an image and a material each.
// The flipbook writer takes frames one at a time and may drop each once it is in. A frame's own
// image (an atlas) is then never looked up by its address, which the next frame's may reuse:
// here one owned image changes between two frames, as a freed and reallocated one would, and
// both versions are embedded. A borrowed image (a scene texture) is embedded once for all.
TEST(Flipbook, OwnedImagesAreNotTakenForEachOtherByTheirAddress) {
  TriangleMesh tri;
  tri.positions = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)};
  tri.normals.assign(3, Vec3::UnitZ());
  tri.uvs = {Vec2(0, 0), Vec2(1, 0), Vec2(0, 1)};
  tri.triangles = {Eigen::Vector3i(0, 1, 2)};
  const auto image = std::make_shared<Image>(Image::filled(2, 2, Color(1, 0, 0)));
  const fs::path path = scratch() / "owned.glb";
  {
    GlbFlipbook book(2, 24, Vec3::UnitZ());
    book.add(encode_glb_mesh(tri, {image, Wrap::clamp, true}), "a");
    *image = Image::filled(2, 2, Color(0, 1, 0));  // the same address, another picture
    book.add(encode_glb_mesh(tri, {image, Wrap::clamp, true}), "b");
    EXPECT_EQ(book.images(), 2);
    book.write(path);
  }
  const tinygltf::Model model = load_glb(path);
  ASSERT_EQ(model.images.size(), 2u);
  EXPECT_EQ(model.images[0].image[0], 255);  // red
  EXPECT_EQ(model.images[1].image[0], 0);    // green
  EXPECT_EQ(model.images[1].image[1], 255);
  const Image lasting = Image::filled(2, 2, Color(0, 0, 1));
  GlbFlipbook shared(3, 24, Vec3::UnitZ());
  for (const char* name : {"a", "b", "c"}) shared.add(encode_glb_mesh(tri, {borrowed(lasting), Wrap::repeat, true}), name);
  EXPECT_EQ(shared.images(), 1);
  EXPECT_THROW(shared.add(encode_glb_mesh(tri, {}), "d"), std::invalid_argument);  // more than announced
}

TEST(Flipbook, ColorBlendBakesAnAtlasAFrame) {
  Scene scene = load_scene(tiny_scene());
  scene.texturing.method = Method::color_blend;
  const fs::path path = scratch() / "flipbook-blend.glb";
  MeshAnimationSettings s;
  s.last = 2;
  s.atlas.max_side = 256;
  const MeshAnimationFile f = export_mesh_animation(scene, path, s);
  EXPECT_EQ(f.images, 2);
  const tinygltf::Model m = load_glb(path);
  EXPECT_EQ(m.images.size(), 2u);
  ASSERT_EQ(m.meshes.size(), 2u);
  EXPECT_NE(m.meshes[0].primitives[0].material, m.meshes[1].primitives[0].material);
  for (const auto& image : m.images) EXPECT_LE(std::max(image.width, image.height), 256);
}

TEST(Flipbook, RefusesOtherFormatsAndBadRangesBeforeAnyFrame) {
  const Scene scene = load_scene(tiny_scene());
  EXPECT_THROW(export_mesh_animation(scene, scratch() / "flipbook.ply", {}), InputError);
  MeshAnimationSettings s;
  s.first = 3;
  s.last = 9;
  EXPECT_THROW(export_mesh_animation(scene, scratch() / "refused.glb", s), InputError);
  EXPECT_FALSE(fs::exists(scratch() / "refused.glb"));
}

// Texture keys animate the placement: a keyed texture's frame is the frame of the same scene with
// that time's placement fixed, in the rasterizer, the ray tracer and the exported uvs alike.
TEST(Frames, TextureKeysGiveEachFrameItsPlacement) {
  Scene keyed = load_scene(tiny_scene());
  TextureSpec& spec = keyed.textures.at("c");
  spec.keys = {{0, Vec2(1, 1), Vec2(0, 0), 0}, {1, Vec2(1, 2), Vec2(0.25, 0), 30}};
  const TextureSet textures = load_textures(keyed);
  for (double t : {0.25, 0.75}) {
    Scene fixed = keyed;
    fixed.textures.at("c") = spec.at(t);
    const std::string when = "t = " + std::to_string(t);
    for (const Renderer r : {Renderer::raster, Renderer::ray}) {
      const Image a = render_frame(keyed, t, r, 40, 30, {}, nullptr, &textures), b = render_frame(fixed, t, r, 40, 30);
      EXPECT_EQ(a.rgb, b.rgb) << when;
    }
    PipelineSettings ps;
    ps.time = t;
    const TexturedMesh mesh = build_textured_mesh(keyed, ps);
    // The same file name in two folders: a PLY names its texture image.
    fs::create_directories(scratch() / "keyed");
    fs::create_directories(scratch() / "fixed");
    const fs::path pa = scratch() / "keyed" / "frame.ply", pb = scratch() / "fixed" / "frame.ply";
    export_textured_mesh(keyed, mesh, pa);
    export_textured_mesh(fixed, mesh, pb);
    EXPECT_EQ(bytes(pa), bytes(pb)) << when;
  }
  EXPECT_NE(render_frame(keyed, 0.25, Renderer::raster, 40, 30).rgb, render_frame(keyed, 0.75, Renderer::raster, 40, 30).rgb);
}

// `animate -o FILE.glb` writes the flipbook; image options have no meaning there, and --atlas
// needs a mesh to bake for.
TEST(AnimateCli, GlbOutputIsOneAnimatedMesh) {
  const fs::path scene = tiny_scene(), glb = scratch() / "cli-flipbook.glb";
  ASSERT_EQ(run_cli("animate " + scene.string() + " -o " + glb.string() + " --frames 0:2 -q"), 0);
  const tinygltf::Model m = load_glb(glb);
  EXPECT_EQ(m.nodes.size(), 3u);
  EXPECT_EQ(m.animations.size(), 1u);
  const fs::path refused = scratch() / "cli-refused.glb";
  for (const char* extra : {"--video a.gif", "--renderer ray", "--width 20", "--frames 2:9"}) {
    std::string err;
    EXPECT_EQ(run_cli("animate " + scene.string() + " -o " + refused.string() + " " + extra + " -q", &err), 2) << extra;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  }
  EXPECT_FALSE(fs::exists(refused));
  std::string err;
  EXPECT_EQ(run_cli("animate " + scene.string() + " -o " + (scratch() / "atlas-pngs").string() + " --atlas 256 -q", &err), 2);
  EXPECT_NE(err.find("--atlas"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(scratch() / "atlas-pngs"));
  // --quantize: a quantized flipbook; refused where the output is not glTF.
  const fs::path quantized = scratch() / "cli-quantized.glb";
  ASSERT_EQ(run_cli("animate " + scene.string() + " -o " + quantized.string() + " --frames 0:2 --quantize -q"), 0);
  // (and KHR_texture_transform, which maps this scene's uvs, past [0, 1], back from 16 bits)
  EXPECT_EQ(load_glb(quantized).extensionsRequired,
            (std::vector<std::string>{"KHR_mesh_quantization", "KHR_texture_transform"}));
  for (const char* extra : {"--meshes ply", "--meshes obj", ""}) {
    const fs::path dir = scratch() / "quantized-refused";
    EXPECT_EQ(run_cli("animate " + scene.string() + " -o " + dir.string() + " --quantize " + extra + " -q", &err), 2) << extra;
    EXPECT_NE(err.find("--quantize"), std::string::npos) << err;
    EXPECT_FALSE(fs::exists(dir)) << extra;
  }
  EXPECT_EQ(run_cli("export " + scene.string() + " -o " + (scratch() / "q.obj").string() + " --quantize -q", &err), 2);
  EXPECT_FALSE(fs::exists(scratch() / "q.obj"));
}

// A quantized flipbook: each frame's node moves its grid to the frame's centre and shows it at
// the grid's scale, which its STEP keys take instead of 1 (0 hides it, as before).
TEST(Flipbook, QuantizedFramesShowAtTheirGridsScale) {
  TriangleMesh a;
  a.positions = {Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(0, 1, 0)};
  a.normals.assign(3, Vec3::UnitZ());
  a.triangles = {Eigen::Vector3i(0, 1, 2)};
  TriangleMesh b = a;
  for (Vec3& p : b.positions) p = 3 * p + Vec3(1, 1, 1);
  const fs::path path = scratch() / "quantized-frames.glb";
  GlbFlipbook book(2, 10, Vec3::UnitY(), true);
  book.add(encode_glb_mesh(a, {}), "a");
  book.add(encode_glb_mesh(b, {}), "b");
  book.write(path);
  const tinygltf::Model m = load_glb(path);
  ASSERT_EQ(m.nodes.size(), 3u);
  EXPECT_EQ(m.nodes[1].scale, (std::vector<double>{1, 1, 1}));  // a's half side: x spans 0 … 2
  EXPECT_EQ(m.nodes[1].translation, (std::vector<double>{1, 0.5, 0}));
  EXPECT_EQ(m.nodes[2].scale, (std::vector<double>{0, 0, 0}));  // hidden without playback
  EXPECT_EQ(m.nodes[2].translation, (std::vector<double>{4, 2.5, 1}));
  EXPECT_DOUBLE_EQ(step_scale(m, 1, 0.05), 1);
  EXPECT_DOUBLE_EQ(step_scale(m, 1, 0.15), 0);
  EXPECT_DOUBLE_EQ(step_scale(m, 2, 0.05), 0);
  EXPECT_DOUBLE_EQ(step_scale(m, 2, 0.15), 3);  // b's half side: 3 × a's

  // Textured frames whose uvs leave [0, 1] over different boxes: a material each, with its own
  // KHR_texture_transform, all on one texture (one image, one sampler).
  const Image image = Image::filled(2, 2, Color(0, 0, 1));
  a.uvs = {Vec2(0, 0), Vec2(2, 0), Vec2(0, 1)};
  b.uvs = {Vec2(-1, 0), Vec2(0, 0), Vec2(0, 3)};
  const fs::path textured = scratch() / "quantized-textured-frames.glb";
  GlbFlipbook uv_book(2, 10, Vec3::UnitY(), true);
  uv_book.add(encode_glb_mesh(a, {borrowed(image), Wrap::repeat, true}), "a");
  uv_book.add(encode_glb_mesh(b, {borrowed(image), Wrap::repeat, true}), "b");
  uv_book.write(textured);
  const tinygltf::Model t = load_glb(textured);
  ASSERT_EQ(t.materials.size(), 2u);
  EXPECT_EQ(t.textures.size(), 1u);
  EXPECT_EQ(t.images.size(), 1u);
  EXPECT_EQ(t.samplers.size(), 1u);
  std::vector<std::vector<double>> scales;
  for (const tinygltf::Material& material : t.materials) {
    const tinygltf::TextureInfo& info = material.pbrMetallicRoughness.baseColorTexture;
    EXPECT_EQ(info.index, 0);
    ASSERT_EQ(info.extensions.count("KHR_texture_transform"), 1u);
    const tinygltf::Value& scale = info.extensions.at("KHR_texture_transform").Get("scale");
    scales.push_back({scale.Get(0).GetNumberAsDouble(), scale.Get(1).GetNumberAsDouble()});
  }
  EXPECT_EQ(scales, (std::vector<std::vector<double>>{{2, 1}, {1, 3}}));
}

// A ring on a sphere loses particles in every frame: each way of animating it says why, once.
TEST(AnimateCli, LostParticlesNameTheirLikelyCause) {
  const fs::path scene = scratch() / "ring-anim.json";
  std::ofstream(scene) << R"({"blobtex": 1, "textures": {"c": {"checker": {}}},
    "model": {"ring": {"center": [0, 0, 0], "normal": [0, 0, 1], "major": 1.5, "radius": 0.8}},
    "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 2.5}}, "texture": "c"},
    "mesh": {"resolution": 32}, "image": {"width": 40, "height": 30, "samples": 1},
    "animation": {"frames": 2, "fps": 10}})";
  const std::pair<const char*, const char*> runs[] = {{"ring-frames", ""}, {"ring-book.glb", ""}, {"ring-meshes", " --meshes ply"}};
  for (const auto& [out, extra] : runs) {
    std::string err;
    ASSERT_EQ(run_cli("animate " + scene.string() + " -o " + (scratch() / out).string() + extra + " -q", &err), 0) << out;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
    EXPECT_NE(err.find("particles did not reach the support"), std::string::npos) << err;
    EXPECT_NE(err.find("the surface has 1 handle (genus 1), which a sphere support cannot map without faults"),
              std::string::npos)
        << out << ": " << err;
  }
}

TEST(AnimateCli, SliceMatchesTheFullRun) {
  const fs::path scene = tiny_scene(), full = scratch() / "full", part = scratch() / "part";
  ASSERT_EQ(run_cli("animate " + scene.string() + " -o " + full.string() + " -q"), 0);
  ASSERT_EQ(run_cli("animate " + scene.string() + " -o " + part.string() + " --frames 2:4 -q"), 0);
  EXPECT_EQ(names(full), (std::set<std::string>{"frame_0000.png", "frame_0001.png", "frame_0002.png",
                                                "frame_0003.png", "frame_0004.png"}));
  EXPECT_EQ(names(part), (std::set<std::string>{"frame_0002.png", "frame_0003.png"}));
  for (const char* f : {"frame_0002.png", "frame_0003.png"}) EXPECT_EQ(bytes(full / f), bytes(part / f)) << f;
  EXPECT_NE(bytes(full / "frame_0000.png"), bytes(full / "frame_0004.png"));  // it moves
  const Image im = read_image(full / "frame_0000.png");
  EXPECT_EQ(im.width, 40);
  EXPECT_EQ(im.height, 30);
}

TEST(AnimateCli, BadRangesAreUsageErrors) {
  const fs::path scene = tiny_scene(), dir = scratch() / "bad";
  for (const char* range : {"4:2", "0:6", "-1:2", "3:3", "a:b", "1:2:3"}) {
    std::string err;
    EXPECT_EQ(run_cli("animate " + scene.string() + " -o " + dir.string() + " --frames " + range + " -q", &err), 2)
        << range;
    EXPECT_NE(err.find("blobtex: "), std::string::npos) << err;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  }
  EXPECT_FALSE(fs::exists(dir));
}

TEST(AnimateCli, VideoWithoutFfmpegSaysSoAndRendersNothing) {
  const fs::path scene = tiny_scene(), dir = scratch() / "noffmpeg";
  std::string err;
  EXPECT_EQ(run_cli("animate " + scene.string() + " -o " + dir.string() + " --video " + (scratch() / "a.gif").string(),
                    &err, "PATH=/nonexistent"),
            1);
  EXPECT_NE(err.find("ffmpeg not found"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(dir));
  EXPECT_EQ(run_cli("animate " + scene.string() + " -o " + dir.string() + " --video out.avi -q", &err), 2);
}

TEST(Video, AssemblesGifAndMp4) {
  if (!find_ffmpeg()) GTEST_SKIP() << "ffmpeg not installed";
  const fs::path dir = scratch() / "video";
  fs::create_directories(dir);
  for (int i = 3; i < 7; ++i) write_png(Image::filled(33, 21, Color(0.1f * i, 0.5f, 1 - 0.1f * i)), frame_path(dir, i));
  assemble_video(dir, 3, 4, 8, scratch() / "clip.gif");
  EXPECT_EQ(bytes(scratch() / "clip.gif").substr(0, 6), "GIF89a");
  assemble_video(dir, 3, 4, 8, scratch() / "clip.mp4");  // odd sides are padded for yuv420p
  EXPECT_EQ(bytes(scratch() / "clip.mp4").substr(4, 4), "ftyp");
  EXPECT_THROW(assemble_video(dir, 3, 5, 8, scratch() / "more.gif"), InputError);  // frame 7 missing
  EXPECT_FALSE(fs::exists(scratch() / "more.gif"));
  EXPECT_THROW(assemble_video(dir, 3, 4, 8, scratch() / "clip.webm"), InputError);
}

TEST(Montage, LaysOutTilesWithGapsAndCaptions) {
  const Image a = Image::filled(10, 8, Color(1, 0, 0)), b = Image::filled(6, 4, Color(0, 0, 1));
  const std::vector<Image> tiles = {a, b, b};
  MontageSettings s;
  s.columns = 2;
  s.gap = 2;
  const Image m = montage(tiles, {}, s);
  EXPECT_EQ(m.width, 2 + 10 + 2 + 6 + 2);
  EXPECT_EQ(m.height, 2 + 8 + 2 + 4 + 2);
  EXPECT_EQ(m.at(2, 2), Color(1, 0, 0));
  EXPECT_EQ(m.at(14, 4), Color(0, 0, 1));  // b centred in its 6×8 cell: rows 4..7
  EXPECT_EQ(m.at(0, 0), Color(1, 1, 1));
  const Image c = montage(tiles, std::vector<std::string>{"ab", "", "9"}, s);
  EXPECT_EQ(c.height, m.height + 2 * (7 + 2 * 2 + 1));
  EXPECT_EQ(text_width("ab"), 11);
  Image t = Image::filled(20, 10, Color(1, 1, 1));
  EXPECT_EQ(draw_text(t, 1, 1, "I", Color(0, 0, 0)), 5);
  EXPECT_EQ(t.at(3, 1), Color(0, 0, 0));  // the I's top bar
  EXPECT_EQ(t.at(1, 4), Color(1, 1, 1));
  const Image half = resize_image(Image::filled(8, 6, Color(0, 1, 0)), 4, 3);
  EXPECT_EQ(half.width, 4);
  EXPECT_EQ(half.at(3, 2), Color(0, 1, 0));
}

// The command line: exit codes, one-line errors, no partial outputs, and the demo render.
#include "blobtex/animation.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/texture.hpp"
#include "common/malloc_tuning.hpp"
#include "scratch_dir.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <nlohmann/json.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <sys/stat.h>
#include <sys/wait.h>

namespace fs = std::filesystem;

namespace {

struct CliRun {
  int code = -1;
  std::string err;
};

const fs::path& scratch() { return blobtex::test::scratch_dir("blobtex-cli-"); }

// `shell_prefix` runs first in the same shell (e.g. a ulimit).
CliRun run(const std::string& args, const std::string& shell_prefix = "") {
  const fs::path err = scratch() / "stderr.txt";
  const std::string cmd = shell_prefix + std::string(BLOBTEX_CLI) + " " + args + " 2>" + err.string() + " >/dev/null";
  const int status = std::system(cmd.c_str());
  CliRun r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(err);
  std::stringstream ss;
  ss << in.rdbuf();
  r.err = ss.str();
  return r;
}

fs::path write_scene(const std::string& name, const std::string& text) {
  const fs::path p = scratch() / name;
  std::ofstream(p) << text;
  return p;
}

const char* kValidModel = R"("model": {"point": {"center": [0, 0, 0], "radius": 1}})";

std::string scene_with(const std::string& body) { return "{\"blobtex\": 1, " + body + "}"; }

}  // namespace

TEST(Cli, MalformedScenesExitTwoWithOneLineNamingThePointerAndWriteNothing) {
  struct Case { std::string name, text, pointer; };
  const std::vector<Case> cases = {
      {"syntax", "{\"blobtex\": 1, \"model\": {", "syntax"},
      {"wrong-type", scene_with(R"("model": {"point": {"center": [0, 0, 0], "radius": "big"}})"), "/model/point/radius"},
      {"unknown-key", scene_with(std::string(kValidModel) + R"(, "colour": 1)"), "/colour"},
      {"negative-radius", scene_with(R"("model": {"point": {"center": [0, 0, 0], "radius": -1}})"), "/model/point/radius"},
      {"infinite", scene_with(R"("model": {"point": {"center": [0, 1e999, 0], "radius": 1}})"), "/model/point/center"},
      {"missing-image", scene_with(std::string(kValidModel) + R"(, "textures": {"t": {"image": "nope.png"}})"), "/textures/t"},
      {"empty-model", scene_with(R"("model": {"blend": []})"), "/model/blend"},
      {"zero-axis", scene_with(std::string(kValidModel) +
                               R"(, "textures": {"c": {"checker": {"cells": 4}}}, "texturing": {"support": {"cylinder": {"center": [0,0,0], "axis": [0,0,0], "radius": 2, "height": 2}}, "texture": "c"})"),
       "/texturing/support/cylinder/axis"},
      {"zero-normal", scene_with(R"("model": {"ring": {"center": [0,0,0], "normal": [0,0,0], "major": 1, "radius": 0.3}})"), "/model/ring/normal"},
      {"singular", scene_with(R"("model": {"point": {"center": [0,0,0], "radius": 1}, "transform": {"scale": [1, 0, 1]}})"), "/model/transform"},
      {"key-order", scene_with(R"("model": {"point": {"center": [0,0,0], "radius": 1}, "keys": [{"time": 1}, {"time": 0.5}]})"), "/model/keys/1"},
      {"bad-version", R"({"blobtex": 7, "model": {"point": {"center": [0,0,0], "radius": 1}}})", "/blobtex"},
      {"no-version", R"({"model": {"point": {"center": [0,0,0], "radius": 1}}})", "/blobtex"},
      {"undefined-texture", scene_with(R"("model": {"point": {"center": [0,0,0], "radius": 1}, "texture": "ghost"})"), "/model/texture"},
      {"huge-resolution", scene_with(std::string(kValidModel) + R"(, "mesh": {"resolution": 100000})"), "/mesh/resolution"},
      {"huge-image", scene_with(std::string(kValidModel) + R"(, "image": {"width": 100000, "height": 100000})"), "/image/width"},
      {"bad-enum", scene_with(std::string(kValidModel) + R"(, "texturing": {"motion": "teleport"})"), "/texturing/motion"},
      {"zero-iso", scene_with(std::string(kValidModel) + R"(, "iso": 0)"), "/iso"},
      {"mismatched-supports",
       scene_with(R"("textures": {"c": {"checker": {"cells": 4}}},
         "model": {"blend": [{"point": {"center": [0,0,0], "radius": 1}, "support": {"sphere": {"center": [0,0,0], "radius": 3}}},
                             {"point": {"center": [1,0,0], "radius": 1}}]},
         "texturing": {"method": "transform-blend", "support": {"sphere": {"center": [0,0,0], "radius": 2}}, "texture": "c"})"),
       "/model/blend/0"},
  };
  for (const Case& c : cases) {
    const fs::path scene = write_scene(c.name + ".json", c.text);
    for (const std::string& verb : {std::string("export"), std::string("render")}) {
      const fs::path out = scratch() / (c.name + (verb == "export" ? ".obj" : ".png"));
      const CliRun r = run(verb + " " + scene.string() + " -o " + out.string());
      EXPECT_EQ(r.code, 2) << c.name << ": " << r.err;
      EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << c.name << ": " << r.err;
      EXPECT_EQ(r.err.rfind("blobtex: ", 0), 0u) << c.name << ": " << r.err;
      EXPECT_NE(r.err.find(c.pointer), std::string::npos) << c.name << " wants " << c.pointer << ": " << r.err;
      EXPECT_FALSE(fs::exists(out)) << c.name;
    }
  }
}

TEST(Cli, BadUsageExitsTwo) {
  EXPECT_EQ(run("").code, 2);
  EXPECT_EQ(run("frobnicate x.json").code, 2);
  EXPECT_EQ(run("export").code, 2);
  const CliRun missing = run("export /nonexistent/scene.json -o " + (scratch() / "m.obj").string());
  EXPECT_EQ(missing.code, 2);
  EXPECT_NE(missing.err.find("/nonexistent/scene.json"), std::string::npos);
  const fs::path demo = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/demo.json";
  EXPECT_EQ(run("export " + demo.string() + " -o " + (scratch() / "x.stl").string()).code, 2);
  EXPECT_EQ(run("render " + demo.string() + " --width 0").code, 2);
  EXPECT_EQ(run("render " + demo.string() + " --refine 9").code, 2);
  EXPECT_EQ(run("export " + demo.string() + " --refine -1 -o " + (scratch() / "r.ply").string()).code, 2);
  // A time that is not a finite number would give an empty surface and a run that seems fine.
  for (const char* t : {"nan", "inf", "1e999", "''"}) {
    const CliRun r = run("stats " + demo.string() + " --resolution 8 --time " + t);
    EXPECT_EQ(r.code, 2) << t;
    EXPECT_NE(r.err.find("--time: must be a finite number"), std::string::npos) << r.err;
  }
}

// A scene with an animation and no camera: a still at time T is framed over the whole animation,
// as `animate` frames it, so render --time T gives the very picture of that frame; without the
// animation section a still is framed on its own surface, which here (two blobs that move apart)
// is smaller in the picture at t = 0.
TEST(Cli, AStillOfAnAnimatedSceneIsFramedAsItsFrame) {
  const std::string model = R"("blobtex": 1, "textures": {"g": {"checker": {}}},
    "model": {"blend": [
      {"point": {"center": [0, 0, 0], "radius": 1.2}, "keys": [{"time": 0, "translate": [-0.2, 0, 0]}, {"time": 1, "translate": [-1.6, 0, 0]}]},
      {"point": {"center": [0, 0, 0], "radius": 1.2}, "keys": [{"time": 0, "translate": [0.2, 0, 0]}, {"time": 1, "translate": [1.6, 0, 0]}]}]},
    "texturing": {"method": "transform-blend", "texture": "g", "support": {"sphere": {"center": [0, 0, 0], "radius": 0.5}}},
    "mesh": {"resolution": 32}, "image": {"width": 64, "height": 48, "samples": 1})";
  const fs::path animated = write_scene("still-animated.json", "{" + model + R"(, "animation": {"frames": 3}})");
  const fs::path still = write_scene("still-only.json", "{" + model + "}");
  const fs::path dir = scratch() / "still-frames";
  fs::remove_all(dir);
  ASSERT_EQ(run("animate " + animated.string() + " -o " + dir.string() + " --frames 1:2 --quiet").code, 0);
  ASSERT_EQ(run("render " + animated.string() + " -o " + (scratch() / "still-1.png").string() + " --time " +
                "0.5 --quiet").code, 0);
  const auto bytes = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
  };
  EXPECT_TRUE(bytes(scratch() / "still-1.png") == bytes(dir / "frame_0001.png"));
  // Covered pixels (not the background) at t = 0: fewer when framed over the animation.
  const auto covered = [](const fs::path& p) {
    const blobtex::Image im = blobtex::read_image(p);
    long long n = 0;
    for (std::size_t i = 0; i < im.rgb.size(); i += 3) n += im.rgb[i] != im.rgb[0] || im.rgb[i + 1] != im.rgb[1];
    return n;
  };
  ASSERT_EQ(run("render " + animated.string() + " -o " + (scratch() / "still-a0.png").string() + " --quiet").code, 0);
  ASSERT_EQ(run("render " + still.string() + " -o " + (scratch() / "still-s0.png").string() + " --quiet").code, 0);
  EXPECT_LT(covered(scratch() / "still-a0.png"), 0.8 * covered(scratch() / "still-s0.png"));
}

// An output with nowhere to go is bad usage (exit 2), found before the work, with what is wrong.
TEST(Cli, OutputWithNowhereToGoIsBadUsageFoundBeforeTheWork) {
  const fs::path scene = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/primitives/point.json";
  const CliRun r = run("export " + scene.string() + " -o /nonexistent-dir/out.ply --resolution 16");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_EQ(r.err.rfind("blobtex: ", 0), 0u);
  EXPECT_NE(r.err.find("the folder /nonexistent-dir does not exist"), std::string::npos) << r.err;
  fs::create_directories(scratch() / "folder.obj");
  for (const std::string& command : {"render " + scene.string() + " -o " + scratch().string(),
                                     "trace " + scene.string() + " -o " + (scratch() / "folder.obj").string(),
                                     "animate " + scene.string() + " -o " + (scratch() / "f").string() + " --video " +
                                         scratch().string() + "/none/v.gif"}) {
    const CliRun f = run(command);
    EXPECT_EQ(f.code, 2) << command << ": " << f.err;
    EXPECT_NE(f.err.find("cannot write"), std::string::npos) << f.err;
    EXPECT_EQ(std::count(f.err.begin(), f.err.end(), '\n'), 1) << f.err;
  }
  EXPECT_FALSE(fs::exists(scratch() / "f"));
}

// A write that fails while running (here: a file-size limit, as a full disk would) exits 1 and
// leaves the files that were there as they were: the mesh and the image beside it land together
// or not at all, so an old mesh is never left beside a new image. No temporary stays behind.
TEST(Cli, FailedWriteExitsOneAndLeavesEveryFileAsItWas) {
  const fs::path scene = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/primitives/point.json";
  const fs::path dir = scratch() / "limited";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const auto read = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
  };
  for (const std::string ext : {".ply", ".obj"}) {
    const fs::path mesh = dir / ("out" + ext), png = dir / "out_texture.png", mtl = dir / "out.mtl";
    for (const fs::path& p : {mesh, png, mtl}) std::ofstream(p) << "the user's good file";
    // 4 KiB (dash counts 512-byte blocks, bash 1 KiB ones): the image (< 1 KiB) fits, the mesh does not.
    const CliRun r = run("export " + scene.string() + " -o " + mesh.string() + " --resolution 24",
                         "trap '' XFSZ; ulimit -f 8; ");
    EXPECT_EQ(r.code, 1) << ext << ": " << r.err;
    EXPECT_NE(r.err.find(mesh.string() + ": write failed"), std::string::npos) << r.err;
    for (const fs::path& p : {mesh, png, mtl}) EXPECT_TRUE(read(p) == "the user's good file") << p;
    std::size_t files = 0;
    for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++files;
    EXPECT_EQ(files, 3u) << ext;  // no temporaries
    for (const fs::path& p : {mesh, png, mtl}) fs::remove(p);
  }
  // Without the limit the same command writes all of them.
  ASSERT_EQ(run("export " + scene.string() + " -o " + (dir / "out.obj").string() + " --resolution 24").code, 0);
  EXPECT_EQ(read(dir / "out_texture.png").substr(1, 3), "PNG");
  EXPECT_NE(read(dir / "out.mtl").find("map_Kd out_texture.png"), std::string::npos);
}

// Memory that runs out while meshing (here a 1 GB address-space limit against the arenas that a
// grid of 2048 cells reserves) is a failure while running: exit 1 and one line, where a thread's
// arena whose reservation threw was handed back unset and crashed (found by fuzzing).
TEST(Cli, RunningOutOfMemoryWhileMeshingExitsOne) {
#ifdef __SANITIZE_ADDRESS__
  GTEST_SKIP() << "AddressSanitizer reserves terabytes of shadow memory, which no address-space limit allows";
#endif
  const fs::path scene = write_scene("oom.json", scene_with(R"("model": {"ring": {"center": [0, 0, 0],
      "normal": [0, 0, 1], "major": 1.5, "radius": 0.8}}, "mesh": {"resolution": 2048})"));
  const fs::path out = scratch() / "oom.obj";
  const CliRun r = run("export " + scene.string() + " -o " + out.string(), "ulimit -v 1000000; ");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_EQ(r.err, "blobtex: out of memory; a lower --resolution (mesh.resolution), a smaller image or --atlas needs less\n");
  EXPECT_FALSE(fs::exists(out));
}

// An output that exists and is not a regular file (a FIFO here; /dev/null for root) would be
// replaced by the renamed temporary file: refused, before the work, and left as it was. A render
// is a PNG: -o picture.jpg is refused rather than written as PNG bytes under that name.
TEST(Cli, OutputsThatAreNotRegularFilesOrNotPngAreRefused) {
  const fs::path scene = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/primitives/point.json";
  const fs::path fifo = scratch() / "pipe.png";
  fs::remove(fifo);
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  for (const std::string& command : {"render " + scene.string() + " -o " + fifo.string() + " --width 16 --height 12",
                                     "export " + scene.string() + " -o " + (scratch() / "pipe.png").string() +
                                         ".obj --resolution 8"}) {
    if (command.find(".obj") != std::string::npos) {
      fs::remove(scratch() / "pipe.png.obj");
      ASSERT_EQ(::mkfifo((scratch() / "pipe.png.obj").c_str(), 0600), 0);
    }
    const CliRun r = run(command);
    EXPECT_EQ(r.code, 2) << command << ": " << r.err;
    EXPECT_NE(r.err.find("not a regular file"), std::string::npos) << r.err;
  }
  EXPECT_TRUE(fs::is_fifo(fifo));
  EXPECT_TRUE(fs::is_fifo(scratch() / "pipe.png.obj"));
  const CliRun jpg = run("render " + scene.string() + " -o " + (scratch() / "picture.jpg").string() + " --width 16 --height 12");
  EXPECT_EQ(jpg.code, 2) << jpg.err;
  EXPECT_NE(jpg.err.find("name the output .png"), std::string::npos) << jpg.err;
  EXPECT_FALSE(fs::exists(scratch() / "picture.jpg"));
  fs::remove(fifo);
  fs::remove(scratch() / "pipe.png.obj");
}

TEST(Cli, DemoRendersBothCheckerColorsOverAPlausibleAreaAndRepeatsExactly) {
  const fs::path demo = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/demo.json";
  const fs::path a = scratch() / "demo-a.png", b = scratch() / "demo-b.png";
  ASSERT_EQ(run("render " + demo.string() + " -o " + a.string() + " --width 320 --height 240").code, 0);
  ASSERT_EQ(run("render " + demo.string() + " -o " + b.string() + " --width 320 --height 240").code, 0);
  std::ifstream fa(a, std::ios::binary), fb(b, std::ios::binary);
  const std::string bytes_a((std::istreambuf_iterator<char>(fa)), {}), bytes_b((std::istreambuf_iterator<char>(fb)), {});
  EXPECT_EQ(bytes_a, bytes_b);
  const blobtex::Image img = blobtex::read_image(a);
  const blobtex::Color bg(0x1e / 255.0f, 0x1e / 255.0f, 0x1e / 255.0f);
  long object = 0, reddish = 0, whitish = 0;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      const blobtex::Color c = img.at(x, y);
      if ((c - bg).norm() < 0.02f) continue;
      ++object;
      if (c.x() > 1.6f * c.y() && c.x() > 0.25f) ++reddish;              // #c03028 under light
      else if (std::abs(c.x() - c.y()) < 0.08f && std::abs(c.y() - c.z()) < 0.08f && c.x() > 0.35f) ++whitish;  // #f0f0f0
    }
  const double coverage = double(object) / (img.width * img.height);
  EXPECT_GT(coverage, 0.15);
  EXPECT_LT(coverage, 0.8);
  EXPECT_GT(reddish, object / 5);
  EXPECT_GT(whitish, object / 5);
}

// The texture image of an OBJ or PLY is <stem>_texture.png: it had been <stem>.png, and so an
// export beside a render of the same name (out/demo.png, out/demo.obj), or mesh frames beside
// rendered frames, overwrote the pictures.
TEST(Cli, MeshExportsLeaveRendersOfTheSameNameAlone) {
  const fs::path demo = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/demo.json";
  const fs::path dir = scratch() / "beside";
  fs::create_directories(dir);
  const auto contents = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
  };
  ASSERT_EQ(run("render " + demo.string() + " -o " + (dir / "demo.png").string() + " --width 40 --height 30 -q").code, 0);
  const std::string picture = contents(dir / "demo.png");
  for (const char* ext : {".obj", ".ply"}) {
    ASSERT_EQ(run("export " + demo.string() + " -o " + (dir / "demo").string() + ext + " --resolution 16 -q").code, 0);
    EXPECT_EQ(contents(dir / "demo.png"), picture) << ext;
    EXPECT_EQ(blobtex::read_image(dir / "demo_texture.png").width, 1024) << ext;  // the checker's image
  }
  ASSERT_EQ(run("animate " + demo.string() + " -o " + dir.string() + " --frames 0:2 --width 40 --height 30 -q").code, 0);
  const std::string frame = contents(dir / "frame_0001.png");
  ASSERT_EQ(run("animate " + demo.string() + " -o " + dir.string() + " --frames 0:2 --resolution 16 --meshes obj -q").code, 0);
  EXPECT_EQ(contents(dir / "frame_0001.png"), frame);
  // The frames share one texture image, written once.
  EXPECT_FALSE(fs::exists(dir / "frame_0001_texture.png"));
  EXPECT_EQ(blobtex::read_image(dir / "frames_texture.png").width, 1024);
  for (const char* mtl : {"frame_0000.mtl", "frame_0001.mtl"})
    EXPECT_NE(contents(dir / mtl).find("map_Kd frames_texture.png\n"), std::string::npos) << mtl;
  // A color-blend frame's atlas is its own.
  const fs::path fig07 = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/paper/fig07.json", atlases = scratch() / "atlases";
  ASSERT_EQ(run("animate " + fig07.string() + " -o " + atlases.string() + " --frames 0:2 --resolution 16 --meshes obj -q").code, 0);
  EXPECT_FALSE(fs::exists(atlases / "frames_texture.png"));
  EXPECT_NE(contents(atlases / "frame_0000_texture.png"), contents(atlases / "frame_0001_texture.png"));
}

TEST(Cli, ExportWritesObjWithMaterialAndTexture) {
  const fs::path demo = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/demo.json";
  const fs::path obj = scratch() / "demo.obj";
  ASSERT_EQ(run("export " + demo.string() + " -o " + obj.string() + " --resolution 32").code, 0);
  EXPECT_TRUE(fs::exists(scratch() / "demo.mtl"));
  EXPECT_TRUE(fs::exists(scratch() / "demo_texture.png"));
  std::ifstream in(obj);
  std::string line;
  long v = 0, vt = 0, f = 0;
  bool mtllib = false;
  while (std::getline(in, line)) {
    if (line.rfind("v ", 0) == 0) ++v;
    else if (line.rfind("vt ", 0) == 0) ++vt;
    else if (line.rfind("f ", 0) == 0) ++f;
    else if (line.rfind("mtllib demo.mtl", 0) == 0) mtllib = true;
  }
  EXPECT_TRUE(mtllib);
  EXPECT_GT(f, 100);
  EXPECT_EQ(v, vt);  // one uv per (seam-split) vertex
}

// --y-up turns the demo (camera up +Z) so that +Z becomes +Y: (x, y, z) -> (x, z, -y).
TEST(Cli, ExportYUpTurnsTheCamerasUpToPlusY) {
  const fs::path demo = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/demo.json";
  const fs::path plain = scratch() / "plain.obj", up = scratch() / "up.obj";
  ASSERT_EQ(run("export " + demo.string() + " -o " + plain.string() + " --resolution 16").code, 0);
  ASSERT_EQ(run("export " + demo.string() + " -o " + up.string() + " --resolution 16 --y-up").code, 0);
  const auto vertices = [](const fs::path& p) {
    std::ifstream in(p);
    std::vector<blobtex::Vec3> out;
    std::string line;
    while (std::getline(in, line))
      if (line.rfind("v ", 0) == 0) {
        std::istringstream s(line.substr(2));
        blobtex::Vec3 v;
        s >> v.x() >> v.y() >> v.z();
        out.push_back(v);
      }
    return out;
  };
  const std::vector<blobtex::Vec3> a = vertices(plain), b = vertices(up);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_GT(a.size(), 100u);
  for (std::size_t k = 0; k < a.size(); ++k)
    ASSERT_LT((blobtex::Vec3(a[k].x(), a[k].z(), -a[k].y()) - b[k]).norm(), 1e-6) << k;
  // trace turns its paths the same way.
  const fs::path paths = scratch() / "paths.obj", paths_up = scratch() / "paths-up.obj";
  ASSERT_EQ(run("trace " + demo.string() + " -o " + paths.string() + " --resolution 12 --every 7").code, 0);
  ASSERT_EQ(run("trace " + demo.string() + " -o " + paths_up.string() + " --resolution 12 --every 7 --y-up").code, 0);
  const std::vector<blobtex::Vec3> c = vertices(paths), d = vertices(paths_up);
  ASSERT_EQ(c.size(), d.size());
  ASSERT_GT(c.size(), 10u);
  for (std::size_t k = 0; k < c.size(); ++k)
    ASSERT_LT((blobtex::Vec3(c[k].x(), c[k].z(), -c[k].y()) - d[k]).norm(), 1e-6) << k;
  const CliRun bad = run("trace " + demo.string() + " -o " + (scratch() / "paths.txt").string());
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("unknown trajectory format"), std::string::npos) << bad.err;
  // animate turns meshes only.
  const CliRun r = run("animate " + demo.string() + " -o " + (scratch() / "yup-frames").string() + " --y-up");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--y-up"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(scratch() / "yup-frames"));
}

// A color-blend scene (Figure 5) to .glb: its layers baked into an atlas, and the line says what
// the file holds (the charts' vertices, shared inside each chart, and the atlas's size).
// Lost particles are reported by render and export alike, with the likely cause when the scene
// shows one: ring.json is genus 1 on a sphere; on a torus (ring_torus.json) nothing is lost.
TEST(Cli, LostParticlesAreReportedWithTheirLikelyCause) {
  const fs::path scenes = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/primitives";
  for (const char* command : {"render", "export"}) {
    const std::string out = (scratch() / (std::string("ring.") + (command[0] == 'r' ? "png" : "glb"))).string();
    const CliRun sphere = run(std::string(command) + " " + (scenes / "ring.json").string() + " -o " + out + " -q");
    ASSERT_EQ(sphere.code, 0) << sphere.err;
    EXPECT_EQ(std::count(sphere.err.begin(), sphere.err.end(), '\n'), 1) << sphere.err;
    EXPECT_NE(sphere.err.find("warning: " + (scenes / "ring.json").string() + ": 116 of 16480 particles did not reach the support"), std::string::npos) << sphere.err;
    EXPECT_NE(sphere.err.find("the surface has 1 handle (genus 1), which a sphere support cannot map without faults; "
                              "a torus support can"),
              std::string::npos)
        << sphere.err;
    const CliRun torus = run(std::string(command) + " " + (scenes / "ring_torus.json").string() + " -o " + out + " -q");
    ASSERT_EQ(torus.code, 0) << torus.err;
    EXPECT_EQ(torus.err, "") << command;
  }
  // The ray tracer has no mesh of its own: the hint meshes the surface for it. (ring.json's
  // pixels miss the inner equator's stalling points; a cylinder about the ring's axis loses some.)
  const fs::path cyl = scratch() / "ring-cylinder.json";
  std::ofstream(cyl) << R"({"blobtex": 1, "textures": {"grid": {"uvgrid": {}}},
      "model": {"ring": {"center": [0, 0, 0], "normal": [0, 0, 1], "major": 1.5, "radius": 0.8}},
      "texturing": {"support": {"cylinder": {"center": [0, 0, 0], "axis": [0, 0, 1], "radius": 2.5, "height": 3}},
                    "texture": "grid"},
      "mesh": {"resolution": 48},
      "camera": {"eye": [0, -5.5, 4], "target": [0, 0, 0], "up": [0, 0, 1], "fov": 40}})";
  const CliRun ray = run("render " + cyl.string() + " --renderer ray --width 120 --height 90 -o " +
                         (scratch() / "ring-cylinder.png").string() + " -q");
  ASSERT_EQ(ray.code, 0) << ray.err;
  EXPECT_NE(ray.err.find("particles did not reach the support (given its closest point); the surface has 1 handle "
                         "(genus 1), which a cylinder support cannot map without faults; a torus support can"),
            std::string::npos)
      << ray.err;
  // stats carries the same hint, in its particles section.
  for (const char* name : {"ring.json", "ring_torus.json"}) {
    const fs::path json_out = scratch() / "ring-stats.json";
    const std::string cmd = std::string(BLOBTEX_CLI) + " stats " + (scenes / name).string() + " --json > " +
                            json_out.string() + " 2>/dev/null";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << name;
    std::ifstream in(json_out);
    const nlohmann::json j = nlohmann::json::parse(in);
    const bool sphere = std::string(name) == "ring.json";
    EXPECT_EQ(j["particles"]["lost"].get<long long>(), sphere ? 116 : 0) << name;
    EXPECT_EQ(j["particles"].contains("lost_hint"), sphere) << name;
    if (sphere) {
      EXPECT_NE(j["particles"]["lost_hint"].get<std::string>().find("genus 1"), std::string::npos);
    }
  }
}

// An iso above the field's peak meshes nothing: a blank picture and a 0-triangle file, which may
// be meant (one empty frame of an animation), so exit 0, but said, with the scene and the iso.
TEST(Cli, AnEmptySurfaceIsWarnedAboutNamingTheIso) {
  const fs::path scene = write_scene("empty.json", scene_with(R"("iso": 5, "textures": {"c": {"checker": {}}},
      "model": {"point": {"center": [0, 0, 0], "radius": 1}},
      "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 0.2}}, "texture": "c"},
      "mesh": {"resolution": 16}, "animation": {"frames": 2})"));
  const std::string warning = "blobtex: warning: " + scene.string() +
                              ": the surface is empty at t = 0: the field does not reach iso 5 at any point of the "
                              "mesh grid (/iso)\n";
  const std::string out = scratch().string() + "/empty";
  for (const std::string& command :
       {"render " + scene.string() + " -o " + out + ".png --width 32 --height 24",
        "render " + scene.string() + " -o " + out + ".png --renderer ray --width 32 --height 24",
        "export " + scene.string() + " -o " + out + ".glb", "animate " + scene.string() + " -o " + out + "-anim.glb",
        "animate " + scene.string() + " -o " + out + "-frames --width 32 --height 24",
        "animate " + scene.string() + " -o " + out + "-meshes --meshes ply"}) {
    const CliRun r = run(command + " -q");
    EXPECT_EQ(r.code, 0) << command << ": " << r.err;
    EXPECT_EQ(r.err, warning) << command;
  }
  // Bounds that miss the surface: they are named too.
  const fs::path bounded = write_scene("empty-bounded.json", scene_with(std::string(kValidModel) +
      R"(, "mesh": {"resolution": 16, "bounds": {"min": [2, 2, 2], "max": [3, 3, 3]}})"));
  const CliRun r = run("export " + bounded.string() + " -o " + out + ".ply -q");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.err, "blobtex: warning: " + bounded.string() + ": the surface is empty at t = 0: the field does not "
                   "reach iso 0.5 inside the mesh bounds (/iso, /mesh/bounds)\n");
}

// mesh.bounds that cut the surface leave the mesh open there: the meshes' commands say so (the
// ray tracer shows the surface whole); bounds that hold it whole say nothing.
TEST(Cli, BoundsThatCutTheSurfaceAreWarnedAboutWithTheOpenEdges) {
  const std::string model = std::string(kValidModel) + R"(, "textures": {"c": {"checker": {}}},
      "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 0.3}}, "texture": "c"})";
  const fs::path cut = write_scene("cut.json", scene_with(model + R"(, "mesh": {"resolution": 24,
      "bounds": {"min": [-2, -2, -2], "max": [2, 2, 0.3]}})"));
  const fs::path whole = write_scene("whole.json", scene_with(model + R"(, "mesh": {"resolution": 24,
      "bounds": {"min": [-2, -2, -2], "max": [2, 2, 2]}})"));
  const std::string out = scratch().string() + "/cut";
  const std::string size = " --width 32 --height 24 -q";
  for (const std::string& command : {"render %s -o " + out + ".png" + size, "export %s -o " + out + ".obj -q",
                                     "animate %s -o " + out + ".glb -q", "animate %s -o " + out + "-frames" + size}) {
    const auto with = [&](const fs::path& scene) {
      std::string c = command;
      return c.replace(c.find("%s"), 2, scene.string());
    };
    const CliRun r = run(with(cut));
    EXPECT_EQ(r.code, 0) << command << ": " << r.err;
    EXPECT_EQ(r.err.rfind("blobtex: warning: " + cut.string() + ": the surface reaches the mesh bounds at t = 0 "
                          "(/mesh/bounds): the mesh is open there (", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(" boundary edges); widen the bounds, or remove them to take them from the primitives\n"),
              std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_EQ(run(with(whole)).err, "") << command;
  }
  EXPECT_EQ(run("render " + cut.string() + " -o " + out + ".png --renderer ray" + size).err, "");
  // stats shows it in its mesh section, beside the edge count.
  const std::string cmd = std::string(BLOBTEX_CLI) + " stats " + cut.string() + " --json > " + out + "-stats.json 2>/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  std::ifstream in(out + "-stats.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  const long long open = j["mesh"]["boundary_edges"].get<long long>();
  EXPECT_GT(open, 0);
  EXPECT_NE(j["mesh"]["warning"].get<std::string>().find("(" + std::to_string(open) + " boundary edges)"),
            std::string::npos);
}

TEST(Cli, ExportOfAColorBlendSceneToGlbReportsItsAtlas) {
  const fs::path fig05 = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/paper/fig05.json";
  const fs::path glb = scratch() / "fig05.glb";
  const CliRun r = run("export " + fig05.string() + " -o " + glb.string() + " --resolution 20");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(fs::exists(glb));
  const auto at = r.err.find(" vertices, "), end = r.err.find(" triangles");
  ASSERT_NE(at, std::string::npos) << r.err;
  const long vertices = std::stol(r.err.substr(r.err.rfind('(', at) + 1)), triangles = std::stol(r.err.substr(at + 11, end));
  // A closed surface has about half as many vertices as triangles; the charts' borders add some.
  EXPECT_GT(vertices, triangles / 2) << r.err;
  EXPECT_LT(vertices, triangles) << r.err;
  EXPECT_NE(r.err.find(" baked atlas)"), std::string::npos) << r.err;
  // --atlas 128: the atlas's larger side within 128, and filled to within a chart's rounding.
  const CliRun small = run("export " + fig05.string() + " -o " + glb.string() + " --resolution 20 --atlas 128");
  const auto x = small.err.find("x", small.err.rfind(", "));
  ASSERT_NE(x, std::string::npos) << small.err;
  const int w = std::stoi(small.err.substr(small.err.rfind(", ") + 2)), h = std::stoi(small.err.substr(x + 1));
  EXPECT_LE(std::max(w, h), 128) << small.err;
  EXPECT_GE(std::max(w, h), 112) << small.err;
  EXPECT_EQ(w % 4 + h % 4, 0) << small.err;
  EXPECT_EQ(run("export " + fig05.string() + " -o " + glb.string() + " --atlas 63").code, 2);
  const CliRun ply = run("export " + fig05.string() + " -o " + (scratch() / "fig05.ply").string() + " --resolution 20");
  EXPECT_NE(ply.err.find(" 2 uv layers)"), std::string::npos) << ply.err;
}

TEST(Cli, StatsReportsRayTracerCounts) {
  const fs::path scene = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/primitives/point.json";
  const fs::path out = scratch() / "stats.json";
  const std::string cmd = std::string(BLOBTEX_CLI) + " stats " + scene.string() +
                          " --renderer ray --width 40 --height 30 --json --resolution 16 > " + out.string() + " 2>/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  std::ifstream in(out);
  const nlohmann::json j = nlohmann::json::parse(in);
  const int samples = j.contains("rays") ? 1 : 0;
  ASSERT_EQ(samples, 1);
  EXPECT_GT(j["rays"]["hits"].get<long long>(), 0);
  EXPECT_EQ(j["rays"]["particles"].get<long long>(), j["rays"]["hits"].get<long long>());  // one per hit (single)
  EXPECT_EQ(j["rays"]["primary"].get<long long>() % (40 * 30), 0);
  EXPECT_EQ(j["rays"]["lost"].get<long long>(), 0);
}

TEST(Cli, RefineOverridesTheSceneAndStatsReportsTheFaults) {
  const fs::path scene = fs::path(BLOBTEX_SOURCE_DIR) / "scenes/demo.json";
  const auto faults = [&](const std::string& extra) {
    const fs::path out = scratch() / "faults.json";
    const std::string cmd = std::string(BLOBTEX_CLI) + " stats " + scene.string() + " --json --resolution 48 " + extra +
                            " > " + out.string() + " 2>/dev/null";
    EXPECT_EQ(std::system(cmd.c_str()), 0);
    std::ifstream in(out);
    const nlohmann::json j = nlohmann::json::parse(in);
    return std::pair{j["faults"], j["mesh"]["vertices"].get<long long>()};
  };
  const auto [off, plain] = faults("--refine 0");
  const auto [two, refined2] = faults("--refine 2");
  const auto [dflt, refined4] = faults("");  // the scene's own mesh.refine: 4 by default
  EXPECT_EQ(off["levels"].get<int>(), 0);
  EXPECT_EQ(off["vertices_added"].get<long long>(), 0);
  EXPECT_EQ(two["levels"].get<int>(), 2);
  EXPECT_EQ(refined2, plain + two["vertices_added"].get<long long>());
  EXPECT_GT(dflt["vertices_added"].get<long long>(), two["vertices_added"].get<long long>());
  EXPECT_EQ(refined4, plain + dflt["vertices_added"].get<long long>());
}

namespace {

// A small animation: a point moving along x past a still one, 5 frames of 41×31 pixels (odd
// sides, for the video's padding) on a green background, times 0 … 2.
fs::path moving_scene(const std::string& name, const std::string& animation = R"({"end": 2, "frames": 5, "fps": 10})") {
  return write_scene(name, scene_with(R"("textures": {"c": {"checker": {}}},
      "model": {"blend": [{"point": {"center": [0, 0, 0], "radius": 1.5}},
                          {"point": {"center": [0, 0, 0], "radius": 1},
                           "keys": [{"time": 0, "translate": [-1, 0, 0]}, {"time": 2, "translate": [1, 0, 0]}]}]},
      "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 3}}, "texture": "c"},
      "mesh": {"resolution": 16}, "image": {"width": 41, "height": 31, "samples": 1, "background": "#40c060"},
      "animation": )" + animation));
}

int lines(const std::string& text) { return static_cast<int>(std::count(text.begin(), text.end(), '\n')); }

}  // namespace

// -o names the frames' folder: one named like a file (-o x.mp4) is a file meant, and had been
// made a folder of PNGs by that name. Refused before any work, saying what writes that file.
TEST(Cli, AnimateRefusesAFramesFolderNamedLikeAFile) {
  const fs::path scene = moving_scene("named.json");
  const std::string d = scratch().string();
  const std::pair<std::string, std::string> cases[] = {
      {"-o " + d + "/x.mp4", "named like a video file; for a video, use -o " + d + "/x --video " + d + "/x.mp4\n"},
      {"-o " + d + "/x.gif", "named like a video file; for a video, use -o " + d + "/x --video " + d + "/x.gif\n"},
      {"-o " + d + "/x.gltf", "named like a mesh file; for one animated mesh (a flipbook), use -o " + d +
                                  "/x.glb; for a mesh file a frame, -o " + d + "/x --meshes glb\n"},
      {"-o " + d + "/q.glb --meshes glb", "named like a mesh file; for one animated mesh (a flipbook), use -o " + d +
                                              "/q.glb without --meshes; for a mesh file a frame, -o " + d +
                                              "/q --meshes glb\n"},
      {"-o " + d + "/m.obj --meshes obj", "for a mesh file a frame, -o " + d + "/m --meshes obj\n"},
      {"-o " + d + "/f.PNG", "named like an image file; the frames go to " + d + "/f/frame_0000.png …: use -o " + d +
                                 "/f (one still: render --time T -o " + d + "/f.PNG)\n"}};
  for (const auto& [args, says] : cases) {
    const CliRun r = run("animate " + scene.string() + " " + args + " -q");
    EXPECT_EQ(r.code, 2) << args << ": " << r.err;
    EXPECT_EQ(r.err.rfind("blobtex: -o " + d + "/", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(": animate writes its frames into a folder, and this is "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(says), std::string::npos) << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
  }
  for (const char* name : {"x.mp4", "x.gif", "x.gltf", "q.glb", "m.obj", "f.PNG"}) EXPECT_FALSE(fs::exists(scratch() / name));
  // A trailing / says a folder is meant.
  ASSERT_EQ(run("animate " + scene.string() + " -o " + d + "/v.mp4/ --frames 0 -q").code, 0);
  EXPECT_TRUE(fs::exists(scratch() / "v.mp4" / "frame_0000.png"));
  // The library refuses such a folder too.
  blobtex::FrameSettings s;
  s.output_dir = scratch() / "y.mp4";
  EXPECT_THROW(blobtex::render_frames(blobtex::load_scene(scene), s), blobtex::InputError);
  EXPECT_FALSE(fs::exists(scratch() / "y.mp4"));
}

// A frames' folder that exists as a file (or under one) has nowhere to go: exit 2, before the
// work, where making the folder had failed with exit 1.
TEST(Cli, AnimateIntoAnExistingFileIsBadUsageFoundBeforeTheWork) {
  const fs::path scene = moving_scene("into-file.json"), file = scratch() / "frames-file";
  std::ofstream(file) << "the user's file";
  const CliRun r = run("animate " + scene.string() + " -o " + file.string() + " -q");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_EQ(r.err, "blobtex: " + file.string() + ": cannot write the frames: it exists and is not a folder\n");
  const CliRun under = run("animate " + scene.string() + " -o " + file.string() + "/sub/frames -q");
  EXPECT_EQ(under.code, 2) << under.err;
  EXPECT_EQ(under.err, "blobtex: " + file.string() + "/sub/frames: cannot write the frames: " + file.string() +
                           " is not a folder\n");
  std::ifstream in(file);
  EXPECT_EQ(std::string((std::istreambuf_iterator<char>(in)), {}), "the user's file");
}

// --frames "" names no frames (it had rendered them all); a range outside the animation is
// refused in one shape whatever the form typed (a lone index had been checked by the library,
// in other words).
TEST(Cli, AnimateFramesThatNameNoFrameAreRefusedInOneShape) {
  const fs::path scene = moving_scene("ranges.json"), dir = scratch() / "ranges";
  const CliRun empty = run("animate " + scene.string() + " -o " + dir.string() + " --frames '' -q");
  EXPECT_EQ(empty.code, 2) << empty.err;
  EXPECT_EQ(empty.err, "blobtex: " + scene.string() + ": --frames '': names no frames; give A:B (half-open), A:, :B "
                       "or A within the animation's 0:5 (frames 0 … 4)\n");
  for (const char* range : {"30", "5", "-1", "3:9", "4:2", "2:2", "99999999999"}) {
    const CliRun r = run("animate " + scene.string() + " -o " + dir.string() + " --frames " + range + " -q");
    EXPECT_EQ(r.code, 2) << range << ": " << r.err;
    EXPECT_EQ(r.err, "blobtex: " + scene.string() + ": --frames " + range +
                         ": not a non-empty range within the animation's 0:5 (frames 0 … 4)\n");
  }
  EXPECT_FALSE(fs::exists(dir));
  ASSERT_EQ(run("animate " + scene.string() + " -o " + dir.string() + " --frames 4 -q").code, 0);
  EXPECT_TRUE(fs::exists(dir / "frame_0004.png"));
}

// animate renders frames: --time there had been CLI11's "arguments were not expected".
TEST(Cli, AnimateTimeSaysWhatAnimateTakes) {
  const fs::path scene = moving_scene("animate-time.json");
  const CliRun r = run("animate " + scene.string() + " -o " + (scratch() / "at").string() + " --time 0.5");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_EQ(r.err, "blobtex: --time: animate renders the animation's frames, not one time; choose them with "
                   "--frames A:B (frame indices, half-open), or make a still with render --time T\n");
  EXPECT_FALSE(fs::exists(scratch() / "at"));
}

// A --time outside the animation still works (keys hold their ends) but is said, once, with what
// the scene does there; a time inside, or a scene without an animation, says nothing.
TEST(Cli, ATimeOutsideTheAnimationIsWarnedAbout) {
  const fs::path scene = moving_scene("outside.json");
  const std::string out = scratch().string() + "/outside";
  const std::string warning = "blobtex: warning: " + scene.string() + ": --time %t is outside the animation (0 … 2); ";
  const auto with = [](std::string text, const std::string& time) { return text.replace(text.find("%t"), 2, time); };
  for (const std::string& command : {"render %s -o " + out + ".png", "export %s -o " + out + ".ply",
                                     "trace %s -o " + out + "-paths.obj --every 9", std::string("stats %s --json")}) {
    const auto run_at = [&](const fs::path& s, const std::string& time) {
      std::string c = command;
      return run(c.replace(c.find("%s"), 2, s.string()) + " --time " + time + " -q");
    };
    const CliRun after = run_at(scene, "7"), before = run_at(scene, "-3"), inside = run_at(scene, "1.5");
    EXPECT_EQ(after.code, 0) << command << ": " << after.err;
    EXPECT_EQ(after.err, with(warning, "7") + "keys hold their last values there, so the scene is as at t = 2\n")
        << command;
    EXPECT_EQ(before.code, 0) << command << ": " << before.err;
    EXPECT_EQ(before.err, with(warning, "-3") + "keys hold their first values there, so the scene is as at t = 0\n")
        << command;
    EXPECT_EQ(inside.err, "") << command;
  }
  // Keys that run on past the animation: the scene still changes there.
  const fs::path short_clip = moving_scene("short-clip.json", R"({"end": 1, "frames": 3})");
  const CliRun on = run("export " + short_clip.string() + " -o " + out + ".ply --time 1.5 -q");
  EXPECT_EQ(on.code, 0) << on.err;
  EXPECT_EQ(on.err, "blobtex: warning: " + short_clip.string() + ": --time 1.5 is outside the animation (0 … 1); "
                    "its keys run on to t = 2, so the scene still changes there\n");
  const fs::path still = write_scene("no-animation.json", scene_with(std::string(kValidModel) + R"(, "mesh": {"resolution": 8})"));
  EXPECT_EQ(run("export " + still.string() + " -o " + out + ".ply --time 7 -q").err, "");
}

// The lost-particle warning of an animation names the frames that lost the most (the earlier of
// equal ones first), so that the user knows which to look at; a single frame needs no such note.
// What animate's lost-particle warning says: the counts, and the frames it lists with theirs.
struct LostNote {
  long long lost = -1;
  bool most = false;  // "most in frames": more frames lost some than are listed
  std::vector<std::pair<int, long long>> frames;
};

TEST(Cli, AnimateNamesTheFramesThatLostParticles) {
  const fs::path scene = write_scene("ring-frames.json", scene_with(R"("textures": {"c": {"checker": {}}},
      "model": {"ring": {"center": [0, 0, 0], "normal": [0, 0, 1], "major": 1.5, "radius": 0.8},
                "keys": [{"time": 0}, {"time": 1, "rotate": {"axis": [1, 0, 0], "degrees": 40}}]},
      "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 2.5}}, "texture": "c"},
      "mesh": {"resolution": 24}, "image": {"width": 40, "height": 30, "samples": 1},
      "animation": {"frames": 5})"));
  // The counts depend on the build's floating point (a sanitizer build loses 48 of 5086 where
  // Release loses 50 of 5036), so the note is read back and checked against itself.
  const std::string hint = "; the surface has 1 handle (genus 1), which a sphere support cannot map without faults; "
                           "a torus support can (docs/method.md §2)";
  const auto note = [&](const std::string& err) {
    LostNote n;
    static const std::regex line(R"(blobtex: warning: (.*): (\d+) of (\d+) particles did not reach the support \(given its closest point\)(, (most in|in) frames ([^;]+))?(;.*)\n)");
    std::smatch m;
    EXPECT_TRUE(std::regex_match(err, m, line)) << err;
    if (m.empty()) return n;
    EXPECT_EQ(m[1].str(), scene.string());
    EXPECT_EQ(m[7].str(), hint);
    n.lost = std::stoll(m[2].str());
    n.most = m[5].str() == "most in";
    static const std::regex entry(R"((\d+) \((\d+)\))");
    const std::string list = m[6].str();
    for (auto it = std::sregex_iterator(list.begin(), list.end(), entry); it != std::sregex_iterator(); ++it)
      n.frames.emplace_back(std::stoi((*it)[1].str()), std::stoll((*it)[2].str()));
    return n;
  };
  const auto listed = [](const LostNote& n) {
    long long sum = 0;
    for (std::size_t k = 0; k < n.frames.size(); ++k) {
      sum += n.frames[k].second;
      if (k > 0) {
        EXPECT_GE(n.frames[k - 1].second, n.frames[k].second);  // most first
      }
    }
    return sum;
  };
  std::vector<LostNote> all;
  for (const std::string out : {"ring-frames", "ring-frames.glb"}) {
    const CliRun r = run("animate " + scene.string() + " -o " + (scratch() / out).string() + " -q");
    ASSERT_EQ(r.code, 0) << r.err;
    all.push_back(note(r.err));
  }
  const LostNote& full = all[0];
  ASSERT_GE(full.frames.size(), 2u);
  EXPECT_LE(full.frames.size(), 3u);
  EXPECT_EQ(all[1].lost, full.lost);  // the flipbook traces the same frames
  EXPECT_EQ(all[1].frames, full.frames);
  // "most in" lists three and leaves some out; "in" lists every frame that lost any.
  if (full.most) {
    EXPECT_EQ(full.frames.size(), 3u);
    EXPECT_LT(listed(full), full.lost);
  } else {
    EXPECT_EQ(listed(full), full.lost);
  }
  // Frames 0 and 1 alone: their own counts, as the whole run counted them.
  const LostNote two = note(run("animate " + scene.string() + " -o " + (scratch() / "ring-two").string() + " --frames 0:2 -q").err);
  EXPECT_FALSE(two.most);
  EXPECT_EQ(listed(two), two.lost);
  for (const auto& [frame, lost] : two.frames) {
    EXPECT_LE(frame, 1);
    for (const auto& [f, l] : full.frames)
      if (f == frame) {
        EXPECT_EQ(l, lost);
      }
  }
  // One frame: no list.
  const LostNote one = note(run("animate " + scene.string() + " -o " + (scratch() / "ring-one").string() + " --frames 0 -q").err);
  EXPECT_TRUE(one.frames.empty());
  EXPECT_GT(one.lost, 0);
  for (const auto& [f, l] : full.frames)
    if (f == 0) {
      EXPECT_EQ(l, one.lost);
    }
}

// An odd-sized frame is padded to even sides for H.264 in the scene's background, not in black.
TEST(Cli, AnimateVideoPadsOddSidesWithTheBackground) {
  if (!blobtex::find_ffmpeg()) GTEST_SKIP() << "ffmpeg not installed";
  const fs::path scene = moving_scene("padded.json"), video = scratch() / "padded.mp4";
  ASSERT_EQ(run("animate " + scene.string() + " -o " + (scratch() / "padded").string() + " --frames 0:2 --video " +
                video.string() + " -q").code, 0);
  const fs::path raw = scratch() / "padded.rgb";
  const std::string decode = "ffmpeg -loglevel error -y -i " + video.string() +
                             " -frames:v 1 -f rawvideo -pix_fmt rgb24 " + raw.string() + " </dev/null";
  ASSERT_EQ(std::system(decode.c_str()), 0);
  std::ifstream in(raw, std::ios::binary);
  const std::string rgb((std::istreambuf_iterator<char>(in)), {});
  ASSERT_EQ(rgb.size(), 42u * 32 * 3);
  const auto near_background = [&](int x, int y) {
    const unsigned char* p = reinterpret_cast<const unsigned char*>(rgb.data()) + 3 * (y * 42 + x);
    return std::abs(p[0] - 0x40) < 16 && std::abs(p[1] - 0xc0) < 16 && std::abs(p[2] - 0x60) < 16;
  };
  for (const auto& [x, y] : {std::pair{41, 0}, std::pair{41, 31}, std::pair{0, 31}, std::pair{20, 31}})
    EXPECT_TRUE(near_background(x, y)) << x << ", " << y;
}

// --resolution takes what mesh.resolution takes, 1 … 4096: the polygonizer runs at one cell (here
// bounds that cut the surface in it: a triangle, textured and written).
TEST(Cli, ResolutionOneIsTakenAlikeByTheSceneAndTheCommandLine) {
  const std::string cut = std::string(kValidModel) + R"(, "textures": {"c": {"checker": {}}},
      "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 0.3}}, "texture": "c"},
      "mesh": {"bounds": {"min": [0, 0, 0], "max": [1, 1, 1]}, "resolution": )";
  const fs::path cli = write_scene("res-cli.json", scene_with(cut + "64}"));
  const fs::path file = write_scene("res-file.json", scene_with(cut + "1}"));
  const std::string out = (scratch() / "res.ply").string();
  for (const std::string& command : {"export " + cli.string() + " -o " + out + " --resolution 1",
                                     "export " + file.string() + " -o " + out}) {
    const CliRun r = run(command);
    EXPECT_EQ(r.code, 0) << command << ": " << r.err;
    EXPECT_NE(r.err.find("(4 vertices, 1 triangles, textured"), std::string::npos) << command << ": " << r.err;
  }
  EXPECT_EQ(run("export " + cli.string() + " -o " + out + " --resolution 0 -q").code, 2);
  const fs::path zero = write_scene("res-zero.json", scene_with(cut + "0}"));
  EXPECT_EQ(run("export " + zero.string() + " -o " + out + " -q").code, 2);
  EXPECT_EQ(run("export " + cli.string() + " -o " + out + " --resolution 4097 -q").code, 2);
}

// The CLI re-executes itself once with glibc's malloc tunables (every test above runs through
// that), unless the user set GLIBC_TUNABLES, even to nothing, or preloads something.
TEST(Cli, MallocTunablesAreAskedForOnlyWhenNothingElseIsSet) {
  using blobtex::detail::kMallocTunables;
  using blobtex::detail::malloc_tunables_wanted;
  EXPECT_EQ(malloc_tunables_wanted(nullptr, nullptr), kMallocTunables);
  EXPECT_EQ(malloc_tunables_wanted(nullptr, ""), kMallocTunables);
  EXPECT_EQ(malloc_tunables_wanted("", nullptr), "");
  EXPECT_EQ(malloc_tunables_wanted("glibc.malloc.check=3", nullptr), "");
  EXPECT_EQ(malloc_tunables_wanted(nullptr, "/usr/libexec/valgrind/vgpreload_core-amd64-linux.so"), "");
  EXPECT_NE(std::string(kMallocTunables).find("glibc.malloc.hugetlb=1"), std::string::npos);
  // What the running command is: a stand-in ffmpeg on PATH reports its parent's name (the
  // re-executed process must still be "blobtex" in ps, top and pkill) and the variable it got.
  const fs::path bin = scratch() / "fake-bin", seen = scratch() / "seen.txt";
  fs::create_directories(bin);
  std::ofstream(bin / "ffmpeg") << "#!/bin/sh\necho \"$(cat /proc/$PPID/comm) ${GLIBC_TUNABLES-unset}\" > " << seen.string()
                                << "\nexit 1\n";
  fs::permissions(bin / "ffmpeg", fs::perms::owner_all);
  const fs::path scene = moving_scene("tunables.json");
  const auto ffmpeg_saw = [&](const std::string& prefix) {
    fs::remove(seen);
    const CliRun r = run("animate " + scene.string() + " -o " + (scratch() / "tunables").string() +
                             " --frames 0:1 --video " + (scratch() / "tunables.mp4").string() + " -q",
                         "PATH=" + bin.string() + ":$PATH " + prefix);
    EXPECT_EQ(r.code, 1) << r.err;  // the stand-in fails the video
    std::ifstream in(seen);
    std::string line;
    std::getline(in, line);
    return line;
  };
  if (fs::exists("/proc/self/comm")) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    EXPECT_EQ(ffmpeg_saw(""), "blobtex unset");  // a sanitizer's allocator: no re-execution
#else
    EXPECT_EQ(ffmpeg_saw(""), std::string("blobtex ") + kMallocTunables);
#endif
    EXPECT_EQ(ffmpeg_saw("GLIBC_TUNABLES=glibc.malloc.check=0 "), "blobtex glibc.malloc.check=0");
  }
  // Either way the command runs: with the user's own tunables and no re-execution as well.
  const blobtex::Scene demo = blobtex::load_scene(fs::path(BLOBTEX_SOURCE_DIR) / "scenes/demo.json");
  const fs::path out = scratch() / "tunables.png";
  for (const char* prefix : {"", "GLIBC_TUNABLES=glibc.malloc.check=0 "}) {
    fs::remove(out);
    const CliRun r = run("render " + demo.file.string() + " -o " + out.string() + " --width 64 --height 48 --quiet", prefix);
    EXPECT_EQ(r.code, 0) << prefix << r.err;
    EXPECT_TRUE(fs::exists(out)) << prefix;
  }
}

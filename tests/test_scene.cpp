// The scene loader: values land in the structs, every kind of bad input is refused with one
// line naming the file and JSON pointer, and every bundled scene loads.
#include "blobtex/pipeline.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/texture.hpp"

#include "scratch_dir.hpp"

#include <gtest/gtest.h>
#include <stb_image_write.h>

#include <cmath>
#include <fstream>
#include <numbers>
#include <unistd.h>

namespace fs = std::filesystem;
using namespace blobtex;

namespace {

const fs::path kSource = BLOBTEX_SOURCE_DIR;

// A scratch folder holding the image files the malformed cases refer to.
const fs::path& scratch() {
  static const fs::path dir = [] {
    const fs::path& d = blobtex::test::scratch_dir("blobtex_test_scene_");
    std::ofstream(d / "garbage.png", std::ios::binary) << "this is not an image at all\x01\x02\x03";
    // A real PNG cut short: the header decodes, the pixels do not.
    std::ifstream label(kSource / "scenes/textures/label.png", std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(label)), std::istreambuf_iterator<char>());
    std::ofstream(d / "truncated.png", std::ios::binary) << bytes.substr(0, 60);
    // A PNG header claiming 20000×1 pixels (stbi_info reads only the header).
    const unsigned char huge[] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13, 'I', 'H', 'D', 'R',
                                  0,    0,   0x4e, 0x20, 0, 0, 0, 1, 8, 2, 0, 0, 0, 0, 0, 0, 0};
    std::ofstream(d / "huge.png", std::ios::binary).write(reinterpret_cast<const char*>(huge), sizeof huge);
    // Uncompressed formats whose headers claim far more pixels than the file holds (stb would
    // zero-fill them), and a complete small PPM.
    std::ofstream(d / "short.ppm", std::ios::binary) << "P6\n16384 16384\n255\n";
    std::ofstream(d / "small.ppm", std::ios::binary) << "P6\n2 1\n255\n" << std::string("\xff\x00\x00\x00\xff\x00", 6);
    unsigned char bmp[54] = {'B', 'M'};
    bmp[10] = 54;                      // pixel data offset
    bmp[14] = 40;                      // BITMAPINFOHEADER
    bmp[18] = 0x00, bmp[19] = 0x10;    // width 4096
    bmp[22] = 0x00, bmp[23] = 0x10;    // height 4096
    bmp[26] = 1, bmp[28] = 24;         // planes, bits per pixel; compression 0 (none)
    std::ofstream(d / "short.bmp", std::ios::binary).write(reinterpret_cast<const char*>(bmp), sizeof bmp);
    // The same header 2×2 and top-down (a negative height), with its 16 bytes of rows: a valid file.
    bmp[18] = 2, bmp[19] = 0, bmp[22] = 0xfe, bmp[23] = 0xff, bmp[24] = 0xff, bmp[25] = 0xff;  // height −2
    std::string topdown(reinterpret_cast<const char*>(bmp), sizeof bmp);
    topdown += std::string("\x00\x00\xff\x00\xff\x00\x00\x00", 8);  // top row: red, green (BGR), padding
    topdown += std::string("\xff\x00\x00\xff\xff\xff\x00\x00", 8);  // bottom row: blue, white
    std::ofstream(d / "topdown.bmp", std::ios::binary) << topdown;
    // TGA and PSD headers claiming 16384² pixels, with none (stb zero-fills both).
    unsigned char tga[28] = {0, 0, 2};  // uncompressed true-colour
    tga[12] = 0x00, tga[13] = 0x40, tga[14] = 0x00, tga[15] = 0x40, tga[16] = 24;
    std::ofstream(d / "short.tga", std::ios::binary).write(reinterpret_cast<const char*>(tga), sizeof tga);
    unsigned char psd[26] = {'8', 'B', 'P', 'S', 0, 1};
    psd[13] = 3;                                   // channels
    psd[14] = 0, psd[15] = 0, psd[16] = 0x40, psd[17] = 0;  // height 16384
    psd[18] = 0, psd[19] = 0, psd[20] = 0x40, psd[21] = 0;  // width 16384
    psd[23] = 8, psd[25] = 3;                      // depth 8, RGB
    std::ofstream(d / "short.psd", std::ios::binary).write(reinterpret_cast<const char*>(psd), sizeof psd);
    // A 16-bit greyscale PGM, 2×1: samples 0x1234 and 0xfedc (big-endian).
    std::ofstream(d / "grey16.pgm", std::ios::binary) << "P5\n2 1\n65535\n" << std::string("\x12\x34\xfe\xdc", 4);
    return d;
  }();
  return dir;
}

const std::string kPoint = R"({"point": {"center": [0, 0, 0], "radius": 1}})";

// A minimal valid scene around `model`, with `extra` top-level keys.
std::string scene(const std::string& model, const std::string& extra = "") {
  return R"({"blobtex": 1, "textures": {"t": {"checker": {}}}, "model": )" + model +
         (extra.empty() ? "" : ", " + extra) + "}";
}

std::string repeat(const std::string& s, int n) {
  std::string out;
  for (int i = 0; i < n; ++i) out += s;
  return out;
}

}  // namespace

// ---------------------------------------------------------------- a full scene, every key

TEST(Scene, FullSceneFillsEveryField) {
  const std::string text = R"(// every key of the format
{
  "blobtex": 1,
  "iso": 0.6,
  /* textures, one of each kind */
  "textures": {
    "checker": {"checker": {"cells": [16, 8], "colors": ["#f0f0f0", "#c03028"]},
                "wrap": "mirror", "scale": [2, 3], "offset": [0.1, 0.2], "rotation": 30},
    "label": {"image": "textures/label.png", "wrap": "clamp", "scale": -2},
    "grid": {"uvgrid": {"cells": 4}},
    "plain": {"uvgrid": {}},
    "skin": {"skin": {"cells": [24, 12], "colors": ["#ffffff", "#000080"], "gap": 0.2, "jitter": 0.5,
                      "variation": 0, "seed": 4294967295}},
    "hide": {"skin": {}}
  },
  "model": {
    "name": "root",
    "blend": [
      {"name": "p", "point": {"center": [1, 2, 3], "radius": 1.5}, "kernel": "blinn", "blobbiness": 4,
       "weight": 1.5, "texture": "label",
       "support": {"sphere": {"center": [1, 2, 3], "radius": 2}, "transform": {"translate": [0, 0, 1]}},
       "transform": {"translate": [1, 0, 0], "rotate": {"axis": [0, 0, 2], "degrees": 90},
                     "scale": [1, 2, 3], "pivot": [0.5, 0, 0]}},
      {"name": "s", "segment": {"a": [0, 0, 0], "b": [2, 0, 0], "radius": 1, "radius_b": 0.5},
       "kernel": "metaball",
       "keys": [{"time": 0, "translate": [0, 0, 0]},
                {"time": 1.5, "quaternion": [2, 0, 0, 0], "scale": 2},
                {"time": 3, "rotate": {"axis": [1, 0, 0], "degrees": 45}, "pivot": [1, 1, 1]}]},
      {"segment": {"a": [0, 0, 0], "b": [0, 0, 0], "radius": 0.7}},
      {"polyline": {"points": [[0, 0, 0], [1, 0, 0], [1, 1, 0]], "radii": [0.5, 0.6, 0.7]}},
      {"polyline": {"points": [[0, 0, 0], [0, 1, 0]], "radii": 0.4}},
      {"ring": {"center": [0, 0, 1], "normal": [0, 0, 3], "major": 1.2, "radius": 0.3}, "weight": 1e0},
      {"ricci": {"n": 8, "children": [
          {"point": {"center": [0, 0, 0], "radius": 1}},
          {"union": [{"point": {"center": [1, 0, 0], "radius": 1}}]}]},
       "texture": "grid",
       "support": {"plane": {"point": [0, 0, -1], "normal": [0, 0, 2], "u_axis": [1, 0, 1], "extent": [2, 4]},
                   "keys": [{"time": 0}, {"time": 1, "translate": [0, 0, 1]}]}},
      {"intersection": [{"point": {"center": [0, 0, 0], "radius": 1}}]},
      {"difference": [{"point": {"center": [0, 0, 0], "radius": 1}}, {"point": {"center": [0.5, 0, 0], "radius": 1}}],
       "transform": {"matrix": [[1, 0, 0, 5], [0, 2, 0, 6], [0, 0, 3, 7], [0, 0, 0, 1]]},
       "support": {"plane": {"point": [0, 0, 0], "normal": [1, 0, 0], "extent": 3}}}
    ]
  },
  "texturing": {"method": "color-blend", "blend": "rigid",
                "support": {"cylinder": {"center": [0, 0, 0], "axis": [0, 2, 0], "radius": 4, "height": 6}},
                "texture": "checker", "motion": "electric", "viscosity": 2.5, "direction": "inward",
                "trace_field": "composite", "integrator": "rk4", "crossing": "reintegrate", "step": 0.02, "tolerance": 1e-6,
                "max_steps": 500, "max_length": 12, "epsilon": 0.01},
  "mesh": {"resolution": 96, "bounds": {"min": [-3, -2, -1], "max": [3, 2, 1]}},
  "camera": {"eye": [0, -6, 2], "target": [0, 0, 0.5], "up": [0, 0, 2], "fov": 35},
  "image": {"width": 640, "height": 480, "background": "#102030", "samples": 8, "shadows": false,
            "ambient": 0.3, "specular": 0.4, "shininess": 16},
  "lights": [{"direction": [0, 0, -2], "intensity": 0.7, "color": "#ff8000"}, {"direction": [1, 0, 0]}],
  "animation": {"start": 0.5, "end": 2.5, "frames": 30, "fps": 12}
})";
  const fs::path file = kSource / "scenes" / "full.json";  // anchors the relative image path
  const Scene s = parse_scene(text, file);

  EXPECT_EQ(s.file, file);
  EXPECT_EQ(s.version, 1);
  EXPECT_DOUBLE_EQ(s.iso, 0.6);

  // Textures.
  ASSERT_EQ(s.textures.size(), 6u);
  const TextureSpec& checker = s.textures.at("checker");
  const auto& cp = std::get<CheckerPattern>(checker.pattern);
  EXPECT_EQ(cp.cells_u, 16);
  EXPECT_EQ(cp.cells_v, 8);
  EXPECT_FLOAT_EQ(cp.a.x(), 0xf0 / 255.0f);
  EXPECT_FLOAT_EQ(cp.b.x(), 0xc0 / 255.0f);
  EXPECT_FLOAT_EQ(cp.b.y(), 0x30 / 255.0f);
  EXPECT_FLOAT_EQ(cp.b.z(), 0x28 / 255.0f);
  EXPECT_EQ(checker.wrap, Wrap::mirror);
  EXPECT_EQ(checker.scale, Vec2(2, 3));
  EXPECT_EQ(checker.offset, Vec2(0.1, 0.2));
  EXPECT_DOUBLE_EQ(checker.rotation_degrees, 30);
  const TextureSpec& label = s.textures.at("label");
  EXPECT_EQ(std::get<ImagePattern>(label.pattern).path, (kSource / "scenes/textures/label.png").lexically_normal());
  {
    // The loader decoded the file to check it, and hands those pixels to the first texture built
    // from it (a copy of the spec shares them); later ones read the file, to the same pixels.
    const ImagePattern& image = std::get<ImagePattern>(label.pattern);
    ASSERT_TRUE(image.decoded);
    const Image file = read_image(image.path);
    const TextureSpec copy = label;
    const Texture first(copy);
    EXPECT_FALSE(image.decoded->take());  // taken by `first`
    const Texture second(label);
    EXPECT_EQ(first.level(0).rgb, file.rgb);
    EXPECT_EQ(second.level(0).rgb, file.rgb);
    EXPECT_EQ(first.width(), file.width);
  }
  EXPECT_EQ(label.wrap, Wrap::clamp);
  EXPECT_EQ(label.scale, Vec2(-2, -2));
  EXPECT_EQ(label.offset, Vec2(0, 0));
  const auto& grid = std::get<UvGridPattern>(s.textures.at("grid").pattern);
  EXPECT_EQ(grid.cells_u, 4);
  EXPECT_EQ(grid.cells_v, 4);
  EXPECT_EQ(std::get<UvGridPattern>(s.textures.at("plain").pattern).cells_u, 8);
  const auto& skin = std::get<SkinPattern>(s.textures.at("skin").pattern);
  EXPECT_EQ(skin.cells_u, 24);
  EXPECT_EQ(skin.cells_v, 12);
  EXPECT_EQ(skin.ground, Color(1, 1, 1));
  EXPECT_EQ(skin.patch, Color(0, 0, 128 / 255.0f));
  EXPECT_EQ(skin.gap, 0.2);
  EXPECT_EQ(skin.jitter, 0.5);
  EXPECT_EQ(skin.variation, 0);
  EXPECT_EQ(skin.seed, 4294967295u);
  const auto& hide = std::get<SkinPattern>(s.textures.at("hide").pattern);  // SkinPattern's defaults
  EXPECT_EQ(hide.cells_u, 16);
  EXPECT_EQ(hide.cells_v, 8);
  EXPECT_EQ(hide.gap, 0.12);
  EXPECT_EQ(hide.jitter, 1);
  EXPECT_EQ(hide.seed, 0u);
  EXPECT_TRUE(checker.keys.empty());

  // Model tree.
  const Node& root = s.model;
  EXPECT_EQ(root.kind, NodeKind::blend);
  EXPECT_EQ(root.name, "root");
  EXPECT_EQ(root.pointer, "/model");
  ASSERT_EQ(root.children.size(), 9u);

  const Node& p = root.children[0];
  EXPECT_EQ(p.pointer, "/model/blend/0");
  EXPECT_EQ(p.name, "p");
  EXPECT_EQ(p.kind, NodeKind::primitive);
  const auto& point = std::get<PointSkeleton>(p.primitive.skeleton);
  EXPECT_EQ(point.center, Vec3(1, 2, 3));
  EXPECT_DOUBLE_EQ(point.radius, 1.5);
  EXPECT_EQ(p.primitive.kernel, Kernel::blinn);
  EXPECT_DOUBLE_EQ(p.primitive.blobbiness, 4);
  EXPECT_DOUBLE_EQ(p.primitive.weight, 1.5);
  EXPECT_EQ(p.texture, "label");
  ASSERT_TRUE(p.support);
  EXPECT_EQ(std::get<SphereShape>(p.support->shape).center, Vec3(1, 2, 3));
  EXPECT_DOUBLE_EQ(std::get<SphereShape>(p.support->shape).radius, 2);
  EXPECT_EQ(p.support->transform.fixed.translate, Vec3(0, 0, 1));
  EXPECT_FALSE(p.transform.animated());
  const TransformSpec& pt = p.transform.fixed;
  EXPECT_EQ(pt.translate, Vec3(1, 0, 0));
  EXPECT_EQ(pt.scale, Vec3(1, 2, 3));
  EXPECT_EQ(pt.pivot, Vec3(0.5, 0, 0));
  EXPECT_FALSE(pt.matrix);
  const Eigen::Quaterniond quarter_turn(Eigen::AngleAxisd(std::numbers::pi / 2, Vec3::UnitZ()));
  EXPECT_NEAR((pt.rotation.coeffs() - quarter_turn.coeffs()).norm(), 0, 1e-12);
  EXPECT_NEAR(pt.rotation.w(), std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(pt.rotation.z(), std::sqrt(0.5), 1e-12);

  const Node& seg = root.children[1];
  const auto& sk = std::get<SegmentSkeleton>(seg.primitive.skeleton);
  EXPECT_EQ(sk.a, Vec3(0, 0, 0));
  EXPECT_EQ(sk.b, Vec3(2, 0, 0));
  EXPECT_DOUBLE_EQ(sk.radius, 1);
  EXPECT_DOUBLE_EQ(sk.radius_b, 0.5);
  EXPECT_EQ(seg.primitive.kernel, Kernel::metaball);
  EXPECT_DOUBLE_EQ(seg.primitive.blobbiness, 3);  // default
  ASSERT_EQ(seg.transform.keys.size(), 3u);
  EXPECT_DOUBLE_EQ(seg.transform.keys[0].time, 0);
  EXPECT_DOUBLE_EQ(seg.transform.keys[1].time, 1.5);
  EXPECT_DOUBLE_EQ(seg.transform.keys[2].time, 3);
  EXPECT_NEAR(seg.transform.keys[1].transform.rotation.w(), 1, 1e-15);  // [2,0,0,0] normalized
  EXPECT_EQ(seg.transform.keys[1].transform.scale, Vec3(2, 2, 2));
  EXPECT_EQ(seg.transform.keys[1].transform.translate, Vec3::Zero());  // missing: identity
  const Eigen::Quaterniond eighth_x(Eigen::AngleAxisd(std::numbers::pi / 4, Vec3::UnitX()));
  EXPECT_NEAR((seg.transform.keys[2].transform.rotation.coeffs() - eighth_x.coeffs()).norm(), 0, 1e-12);
  EXPECT_EQ(seg.transform.keys[2].transform.pivot, Vec3(1, 1, 1));
  EXPECT_EQ(seg.transform.keys[2].transform.scale, Vec3::Ones());

  const auto& degenerate = std::get<SegmentSkeleton>(root.children[2].primitive.skeleton);
  EXPECT_EQ(degenerate.a, degenerate.b);
  EXPECT_DOUBLE_EQ(degenerate.radius_b, 0.7);  // defaults to radius

  const auto& poly = std::get<PolylineSkeleton>(root.children[3].primitive.skeleton);
  ASSERT_EQ(poly.points.size(), 3u);
  EXPECT_EQ(poly.points[2], Vec3(1, 1, 0));
  EXPECT_EQ(poly.radii, (std::vector<double>{0.5, 0.6, 0.7}));
  const auto& poly2 = std::get<PolylineSkeleton>(root.children[4].primitive.skeleton);
  EXPECT_EQ(poly2.radii, (std::vector<double>{0.4, 0.4}));

  const auto& ring = std::get<RingSkeleton>(root.children[5].primitive.skeleton);
  EXPECT_EQ(ring.center, Vec3(0, 0, 1));
  EXPECT_NEAR((ring.normal - Vec3::UnitZ()).norm(), 0, 1e-15);
  EXPECT_DOUBLE_EQ(ring.major, 1.2);
  EXPECT_DOUBLE_EQ(ring.radius, 0.3);

  const Node& ricci = root.children[6];
  EXPECT_EQ(ricci.kind, NodeKind::ricci);
  EXPECT_DOUBLE_EQ(ricci.ricci_n, 8);
  ASSERT_EQ(ricci.children.size(), 2u);
  EXPECT_EQ(ricci.children[1].kind, NodeKind::union_);
  EXPECT_EQ(ricci.children[1].children[0].pointer, "/model/blend/6/ricci/children/1/union/0");
  EXPECT_EQ(ricci.texture, "grid");
  ASSERT_TRUE(ricci.support);
  const auto& plane = std::get<PlaneShape>(ricci.support->shape);
  EXPECT_EQ(plane.point, Vec3(0, 0, -1));
  EXPECT_NEAR((plane.normal - Vec3::UnitZ()).norm(), 0, 1e-15);
  ASSERT_TRUE(plane.u_axis);
  EXPECT_NEAR((*plane.u_axis - Vec3::UnitX()).norm(), 0, 1e-15);  // orthogonalized against the normal
  EXPECT_EQ(plane.extent, Vec2(2, 4));
  ASSERT_EQ(ricci.support->transform.keys.size(), 2u);
  EXPECT_EQ(ricci.support->transform.keys[1].transform.translate, Vec3(0, 0, 1));

  EXPECT_EQ(root.children[7].kind, NodeKind::intersection);
  const Node& diff = root.children[8];
  EXPECT_EQ(diff.kind, NodeKind::difference);
  ASSERT_EQ(diff.children.size(), 2u);
  ASSERT_TRUE(diff.transform.fixed.matrix);
  Mat4 m;
  m << 1, 0, 0, 5, 0, 2, 0, 6, 0, 0, 3, 7, 0, 0, 0, 1;
  EXPECT_EQ(*diff.transform.fixed.matrix, m);
  const auto& plane2 = std::get<PlaneShape>(diff.support->shape);
  EXPECT_EQ(plane2.extent, Vec2(3, 3));
  EXPECT_FALSE(plane2.u_axis);

  // Texturing.
  const TexturingSettings& t = s.texturing;
  EXPECT_EQ(t.method, Method::color_blend);
  EXPECT_EQ(t.blend, BlendMode::rigid);
  ASSERT_TRUE(t.support);
  const auto& cyl = std::get<CylinderShape>(t.support->shape);
  EXPECT_NEAR((cyl.axis - Vec3::UnitY()).norm(), 0, 1e-15);
  EXPECT_DOUBLE_EQ(cyl.radius, 4);
  EXPECT_DOUBLE_EQ(cyl.height, 6);
  EXPECT_EQ(t.texture, "checker");
  EXPECT_EQ(t.motion, MotionModel::electric);
  EXPECT_DOUBLE_EQ(t.viscosity, 2.5);
  EXPECT_EQ(t.direction, Direction::inward);
  EXPECT_EQ(t.trace_field, TraceField::composite);
  EXPECT_EQ(t.effective_trace_field(), TraceField::composite);
  EXPECT_EQ(t.integrator, Integrator::rk4);
  EXPECT_EQ(t.crossing, Crossing::reintegrate);
  EXPECT_DOUBLE_EQ(t.step, 0.02);
  EXPECT_DOUBLE_EQ(t.tolerance, 1e-6);
  EXPECT_EQ(t.max_steps, 500);
  EXPECT_EQ(t.max_length, 12.0);
  EXPECT_DOUBLE_EQ(t.contribution_epsilon, 0.01);

  // Mesh, camera, image, lights, animation.
  EXPECT_EQ(s.mesh.resolution, 96);
  ASSERT_TRUE(s.mesh.bounds);
  EXPECT_EQ(s.mesh.bounds->min, Vec3(-3, -2, -1));
  EXPECT_EQ(s.mesh.bounds->max, Vec3(3, 2, 1));
  ASSERT_TRUE(s.camera);
  EXPECT_EQ(s.camera->eye, Vec3(0, -6, 2));
  EXPECT_EQ(s.camera->target, Vec3(0, 0, 0.5));
  EXPECT_NEAR((s.camera->up - Vec3::UnitZ()).norm(), 0, 1e-15);
  EXPECT_DOUBLE_EQ(s.camera->fov, 35);
  EXPECT_EQ(s.image.width, 640);
  EXPECT_EQ(s.image.height, 480);
  EXPECT_FLOAT_EQ(s.image.background.x(), 0x10 / 255.0f);
  EXPECT_FLOAT_EQ(s.image.background.y(), 0x20 / 255.0f);
  EXPECT_FLOAT_EQ(s.image.background.z(), 0x30 / 255.0f);
  EXPECT_EQ(s.image.samples, 8);
  EXPECT_FALSE(s.image.shadows);
  EXPECT_DOUBLE_EQ(s.image.ambient, 0.3);
  EXPECT_DOUBLE_EQ(s.image.specular, 0.4);
  EXPECT_DOUBLE_EQ(s.image.shininess, 16);
  ASSERT_EQ(s.lights.size(), 2u);
  EXPECT_NEAR((s.lights[0].direction - Vec3(0, 0, -1)).norm(), 0, 1e-15);
  EXPECT_DOUBLE_EQ(s.lights[0].intensity, 0.7);
  EXPECT_EQ(s.lights[0].color, Color(1, 0x80 / 255.0f, 0));
  EXPECT_DOUBLE_EQ(s.lights[1].intensity, 0.9);  // default
  EXPECT_EQ(s.lights[1].color, Color(1, 1, 1));
  ASSERT_TRUE(s.animation);
  EXPECT_DOUBLE_EQ(s.animation->start, 0.5);
  EXPECT_DOUBLE_EQ(s.animation->end, 2.5);
  EXPECT_EQ(s.animation->frames, 30);
  EXPECT_DOUBLE_EQ(s.animation->fps, 12);
}

TEST(Scene, DefaultsWhenOptionalSectionsAreAbsent) {
  const Scene s = parse_scene(R"({"blobtex": 1.0, "model": )" + kPoint + "}", "min.json");
  EXPECT_DOUBLE_EQ(s.iso, 0.5);
  EXPECT_TRUE(s.textures.empty());
  EXPECT_EQ(s.model.kind, NodeKind::primitive);
  EXPECT_EQ(s.model.pointer, "/model");
  EXPECT_EQ(s.model.primitive.kernel, Kernel::wyvill);
  EXPECT_DOUBLE_EQ(s.model.primitive.weight, 1);
  // No texturing: still a valid scene (a mesh can be exported); nothing to texture with.
  EXPECT_EQ(s.texturing.method, Method::single);
  EXPECT_FALSE(s.texturing.support);
  EXPECT_FALSE(s.texturing.texture);
  EXPECT_FALSE(s.texturing.trace_field);
  EXPECT_EQ(s.mesh.resolution, 128);
  EXPECT_FALSE(s.mesh.bounds);
  EXPECT_FALSE(s.camera);
  EXPECT_EQ(s.image.width, 800);
  EXPECT_TRUE(s.lights.empty());
  EXPECT_FALSE(s.animation);
}

TEST(Scene, IntegersWrittenAsFloatsAndSingleCellCounts) {
  const Scene s = parse_scene(
      scene(kPoint, R"("mesh": {"resolution": 1e2}, "image": {"width": 64.0, "height": 32, "samples": 1})"), "x.json");
  EXPECT_EQ(s.mesh.resolution, 100);
  EXPECT_EQ(s.image.width, 64);
  const auto& c = std::get<CheckerPattern>(s.textures.at("t").pattern);
  EXPECT_EQ(c.cells_u, 8);  // defaults
}

namespace {
// The texture of a scene whose one texture is the image file `name` of the scratch folder.
Texture scratch_image_texture(const std::string& name) {
  const fs::path file = scratch() / (name + ".json");
  std::ofstream(file) << R"({"blobtex": 1, "textures": {"t": {"image": ")" + name + R"("}}, "model": )" + kPoint + "}";
  return Texture(load_scene(file).textures.at("t"));
}
}  // namespace

// A complete uncompressed image passes the size check that refuses truncated ones.
TEST(Scene, CompleteUncompressedImageIsAccepted) {
  const Texture t = scratch_image_texture("small.ppm");
  EXPECT_EQ(t.width(), 2);
  EXPECT_EQ(t.level(0).at(0, 0), Color(1, 0, 0));
  EXPECT_EQ(t.level(0).at(1, 0), Color(0, 1, 0));
}

// A top-down BMP (stbi_info gives its height negative) is accepted the right way up. (Found by
// fuzzing; so was a 16-bit PGM, which stb 2.27 overran its buffer on, and whose samples it reads
// byte-swapped: those are refused, see the malformed cases.)
TEST(Scene, TopDownBmpDecodesTheRightWayUp) {
  const Texture bmp = scratch_image_texture("topdown.bmp");
  ASSERT_EQ(bmp.width(), 2);
  ASSERT_EQ(bmp.height(), 2);
  EXPECT_EQ(bmp.level(0).at(0, 0), Color(1, 0, 0));  // row 0 is the top
  EXPECT_EQ(bmp.level(0).at(1, 0), Color(0, 1, 0));
  EXPECT_EQ(bmp.level(0).at(0, 1), Color(0, 0, 1));
  EXPECT_EQ(bmp.level(0).at(1, 1), Color(1, 1, 1));
}

// A label with transparent texels: wrap "border" with a border color, which shows around the
// image and under its alpha, both when the loader decodes it and when a texture reads it again.
TEST(Scene, BorderColorIsTheMatteOfAnImagesAlpha) {
  const unsigned char rgba[] = {255, 0, 0, 255, 0, 255, 0, 0};  // opaque red, transparent green
  ASSERT_TRUE(stbi_write_png((scratch() / "decal.png").c_str(), 2, 1, 4, rgba, 8));
  const auto texture = [](const std::string& keys) {
    std::ofstream(scratch() / "decal.json") << R"({"blobtex": 1, "textures": {"t": {"image": "decal.png", )" + keys +
                                                R"(}}, "model": )" + kPoint + "}";
    return load_scene(scratch() / "decal.json").textures.at("t");
  };
  const TextureSpec spec = texture(R"("wrap": "border", "border": "#3366cc")");
  EXPECT_EQ(spec.wrap, Wrap::border);
  EXPECT_EQ(*spec.border, Color(0x33 / 255.0f, 0x66 / 255.0f, 0xcc / 255.0f));
  const Texture first(spec), again(spec);  // the loader's pixels, then the file read again
  const auto near = [](const Color& a, const Color& b) { return (a - b).cwiseAbs().maxCoeff() < 1e-6f; };
  for (const Texture* t : {&first, &again}) {
    EXPECT_EQ(t->level(0).at(0, 0), Color(1, 0, 0));
    EXPECT_TRUE(near(t->level(0).at(1, 0), *spec.border)) << t->level(0).at(1, 0).transpose();
    EXPECT_TRUE(near(t->sample({-0.5, 0.5}), *spec.border));
  }
  // Under repeat, the border color is the matte alone; without it, alpha is dropped.
  EXPECT_EQ(Texture(texture(R"("border": "#ffffff")")).level(0).at(1, 0), Color(1, 1, 1));
  EXPECT_EQ(Texture(texture(R"("wrap": "repeat")")).level(0).at(1, 0), Color(0, 1, 0));
  // Wrap border without a color: white around, and under the alpha.
  const TextureSpec white = texture(R"("wrap": "border")");
  EXPECT_FALSE(white.border);
  EXPECT_EQ(Texture(white).level(0).at(1, 0), Color(1, 1, 1));
  // An alpha that is dropped (no border to composite it over) is named when the scene loads.
  const auto alpha_warnings = [](const std::string& keys) {
    std::ofstream(scratch() / "decal2.json") << R"({"blobtex": 1, "textures": {"t": {"image": "decal.png", )" + keys +
                                                 R"(}}, "model": )" + kPoint + R"(, "texturing": {"support": )" +
                                                 R"({"sphere": {"center": [0, 0, 0], "radius": 2}}, "texture": "t"}})";
    return texture_alpha_warnings(load_scene(scratch() / "decal2.json"));
  };
  const std::vector<std::string> dropped = alpha_warnings(R"("wrap": "repeat")");
  ASSERT_EQ(dropped.size(), 1u);
  EXPECT_NE(dropped[0].find("decal2.json: /textures/t: " + (scratch() / "decal.png").string() +
                            " has an alpha channel, which is dropped"),
            std::string::npos)
      << dropped[0];
  EXPECT_TRUE(alpha_warnings(R"("wrap": "border")").empty());
  EXPECT_TRUE(alpha_warnings(R"("border": "#000000")").empty());
}

// Texture keys: a key's missing scale, offset or rotation is the texture's own.
TEST(Scene, TextureKeysTakeTheTexturesOwnPlacementWhereTheyAreSilent) {
  const Scene s = parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {}, "scale": 2, "offset": [0.5, 0],
      "rotation": 10, "keys": [{"time": 0}, {"time": 1.5, "offset": [1, 1]}, {"time": 2, "scale": [1, 3], "rotation": 90}]}},
      "model": )" + kPoint + "}", "keys.json");
  const std::vector<TexturePlacementKey>& k = s.textures.at("c").keys;
  ASSERT_EQ(k.size(), 3u);
  EXPECT_EQ(k[0].time, 0);
  EXPECT_EQ(k[0].scale, Vec2(2, 2));
  EXPECT_EQ(k[0].offset, Vec2(0.5, 0));
  EXPECT_EQ(k[0].rotation_degrees, 10);
  EXPECT_EQ(k[1].time, 1.5);
  EXPECT_EQ(k[1].offset, Vec2(1, 1));
  EXPECT_EQ(k[1].scale, Vec2(2, 2));
  EXPECT_EQ(k[2].scale, Vec2(1, 3));
  EXPECT_EQ(k[2].offset, Vec2(0.5, 0));
  EXPECT_EQ(k[2].rotation_degrees, 90);
}

TEST(Scene, TransformBlendAcceptsRepeatsOfTheCommonSupportAndTexture) {
  const std::string support = R"({"sphere": {"center": [0, 0, 0], "radius": 3}})";
  const std::string model = R"({"blend": [)" + kPoint.substr(0, kPoint.size() - 1) + R"(, "support": )" + support +
                            R"(, "texture": "t"}, )" + kPoint + "]}";
  const Scene s = parse_scene(
      scene(model, R"("texturing": {"method": "transform-blend", "support": )" + support + R"(, "texture": "t"})"),
      "tb.json");
  EXPECT_EQ(s.texturing.method, Method::transform_blend);
  EXPECT_EQ(s.texturing.blend, BlendMode::linear);
  EXPECT_EQ(s.texturing.effective_trace_field(), TraceField::composite);
}

TEST(Scene, ColorBlendInheritsFromAncestorsAndDefaultsToOwnField) {
  const std::string model = R"({"blend": [)" + kPoint + "," + kPoint +
                            R"(], "texture": "t", "support": {"sphere": {"center": [0, 0, 0], "radius": 2}}})";
  const Scene s = parse_scene(scene(model, R"("texturing": {"method": "color-blend"})"), "cb.json");
  EXPECT_EQ(s.texturing.method, Method::color_blend);
  EXPECT_FALSE(s.texturing.trace_field);
  EXPECT_EQ(s.texturing.effective_trace_field(), TraceField::own);
  EXPECT_FALSE(s.model.children[0].texture);  // inherited, not copied
}

TEST(Scene, ModelAtTheDepthLimitLoads) {
  const int depth = SceneLimits::max_depth;
  const std::string model = repeat(R"({"blend": [)", depth - 1) + kPoint + repeat("]}", depth - 1);
  const Scene s = parse_scene(scene(model), "deep_ok.json");
  const Node* n = &s.model;
  int levels = 1;
  while (!n->children.empty()) n = &n->children[0], ++levels;
  EXPECT_EQ(levels, depth);
  EXPECT_EQ(n->pointer, "/model" + repeat("/blend/0", depth - 1));
}

// ---------------------------------------------------------------- malformed scenes

struct BadCase {
  std::string label;
  std::string text;
  std::string where;    // "/pointer" (→ "file: /pointer: ") or ":line:column:" (→ "file:line:column:")
  std::string message;  // a part of the message after the pointer
};

std::ostream& operator<<(std::ostream& os, const BadCase& c) { return os << c.label; }

class Malformed : public ::testing::TestWithParam<BadCase> {};

TEST_P(Malformed, IsRefusedWithItsPointer) {
  const BadCase& c = GetParam();
  const fs::path file = scratch() / "bad.json";
  const std::string expected = file.string() + (c.where[0] == '/' ? ": " + c.where + ": " : c.where);
  try {
    parse_scene(c.text, file);
    FAIL() << "accepted: " << c.text.substr(0, 300);
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(expected), std::string::npos) << what.substr(0, 500) << "\nexpected: " << expected;
    EXPECT_NE(what.find(c.message), std::string::npos) << what << "\nexpected message part: " << c.message;
    EXPECT_EQ(what.find('\n'), std::string::npos) << "more than one line: " << what;
    EXPECT_EQ(what.rfind(file.string(), 0), 0u) << "does not start with the file name: " << what;
  }
}

namespace {

std::string point_with(const std::string& body_extra, const std::string& node_extra = "") {
  return R"({"point": {"center": [0, 0, 0], "radius": 1)" + body_extra + "}" + node_extra + "}";
}
std::string single(const std::string& support) {
  return R"("texturing": {"method": "single", "texture": "t", "support": )" + support + "}";
}
std::string with_texture(const std::string& texture) {
  return R"({"blobtex": 1, "textures": {"t": )" + texture + R"(}, "model": )" + kPoint + "}";
}
const std::string kSphere = R"({"sphere": {"center": [0, 0, 0], "radius": 2}})";

std::vector<BadCase> bad_cases() {
  return {
      {"SyntaxError", "{\n  \"blobtex\": 1,\n  \"model\": {\"point\": {\"center\": [0,0,0] \"radius\": 1}}\n}", ":3:41: ",
       "syntax error: "},
      {"UnterminatedComment", "{\"blobtex\": 1 /* never closed", ":1:", "syntax error: "},
      {"EmptyFile", "", ":1:1: ", "syntax error: "},
      {"NotAnObject", "[1, 2]", "/", "must be an object"},
      {"WrongType", scene(R"({"point": {"center": [0, 0, 0], "radius": "1"}})"), "/model/point/radius",
       "must be a positive number, got \"1\""},
      {"VectorTooShort", scene(R"({"point": {"center": [0, 0], "radius": 1}})"), "/model/point/center",
       "must be an array of 3 numbers"},
      {"VectorComponent", scene(R"({"point": {"center": [0, null, 0], "radius": 1}})"), "/model/point/center/1",
       "must be a number, got null"},
      {"UnknownKey", scene(R"({"point": {"center": [0, 0, 0], "radus": 1}})"), "/model/point/radus",
       "unknown key (did you mean \"radius\"?)"},
      {"UnknownTopLevelKey", scene(kPoint, R"("camra": {})"), "/camra", "did you mean \"camera\""},
      {"DuplicateKey", scene(R"({"point": {"center": [0, 0, 0], "radius": 1, "radius": 2}})"), "/model/point/radius",
       "duplicate key \"radius\""},
      {"MissingKey", scene(R"({"point": {"center": [0, 0, 0]}})"), "/model/point", "missing required key \"radius\""},
      {"NegativeRadius", scene(R"({"point": {"center": [0, 0, 0], "radius": -1}})"), "/model/point/radius",
       "must be a positive number, got -1"},
      {"InfiniteNumber", scene(R"({"point": {"center": [0, 0, 0], "radius": 1e999}})"), "/model/point/radius",
       "must be a finite number"},
      {"InfiniteInArray", scene(R"({"point": {"center": [0, -1e999, 0], "radius": 1}})"), "/model/point/center/1",
       "must be a finite number"},
      {"MissingImage", with_texture(R"({"image": "no_such_file.png"})"), "/textures/t/image", "image file not found"},
      {"GarbageImage", with_texture(R"({"image": "garbage.png"})"), "/textures/t/image", "cannot decode image file"},
      {"TruncatedImage", with_texture(R"({"image": "truncated.png"})"), "/textures/t/image",
       "cannot decode image file"},
      {"HugeImage", with_texture(R"({"image": "huge.png"})"), "/textures/t/image", "20000×1 pixels"},
      {"TruncatedPpm", with_texture(R"({"image": "short.ppm"})"), "/textures/t/image",
       "is truncated: its header claims 16384×16384 pixels, at least 805306368 bytes, and the file has 19"},
      {"TruncatedBmp", with_texture(R"({"image": "short.bmp"})"), "/textures/t/image",
       "is truncated: its header claims 4096×4096 pixels, at least 50331648 bytes, and the file has 54"},
      {"SixteenBitPgm", with_texture(R"({"image": "grey16.pgm"})"), "/textures/t/image",
       "is a 16-bit PNM (maxval above 255)"},
      {"TruncatedTga", with_texture(R"({"image": "short.tga"})"), "/textures/t/image",
       "is truncated: its header claims 16384×16384 pixels, at least 805306386 bytes, and the file has 28"},
      {"TruncatedPsd", with_texture(R"({"image": "short.psd"})"), "/textures/t/image",
       "is truncated: its header claims 16384×16384 pixels, at least 98304 bytes, and the file has 26"},
      {"ImageIsAFolder", with_texture(R"({"image": "."})"), "/textures/t/image", "not a regular file"},
      {"RicciNTooSmall", scene(R"({"ricci": {"n": 0.01, "children": [)" + kPoint + "]}}"), "/model/ricci/n",
       "must be at least 0.05, got 0.01"},
      {"AnimationSpanOverflows", scene(kPoint, R"("animation": {"start": -1e308, "end": 1e308, "frames": 3})"),
       "/animation/end", "must be a finite number"},
      {"FpsTooSmall", scene(kPoint, R"("animation": {"fps": 1e-40})"), "/animation/fps",
       "must be a frame rate from 0.001 to 1000, got 1e-40"},
      {"FpsTooLarge", scene(kPoint, R"("animation": {"fps": 1e50})"), "/animation/fps", "from 0.001 to 1000"},
      {"TinyDirection", scene(kPoint, R"("lights": [{"direction": [0, 0, 1e-13]}])"), "/lights/0/direction",
       "must be a non-zero vector (of length at least 1e-12)"},
      {"EmptyModel", scene("{}"), "/model", "a node needs one of"},
      {"ModelMissing", R"({"blobtex": 1})", "/", "missing required key \"model\""},
      {"BlendWithoutChildren", scene(R"({"blend": []})"), "/model/blend", "at least 1 element"},
      {"DifferenceWithoutChildren", scene(R"({"difference": []})"), "/model/difference", "at least 1 element"},
      {"RicciZeroN", scene(R"({"ricci": {"n": 0, "children": [)" + kPoint + "]}}"), "/model/ricci/n",
       "must be a positive number"},
      {"TwoKinds", scene(R"({"point": {"center": [0, 0, 0], "radius": 1}, "segment": {}})"), "/model/segment",
       "cannot be combined with \"point\""},
      {"KernelOnOperator", scene(R"({"blend": [)" + kPoint + R"(], "kernel": "wyvill"})"), "/model/kernel",
       "only primitives"},
      {"ZeroAxis",
       scene(kPoint, single(R"({"cylinder": {"center": [0, 0, 0], "axis": [0, 0, 0], "radius": 2, "height": 3}})")),
       "/texturing/support/cylinder/axis", "must be a non-zero vector"},
      {"ZeroNormal", scene(R"({"ring": {"center": [0, 0, 0], "normal": [0, 0, 0], "major": 1, "radius": 0.2}})"),
       "/model/ring/normal", "must be a non-zero vector"},
      {"ZeroTorusAxis",
       scene(kPoint, single(R"({"torus": {"center": [0, 0, 0], "axis": [0, 0, 0], "major": 2, "minor": 1}})")),
       "/texturing/support/torus/axis", "must be a non-zero vector"},
      {"TorusTubeReachesItsAxis",
       scene(kPoint, single(R"({"torus": {"center": [0, 0, 0], "axis": [0, 0, 1], "major": 1, "minor": 1}})")),
       "/texturing/support/torus/minor", "must be less than \"major\" (1), got 1"},
      {"CapsuleOfNoLength",
       scene(kPoint, single(R"({"capsule": {"a": [1, 2, 3], "b": [1, 2, 3], "radius": 1}})")),
       "/texturing/support/capsule/b", "must differ from \"a\""},
      {"CapsuleRadiusZero", scene(kPoint, single(R"({"capsule": {"a": [0, 0, 0], "b": [1, 0, 0], "radius": 0}})")),
       "/texturing/support/capsule/radius", "must be a positive number, got 0"},
      {"CapsuleWithoutB", scene(kPoint, single(R"({"capsule": {"a": [0, 0, 0], "radius": 1}})")),
       "/texturing/support/capsule", "missing required key \"b\""},
      {"CapsuleUnknownKey", scene(kPoint, single(R"({"capsule": {"a": [0, 0, 0], "b": [1, 0, 0], "radius": 1, "height": 2}})")),
       "/texturing/support/capsule/height", "unknown key"},
      {"CapsuleFarAway", scene(kPoint, single(R"({"capsule": {"a": [0, 0, 0], "b": [2e12, 0, 0], "radius": 1}})")),
       "/texturing/support", "this support reaches 2e+12 scene units"},
      {"SupportJustPastTheLimit", scene(kPoint, single(R"({"sphere": {"center": [1e12, 0, 0], "radius": 2}})")),
       "/texturing/support", "reaches more than 1e+12 scene units"},
      {"TorusWithoutMinor", scene(kPoint, single(R"({"torus": {"center": [0, 0, 0], "axis": [0, 0, 1], "major": 1}})")),
       "/texturing/support/torus", "missing required key \"minor\""},
      {"ZeroPlaneNormal", scene(kPoint, single(R"({"plane": {"point": [0, 0, 0], "normal": [0, 0, 0], "extent": 1}})")),
       "/texturing/support/plane/normal", "must be a non-zero vector"},
      {"UAxisParallel",
       scene(kPoint, single(R"({"plane": {"point": [0, 0, 0], "normal": [0, 0, 1], "u_axis": [0, 0, -2], "extent": 1}})")),
       "/texturing/support/plane/u_axis", "must not be parallel to the normal"},
      {"RingMajorZero", scene(R"({"ring": {"center": [0, 0, 0], "normal": [0, 0, 1], "major": 0, "radius": 0.2}})"),
       "/model/ring/major", "must be a positive number, got 0"},
      {"TaperRadiusZero", scene(R"({"segment": {"a": [0, 0, 0], "b": [1, 0, 0], "radius": 1, "radius_b": 0}})"),
       "/model/segment/radius_b", "must be a positive number"},
      {"PolylineOnePoint", scene(R"({"polyline": {"points": [[0, 0, 0]], "radii": 1}})"), "/model/polyline/points",
       "at least 2 elements"},
      {"PolylineRadiiMismatch", scene(R"({"polyline": {"points": [[0, 0, 0], [1, 0, 0]], "radii": [1]}})"),
       "/model/polyline/radii", "one radius per point (2), got 1"},
      {"ZeroScaleComponent", scene(point_with("", R"(, "transform": {"scale": [1, 0, 1]})")), "/model/transform/scale/1",
       "must be non-zero"},
      {"SingularScale", scene(point_with("", R"(, "transform": {"scale": 1e-5})")), "/model/transform/scale",
       "singular transform"},
      {"SingularMatrix",
       scene(point_with("", R"(, "transform": {"matrix": [[1, 0, 0, 0], [2, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]})")),
       "/model/transform/matrix", "singular transform"},
      {"MatrixNot4x4", scene(point_with("", R"(, "transform": {"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]})")),
       "/model/transform/matrix", "4×4"},
      {"MatrixLastRow",
       scene(point_with("", R"(, "transform": {"matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]})")),
       "/model/transform/matrix/3", "[0, 0, 0, 1]"},
      {"MatrixWithTranslate",
       scene(point_with("",
                        R"(, "transform": {"translate": [1, 0, 0], "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]})")),
       "/model/transform/matrix", "cannot be combined with \"translate\""},
      {"RotateAndQuaternion",
       scene(point_with("", R"(, "transform": {"rotate": {"axis": [0, 0, 1], "degrees": 9}, "quaternion": [1, 0, 0, 0]})")),
       "/model/transform/quaternion", "cannot be combined with \"rotate\""},
      {"ZeroQuaternion", scene(point_with("", R"(, "transform": {"quaternion": [0, 0, 0, 0]})")),
       "/model/transform/quaternion", "non-zero quaternion"},
      {"TransformAndKeys", scene(point_with("", R"(, "transform": {}, "keys": [{"time": 0}])")), "/model/keys",
       "cannot be combined with \"transform\""},
      {"KeyTimesNotIncreasing",
       scene(point_with("", R"(, "keys": [{"time": 0}, {"time": 1}, {"time": 1, "translate": [1, 0, 0]}])")),
       "/model/keys/2/time", "strictly increasing, got 1 after 1"},
      {"KeyedWeightNegative", scene(point_with("", R"(, "keys": [{"time": 0, "weight": 0}, {"time": 1, "weight": -1}])")),
       "/model/keys/1/weight", "non-negative"},
      {"KeyedWeightBeyondLimit", scene(point_with("", R"(, "keys": [{"time": 0, "weight": 1e13}])")),
       "/model/keys/0/weight", "must be at most 1e+12, got 1e+13"},
      {"KeyedWeightOnAnOperator",
       scene(R"({"blend": [)" + kPoint + R"(], "keys": [{"time": 0, "weight": 0}]})"), "/model/keys/0/weight",
       "unknown key"},
      {"KeyWithoutTime", scene(point_with("", R"(, "keys": [{"translate": [1, 0, 0]}])")), "/model/keys/0",
       "missing required key \"time\""},
      {"MatrixInKeys",
       scene(point_with("", R"(, "keys": [{"time": 0, "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}])")),
       "/model/keys/0/matrix", "cannot be keyed"},
      {"UnknownTexture", scene(point_with("", R"(, "texture": "tt")")), "/model/texture",
       "undefined texture \"tt\" (did you mean \"t\"?)"},
      {"UnknownTexturingTexture", scene(kPoint, R"("texturing": {"texture": "nope", "support": )" + kSphere + "}"),
       "/texturing/texture", "undefined texture \"nope\""},
      {"BadVersion", R"({"blobtex": 2, "model": )" + kPoint + "}", "/blobtex", "unsupported format version 2"},
      {"VersionAsString", R"({"blobtex": "1", "model": )" + kPoint + "}", "/blobtex", "format version 1"},
      {"MissingVersion", R"({"model": )" + kPoint + "}", "/", "missing required key \"blobtex\""},
      {"ResolutionTooLarge", scene(kPoint, R"("mesh": {"resolution": 5000})"), "/mesh/resolution",
       "from 1 to 4096, got 5000"},
      {"ResolutionNotInteger", scene(kPoint, R"("mesh": {"resolution": 64.5})"), "/mesh/resolution",
       "must be an integer, got 64.5"},
      {"ResolutionHuge", scene(kPoint, R"("mesh": {"resolution": 99999999999999999999})"), "/mesh/resolution",
       "from 1 to 4096"},
      {"BoundsInverted", scene(kPoint, R"("mesh": {"bounds": {"min": [0, 0, 0], "max": [1, 0, 1]}})"), "/mesh/bounds",
       "below \"max\""},
      {"ImageTooWide", scene(kPoint, R"("image": {"width": 20000})"), "/image/width", "from 1 to 16384"},
      {"ImageTooManySamples", scene(kPoint, R"("image": {"width": 16384, "height": 16384, "samples": 8})"), "/image",
       "width × height × samples"},
      {"SamplesZero", scene(kPoint, R"("image": {"samples": 0})"), "/image/samples", "from 1 to 256"},
      {"AmbientAboveOne", scene(kPoint, R"("image": {"ambient": 1.5})"), "/image/ambient", "from 0 to 1"},
      {"ShadowsNotBool", scene(kPoint, R"("image": {"shadows": 1})"), "/image/shadows", "true or false"},
      {"BadColor", with_texture(R"({"checker": {"colors": ["#ffffff", "#ff00"]}})"), "/textures/t/checker/colors/1",
       "must be a color \"#rrggbb\", got \"#ff00\""},
      {"BadBackground", scene(kPoint, R"("image": {"background": "red"})"), "/image/background", "#rrggbb"},
      {"CheckerCellsZero", with_texture(R"({"checker": {"cells": [0, 4]}})"), "/textures/t/checker/cells/0",
       "from 1 to 4096"},
      {"CheckerCellsFraction", with_texture(R"({"checker": {"cells": 2.5}})"), "/textures/t/checker/cells",
       "must be an integer"},
      {"BadWrap", with_texture(R"({"checker": {}, "wrap": "repaet"})"), "/textures/t/wrap",
       "must be one of \"repeat\", \"clamp\", \"mirror\", \"border\", got \"repaet\" (did you mean \"repeat\"?)"},
      {"BorderShowingNowhere", with_texture(R"({"checker": {}, "border": "#ffffff"})"), "/textures/t/border",
       "the border color shows around the texture under \"wrap\": \"border\", and under an image's transparent "
       "texels; this texture has no image and wraps by \"repeat\": add \"wrap\": \"border\", or remove \"border\""},
      {"BorderOfAnOpaqueImage",
       with_texture(R"({"image": ")" + (kSource / "scenes/textures/label.png").string() + R"(", "wrap": "clamp", "border": "#ffffff"})"),
       "/textures/t/border", "this texture has an image without alpha and wraps by \"clamp\""},
      {"WrapOfOneAxis", with_texture(R"({"checker": {}, "wrap": ["repeat"]})"), "/textures/t/wrap",
       "must be a wrap mode or an array of 2 (along u, along v)"},
      {"WrapPerAxisMisspelt", with_texture(R"({"checker": {}, "wrap": ["repeat", "boarder"]})"), "/textures/t/wrap/1",
       "did you mean \"border\"?"},
      {"BorderNotAColor", with_texture(R"({"checker": {}, "wrap": "border", "border": [1, 1, 1]})"), "/textures/t/border",
       "#rrggbb"},
      {"TextureScaleZero", with_texture(R"({"checker": {}, "scale": [0, 1]})"), "/textures/t/scale/0", "non-zero"},
      {"TextureWithoutPattern", with_texture(R"({"wrap": "clamp"})"), "/textures/t", "needs one of"},
      {"TextureKeysEmpty", with_texture(R"({"checker": {}, "keys": []})"), "/textures/t/keys", "at least 1"},
      {"TextureKeyWithoutTime", with_texture(R"({"checker": {}, "keys": [{"offset": [1, 0]}]})"), "/textures/t/keys/0",
       "needs a \"time\""},
      {"TextureKeyTimesNotIncreasing",
       with_texture(R"({"checker": {}, "keys": [{"time": 1}, {"time": 1, "rotation": 5}]})"), "/textures/t/keys/1/time",
       "strictly increasing, got 1 after 1"},
      {"TextureKeyScaleZero", with_texture(R"({"checker": {}, "keys": [{"time": 0, "scale": [1, 0]}]})"),
       "/textures/t/keys/0/scale/1", "non-zero"},
      {"TextureKeyScaleChangesSign", with_texture(R"({"checker": {}, "keys": [{"time": 0, "scale": 1}, {"time": 1, "scale": [1, -1]}]})"),
       "/textures/t/keys/1/scale", "changes sign from the previous key (1 to -1), so it would pass through 0"},
      {"TextureKeyUnknownKey", with_texture(R"({"checker": {}, "keys": [{"time": 0, "ofset": [1, 0]}]})"),
       "/textures/t/keys/0/ofset", "offset"},
      {"SkinGapTooWide", with_texture(R"({"skin": {"gap": 0.6}})"), "/textures/t/skin/gap",
       "must be a number from 0 to 0.5, got 0.6"},
      {"SkinJitterNegative", with_texture(R"({"skin": {"jitter": -0.1}})"), "/textures/t/skin/jitter",
       "must be a number from 0 to 1, got -0.1"},
      {"SkinSeedNegative", with_texture(R"({"skin": {"seed": -1}})"), "/textures/t/skin/seed",
       "must be an integer from 0 to 4294967295, got -1"},
      {"SkinCellsZero", with_texture(R"({"skin": {"cells": [8, 0]}})"), "/textures/t/skin/cells/1", "from 1 to 4096"},
      {"SkinOneColor", with_texture(R"({"skin": {"colors": ["#ffffff"]}})"), "/textures/t/skin/colors",
       "an array of 2 colors"},
      {"SkinUnknownKey", with_texture(R"({"skin": {"gaps": 0.1}})"), "/textures/t/skin/gaps", "gap"},
      {"SkinWithChecker", with_texture(R"({"checker": {}, "skin": {}})"), "/textures/t/skin",
       "cannot be combined with \"checker\""},
      {"EscapedTextureName", R"({"blobtex": 1, "textures": {"a/b~c": {"uvgrid": {}, "wrap": 3}}, "model": )" + kPoint + "}",
       "/textures/a~1b~0c/wrap", "must be one of"},
      {"BadKernel", scene(point_with("", R"(, "kernel": "wyvil")")), "/model/kernel",
       "must be one of \"wyvill\", \"metaball\", \"blinn\", got \"wyvil\" (did you mean \"wyvill\"?)"},
      {"BadMethod", scene(kPoint, R"("texturing": {"method": "colour-blend"})"), "/texturing/method",
       "\"single\", \"color-blend\", \"transform-blend\", \"projection\", \"solid\""},
      {"BadMotion", scene(kPoint, R"("texturing": {"method": "color-blend", "motion": "magnetic"})"),
       "/texturing/motion", "\"kinematic\", \"dynamic\", \"electric\""},
      {"BadIntegrator", scene(kPoint, R"("texturing": {"method": "color-blend", "integrator": "rk5"})"),
       "/texturing/integrator", "\"euler\", \"rk4\", \"rk45\""},
      {"BadCrossing", scene(kPoint, R"("texturing": {"method": "color-blend", "crossing": "bisect"})"),
       "/texturing/crossing", "\"continuous\", \"reintegrate\""},
      {"ToleranceBelowRounding", scene(kPoint, R"("texturing": {"method": "color-blend", "tolerance": 1e-300})"),
       "/texturing/tolerance", "must be at least 1e-15, got 1e-300"},
      {"StepZero", scene(kPoint, R"("texturing": {"method": "color-blend", "step": 0})"), "/texturing/step",
       "positive"},
      {"MaxStepsTooLarge", scene(kPoint, R"("texturing": {"method": "color-blend", "max_steps": 1e9})"),
       "/texturing/max_steps", "from 1 to 100000000"},
      {"ViscosityNegative", scene(kPoint, R"("texturing": {"method": "color-blend", "viscosity": -1})"),
       "/texturing/viscosity", "non-negative"},
      {"EpsilonOne", scene(kPoint, R"("texturing": {"method": "color-blend", "epsilon": 1})"), "/texturing/epsilon",
       "between 0 and 1"},
      {"SingleWithoutSupport", scene(kPoint, R"("texturing": {"texture": "t"})"), "/texturing",
       "method \"single\" needs a \"support\""},
      {"SingleWithoutSupportWhereThePrimitivesCarryTheirOwn",
       scene(point_with("", R"(, "texture": "t", "support": {"sphere": {"center": [0, 0, 0], "radius": 0.5}})"),
             R"("texturing": {"method": "single"})"),
       "/texturing",
       "method \"single\" needs a \"support\" here (the primitives carry their own supports: did you mean "
       "\"method\": \"color-blend\"?)"},
      {"FollowTypo",
       scene(point_with("", R"(, "name": "ball")"),
             R"("texturing": {"texture": "t", "follow": "bal", "support": )" + kSphere + "}"),
       "/texturing/follow", "no node is named \"bal\" (did you mean \"ball\"?)"},
      {"FollowAmbiguous",
       scene(R"({"name": "ball", "blend": [)" + point_with("", R"(, "name": "ball")") + "]}",
             R"("texturing": {"texture": "t", "follow": "ball", "support": )" + kSphere + "}"),
       "/texturing/follow",
       "2 nodes are named \"ball\" (/model, /model/blend/0): give the one to follow a name of its own"},
      {"FollowWithoutNames", scene(kPoint, R"("texturing": {"texture": "t", "follow": "ball", "support": )" + kSphere + "}"),
       "/texturing/follow", "no node is named \"ball\" (no node of the model has a \"name\")"},
      {"RicciList", scene(R"({"ricci": [)" + kPoint + "]}"), "/model/ricci",
       "must be an object {\"n\": …, \"children\": [...]} (n, the exponent, defaults to 2), got ["},
      {"ProjectionWithoutTexture", scene(kPoint, R"("texturing": {"method": "projection", "support": )" + kSphere + "}"),
       "/texturing", "needs a \"texture\""},
      {"SupportWithoutShape", scene(kPoint, single(R"({"transform": {}})")), "/texturing/support",
       "a support needs one of \"sphere\", \"cylinder\", \"plane\", \"torus\", \"capsule\""},
      {"TransformBlendOwnSupport",
       scene(R"({"blend": [)" + kPoint + ", " + point_with("", R"(, "support": {"sphere": {"center": [0, 0, 0], "radius": 5}})") +
                 "]}",
             R"("texturing": {"method": "transform-blend", "texture": "t", "support": )" + kSphere + "}"),
       "/model/blend/1/support", "transform-blend needs one common support and texture"},
      {"TransformBlendOwnTexture",
       R"({"blobtex": 1, "textures": {"t": {"checker": {}}, "u": {"uvgrid": {}}}, "model": {"blend": [)" + kPoint +
           ", " + point_with("", R"(, "texture": "u")") +
           R"(]}, "texturing": {"method": "transform-blend", "texture": "t", "support": )" + kSphere + "}}",
       "/model/blend/1/texture", "/model/blend/1 has its own"},
      {"ColorBlendPrimitiveWithoutTexture",
       scene(R"({"blend": [)" + point_with("", R"(, "texture": "t")") + ", " + kPoint + "]}",
             R"("texturing": {"method": "color-blend", "support": )" + kSphere + "}"),
       "/model/blend/1", "color-blend needs a texture for every primitive"},
      {"ColorBlendPrimitiveWithoutSupport",
       scene(R"({"blend": [)" + kPoint + "]}", R"("texturing": {"method": "color-blend", "texture": "t"})"),
       "/model/blend/0", "color-blend needs a support for every primitive"},
      {"CameraEyeIsTarget", scene(kPoint, R"("camera": {"eye": [1, 1, 1], "target": [1, 1, 1]})"), "/camera",
       "must differ"},
      {"CameraUpParallel", scene(kPoint, R"("camera": {"eye": [0, 0, 5], "target": [0, 0, 0]})"), "/camera",
       "parallel to the view direction"},
      {"CameraFov180", scene(kPoint, R"("camera": {"eye": [0, -5, 0], "target": [0, 0, 0], "fov": 180})"),
       "/camera/fov", "between 0 and 180"},
      {"LightDirectionZero", scene(kPoint, R"("lights": [{"direction": [0, 0, 0]}])"), "/lights/0/direction",
       "non-zero"},
      {"LightIntensityNegative", scene(kPoint, R"("lights": [{"direction": [0, 0, -1], "intensity": -0.5}])"),
       "/lights/0/intensity", "non-negative"},
      {"FramesZero", scene(kPoint, R"("animation": {"frames": 0})"), "/animation/frames", "from 1 to 100000"},
      {"EndBeforeStart", scene(kPoint, R"("animation": {"start": 2, "end": 1})"), "/animation/end",
       "must not be before \"start\""},
      {"FpsZero", scene(kPoint, R"("animation": {"fps": 0})"), "/animation/fps", "positive"},
      {"IsoZero", scene(kPoint, R"("iso": 0)"), "/iso", "must be a positive number, got 0"},
      {"RefineNegative", scene(kPoint, R"("mesh": {"refine": -1})"), "/mesh/refine", "from 0 to 8"},
      {"RefineTooDeep", scene(kPoint, R"("mesh": {"refine": 9})"), "/mesh/refine", "from 0 to 8"},
      {"CreasesNotABoolean", scene(kPoint, R"("mesh": {"creases": 1})"), "/mesh/creases", "must be true or false"},
      {"WeightNegative", scene(point_with("", R"(, "weight": -2)")), "/model/weight", "positive"},
      {"DeepNesting100000", "{\"blobtex\": 1, \"model\": " + repeat("[", 100000) + repeat("]", 100000) + "}", ":1:",
       "nested deeper than"},
      // Beyond SceneLimits::max_extent squared lengths and float outputs overflow (inf, NaN).
      {"PrimitiveBeyondExtent", scene(R"({"blend": [)" + kPoint + R"(, {"point": {"center": [1e40, 0, 0], "radius": 1}}]})"),
       "/model/blend/1", "this primitive reaches 1e+40 scene units from the origin"},
      {"RadiusBeyondExtent", scene(R"({"point": {"center": [0, 0, 0], "radius": 1e100}})"), "/model",
       "reaches 1e+100 scene units"},
      {"AncestorScaleBeyondExtent",
       scene(R"({"blend": [{"blend": [)" + kPoint + R"(], "transform": {"scale": 1e200}}], "transform": {"scale": 1e200}})"),
       "/model/blend/0/blend/0", "reaches an overflowing number of scene units"},
      {"BlinnReachBeyondExtent", scene(point_with("", R"(, "kernel": "blinn", "blobbiness": 1e-30)")), "/model",
       "reaches 3.71692e+15 scene units"},
      {"KeyedTranslateBeyondExtent",
       scene(point_with("", R"(, "keys": [{"time": 0}, {"time": 1, "translate": [0, 0, 1e300]}])")), "/model",
       "this primitive reaches 1e+300"},
      {"SupportBeyondExtent", scene(kPoint, single(R"({"sphere": {"center": [0, 0, 0], "radius": 1e300}})")),
       "/texturing/support", "this support reaches 1e+300"},
      {"SupportScaleBeyondExtent",
       scene(kPoint, single(R"({"plane": {"point": [0, 0, 0], "normal": [0, 0, 1], "extent": 1}, "transform": {"scale": 1e300}})")),
       "/texturing/support", "this support reaches 1e+300"},
      {"NodeSupportBeyondExtent",
       scene(point_with("", R"(, "support": {"sphere": {"center": [0, 0, 0], "radius": 20}}, "transform": {"scale": 1e11})")),
       "/model/support", "this support reaches 2e+12"},
      {"MeshBoundsBeyondExtent", scene(kPoint, R"("mesh": {"bounds": {"min": [-1e300, -1, -1], "max": [1, 1, 1]}})"),
       "/mesh/bounds/min", "must lie within 1e+12 of the origin"},
      {"CameraBeyondExtent", scene(kPoint, R"("camera": {"eye": [0, -1e300, 0], "target": [0, 0, 0]})"), "/camera/eye",
       "must lie within 1e+12 of the origin"},
      // (u,v) are exported as floats: their divisors and placement are bounded too.
      {"TextureScaleBeyondExtent", with_texture(R"({"checker": {}, "scale": [1, 1e300]})"), "/textures/t/scale",
       "must be at most 1e+12 in magnitude"},
      {"TextureOffsetBeyondExtent", with_texture(R"({"checker": {}, "offset": [-1e13, 0]})"), "/textures/t/offset",
       "must be at most 1e+12 in magnitude"},
      {"CylinderHeightTiny",
       scene(kPoint, single(R"({"cylinder": {"center": [0, 0, 0], "axis": [0, 0, 1], "radius": 2, "height": 1e-300}})")),
       "/texturing/support/cylinder/height", "must be at least 1e-12"},
      {"PlaneExtentTiny",
       scene(kPoint, single(R"({"plane": {"point": [0, 0, 0], "normal": [0, 0, 1], "extent": [1, 1e-13]}})")),
       "/texturing/support/plane/extent/1", "must be at least 1e-12"},
      // The gradient scales with the weight (found by fuzzing: 1e200 lost every particle, exit 0).
      {"WeightBeyondLimit", scene(point_with("", R"(, "weight": 1e200)")), "/model/weight", "must be at most 1e+12, got 1e+200"},
      // solid divides coordinates by the support's size (found by fuzzing: inf in an .obj's vt).
      {"SolidSupportTiny",
       scene(kPoint, R"("texturing": {"method": "solid", "texture": "t", "support": {"sphere": {"center": [0, 0, 0], "radius": 1e-300}}})"),
       "/texturing/support", "method \"solid\" divides coordinates by this support's size, 1e-300: it must be at least 1e-12"},
      // Scales are interpolated linearly: a sign change passes through a singular transform.
      {"KeyedScaleThroughZero",
       scene(point_with("", R"(, "keys": [{"time": 0, "scale": 1}, {"time": 1, "scale": [1, -1, 1]}])")),
       "/model/keys/1/scale", "changes sign from the previous key (1 to -1)"},
      {"KeyedScaleThroughZeroByDefault",
       scene(kPoint, single(R"({"sphere": {"center": [0, 0, 0], "radius": 2}, "keys": [{"time": 0, "scale": -1}, {"time": 1}]})")),
       "/texturing/support/keys/1", "changes sign"},
      {"ModelDeeperThanLimit",
       scene(repeat(R"({"blend": [)", SceneLimits::max_depth) + kPoint + repeat("]}", SceneLimits::max_depth)),
       "/model" + repeat("/blend/0", SceneLimits::max_depth), "nested deeper than 256 levels"},
  };
}

}  // namespace

INSTANTIATE_TEST_SUITE_P(Scene, Malformed, ::testing::ValuesIn(bad_cases()),
                         [](const ::testing::TestParamInfo<BadCase>& info) { return info.param.label; });

TEST(Scene, BracketsInStringsAndCommentsDoNotCountAsNesting) {
  const std::string many = repeat("[{", 2000);
  const std::string text = "// " + many + "\n/* " + many + " */\n" +
                           scene(R"({"name": ")" + many + R"(", "point": {"center": [0, 0, 0], "radius": 1}})");
  const Scene s = parse_scene(text, "brackets.json");
  EXPECT_EQ(s.model.name, many);
}

TEST(Scene, ExactMessageOfANegativeRadius) {
  const std::string text = scene(R"({"blend": [)" + kPoint + R"(, {"point": {"center": [0, 0, 0], "radius": -1}}]})");
  try {
    parse_scene(text, "arm.json");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "arm.json: /model/blend/1/point/radius: must be a positive number, got -1");
  }
}

TEST(Scene, SyntaxErrorPositionCountsCharacters) {
  // "é" is two bytes of UTF-8 but one column.
  try {
    parse_scene("{\"blobtex\": 1, \"é\": x}", "u.json");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("u.json:1:21: syntax error: ", 0), 0u) << e.what();
  }
}

TEST(Scene, LoadSceneReportsUnreadableFiles) {
  try {
    load_scene(scratch() / "missing.json");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), (scratch() / "missing.json").string() + ": cannot open: No such file or directory");
  }
  EXPECT_THROW(load_scene(scratch()), InputError);
  // A device would be read forever (/dev/zero); a FIFO would block.
  try {
    load_scene("/dev/zero");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), "/dev/zero: not a regular file");
  }
}

// The parser would take a NUL byte for the end of the text and ignore what follows.
TEST(Scene, ANulByteIsASyntaxErrorAtItsPlace) {
  const std::string text = std::string(R"({"blobtex": 1, "model": {"point": {"center": [0, 0, 0], "radius": 1}}})") + '\0' + " {{{";
  try {
    parse_scene(text, "nul.json");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), "nul.json:1:71: syntax error: a NUL byte (JSON text has none)");
  }
}

// ---------------------------------------------------------------- bundled scenes

TEST(Scene, EveryBundledSceneLoads) {
  int count = 0;
  bool demo = false;
  for (const auto& entry : fs::recursive_directory_iterator(kSource / "scenes")) {
    if (entry.path().extension() != ".json") continue;
    SCOPED_TRACE(entry.path().string());
    Scene s;
    EXPECT_NO_THROW(s = load_scene(entry.path()));
    EXPECT_FALSE(primitives_depth_first(s.model).empty());
    demo = demo || entry.path().filename() == "demo.json";
    ++count;
  }
  EXPECT_TRUE(demo);
  EXPECT_GE(count, 14);
}

TEST(Scene, DemoIsASingleTexturingOfABlendWithAnEnclosingSphere) {
  const Scene s = load_scene(kSource / "scenes/demo.json");
  EXPECT_EQ(s.model.kind, NodeKind::blend);
  EXPECT_EQ(primitives_depth_first(s.model).size(), 4u);
  EXPECT_EQ(s.texturing.method, Method::single);
  ASSERT_TRUE(s.texturing.support);
  EXPECT_TRUE(std::holds_alternative<SphereShape>(s.texturing.support->shape));
  ASSERT_TRUE(s.texturing.texture);
  EXPECT_TRUE(std::holds_alternative<CheckerPattern>(s.textures.at(*s.texturing.texture).pattern));
  EXPECT_TRUE(s.camera);
  EXPECT_FALSE(s.lights.empty());
}

// `blobtex figures -o DIR`: the paper's figures 2–11 from scenes/paper/ (stills, strips, GIFs).
#include "commands.hpp"

#include "blobtex/animation.hpp"
#include "blobtex/blending.hpp"
#include "blobtex/pipeline.hpp"

#include <cmath>
#include <iostream>
#include <numbers>
#include <set>
#include <span>
#include <sstream>

namespace blobtex::cli {
namespace fs = std::filesystem;

namespace {

constexpr int kTileW = 156, kTileH = 117;  // three tiles in 480 px
constexpr int kGifW = 200, kGifH = 150;    // two GIF tiles in ~400 px (three: the still tiles)

struct Figures {
  fs::path scenes, out;
  bool quiet = false;

  Scene load(const std::string& name) const { return load_scene(scenes / name); }
  void save(const Image& image, const std::string& name) const {
    write_png(image, out / name);
    if (!quiet) std::cerr << "blobtex: wrote " << (out / name).string() << "\n";
  }
};

std::string caption(const MethodVariant& v) {
  if (v.method == Method::transform_blend) return v.blend == BlendMode::rigid ? "transform rigid" : "transform linear";
  return v.label;
}

std::string time_text(double t) {
  std::ostringstream s;
  s << "t=" << std::round(t * 100) / 100;
  return s.str();
}

Image still(const Scene& scene, const MethodVariant& v, double t, int w, int h) {
  return render_frame(with_method(scene, v), t, Renderer::raster, w, h);
}

// Stills of one variant at several times, its textures built once.
std::vector<Image> stills(const Scene& scene, const MethodVariant& v, std::span<const double> times, int w, int h) {
  const Scene s = with_method(scene, v);
  const TextureSet textures = load_textures(s);
  std::vector<Image> out;
  for (double t : times) out.push_back(render_frame(s, t, Renderer::raster, w, h, {}, nullptr, &textures));
  return out;
}

// The methods an animated figure compares, in a fixed order: single (held, when the file keys
// its support), color-blend, transform-blend linear and rigid.
std::vector<MethodVariant> animated_variants(const Scene& scene) {
  std::vector<MethodVariant> out;
  for (const MethodVariant& v : comparison_variants(scene))
    if (v.method != Method::projection && v.method != Method::solid) out.push_back(v);
  auto rank = [](const MethodVariant& v) {
    return v.method == Method::single ? (v.fixed_support ? 1 : 0) : v.method == Method::color_blend ? 2 : 3 + int(v.blend);
  };
  std::stable_sort(out.begin(), out.end(), [&](auto& a, auto& b) { return rank(a) < rank(b); });
  return out;
}

// A still grid of the variants (one row each) at the start, middle and end of the animation.
void animated_strip(const Figures& f, const Scene& scene, const std::vector<MethodVariant>& variants,
                    const std::string& name) {
  const AnimationSettings anim = animation_of(scene);
  const double times[] = {anim.start, 0.5 * (anim.start + anim.end), anim.end};
  std::vector<Image> tiles;
  std::vector<std::string> captions;
  for (const MethodVariant& v : variants) {
    for (Image& tile : stills(scene, v, times, kTileW, kTileH)) tiles.push_back(std::move(tile));
    for (double t : times) captions.push_back(caption(v) + " " + time_text(t));
  }
  f.save(montage(tiles, captions, {.columns = 3}), name + "-strip.png");
}

// A GIF of all variants side by side: every variant's frames (a coarser mesh: the tiles are
// small), then one montage per frame, then ffmpeg.
void animated_gif(const Figures& f, const Scene& scene, const std::vector<MethodVariant>& variants,
                  const std::string& name) {
  const AnimationSettings anim = animation_of(scene);
  const int columns = variants.size() > 4 ? 3 : 2;
  const int gif_w = columns == 2 ? kGifW : kTileW, gif_h = columns == 2 ? kGifH : kTileH;
  const fs::path work = f.out / (name + "-frames");
  std::vector<std::string> labels;
  for (std::size_t k = 0; k < variants.size(); ++k) {
    Scene s = with_method(scene, variants[k]);
    s.mesh.resolution = std::min(s.mesh.resolution, 72);
    FrameSettings fs_;
    fs_.width = gif_w;
    fs_.height = gif_h;
    fs_.output_dir = work / std::to_string(k);
    render_frames(s, fs_);
    labels.push_back(caption(variants[k]));
  }
  for (int i = 0; i < anim.frames; ++i) {
    std::vector<Image> frame;
    for (std::size_t k = 0; k < variants.size(); ++k) frame.push_back(read_image(frame_path(work / std::to_string(k), i)));
    write_png(montage(frame, labels, {.columns = columns}), frame_path(work, i));
  }
  assemble_video(work, 0, anim.frames, anim.fps, f.out / (name + ".gif"));
  fs::remove_all(work);
  if (!f.quiet) std::cerr << "blobtex: wrote " << (f.out / (name + ".gif")).string() << "\n";
}

void animated_figure(const Figures& f, const std::string& file, const std::string& name) {
  const Scene scene = f.load(file);
  const std::vector<MethodVariant> variants = animated_variants(scene);
  animated_strip(f, scene, variants, name);
  animated_gif(f, scene, variants, name);
}

// Figure 2: texture source, particle trajectories, textured object (top to bottom, as in the
// paper), each also on its own (as docs/method.md shows them).
void figure2(const Figures& f) {
  const Scene textured = f.load("fig02-textured.json"), paths = f.load("fig02-trajectories.json");
  const Image source = read_image(f.scenes / "../textures/label.png");
  PipelineSettings p;
  p.record_paths = true;
  p.path_every = 2;
  const TexturedMesh traced = build_textured_mesh(paths, p);
  const Image trajectories = render_textured_mesh(paths, traced, 480, 360);
  const Image object = render_frame(textured, 0, Renderer::raster, 480, 360);
  f.save(source, "fig02-source.png");
  f.save(trajectories, "fig02-trajectories.png");
  f.save(object, "fig02-textured.png");
  const std::vector<Image> tiles = {resize_image(source, 320, 160), resize_image(trajectories, 320, 240),
                                    resize_image(object, 320, 240)};
  f.save(montage(tiles, std::vector<std::string>{"texture source", "particle trajectories", "textured object"},
                 {.columns = 1}),
         "fig02.png");
}

// A circle of radius r about c in the plane spanned by a and b.
Polyline3 circle(const Vec3& c, const Vec3& a, const Vec3& b, double r, const Color& color, double width,
                 const Affine& to_world = Affine::Identity()) {
  Polyline3 line;
  for (int k = 0; k <= 72; ++k) {
    const double t = 2 * std::numbers::pi * k / 72;
    line.points.push_back(to_world * (c + r * (std::cos(t) * a + std::sin(t) * b)));
  }
  line.color = color;
  line.width = width;
  line.depth_test = false;
  return line;
}

// The textured mesh with our own overlays (the scene must have a camera, as all figure scenes do).
Image render_overlaid(const Scene& scene, const TexturedMesh& mesh, std::vector<Polyline3> overlays, int w, int h) {
  const auto textures = load_textures(scene);
  RasterInput input = raster_input(scene, mesh, textures);
  input.overlays = std::move(overlays);
  RenderSettings settings = render_settings(scene, mesh.bounds);
  settings.image.width = w;
  settings.image.height = h;
  return rasterize(input, settings);
}

const Color kFirst{1.0f, 0.55f, 0.1f}, kSecond{0.1f, 0.45f, 1.0f};  // primitive 1 and 2 in overlays

Color mix(const Color& a, const Color& b, double s) { return (1 - float(s)) * a + float(s) * b; }

// Figure 5: the CLI's --trajectories view, and the two trajectories of three blend points with
// the two support spheres (their great circles facing the camera).
void figure5(const Figures& f) {
  const Scene scene = f.load("fig05.json");
  PipelineSettings coarse;
  coarse.record_paths = true;
  coarse.path_every = 2;
  f.save(render_textured_mesh(scene, build_textured_mesh(scene, coarse), 480, 360), "fig05-all.png");

  PipelineSettings fine;
  fine.resolution = 96;
  const TexturedMesh mesh = build_textured_mesh(scene, fine);
  const Field field(scene.model, scene.iso, 0);
  std::vector<Vec3> starts;  // round the front of the neck (x = 0), where α = (0.5, 0.5)
  for (double deg : {60.0, 0.0, -60.0}) {
    const double phi = deg * std::numbers::pi / 180;
    starts.push_back(project_to_surface(field, Vec3(0, -std::cos(phi), std::sin(phi)), 12));
  }
  TexturingOptions options;
  options.record_paths = true;
  const TexturingResult r = compute_texture_coordinates(scene, field, 0, starts, options);
  std::vector<Polyline3> overlays;
  const auto supports = primitive_supports(scene, 0);
  for (std::size_t i = 0; i < supports.size(); ++i) {
    const auto& sphere = std::get<SphereShape>(supports[i].support->shape);
    overlays.push_back(circle(sphere.center, Vec3::UnitX(), Vec3::UnitZ(), sphere.radius, i ? kSecond : kFirst, 1.5,
                              supports[i].placement));
  }
  for (const Trajectory& t : r.trajectories) overlays.push_back({t.path, t.primitive ? kSecond : kFirst, 3.0, false});
  for (const Vec3& p : starts) overlays.push_back({{p, p + Vec3(0, -1e-3, 0)}, {0, 0, 0}, 7.0, false});
  f.save(render_overlaid(scene, mesh, overlays, 480, 360), "fig05.png");
}

// Figures 6 and 8: the scene's color-blend large, and every method side by side.
void still_figure(const Figures& f, const std::string& file, const std::string& name) {
  const Scene scene = f.load(file);
  const std::vector<MethodVariant> variants = comparison_variants(scene);
  f.save(still(scene, variants.front(), 0, 480, 360), name + ".png");
  std::vector<Image> tiles;
  std::vector<std::string> captions;
  for (const MethodVariant& v : variants) {
    if (v.method == Method::transform_blend && v.blend == BlendMode::rigid) continue;  // = linear: no motion
    tiles.push_back(still(scene, v, 0, kTileW, kTileH));
    captions.push_back(v.method == Method::transform_blend ? "transform-blend" : caption(v));
  }
  f.save(montage(tiles, captions, {.columns = 3}), name + "-methods.png");
}

// Figure 9: the seven blended supports M_1 … M_7 (α_1 = 0.9 … 0.1) drawn as two great circles
// each over the transform-blend object, for the linear and the rigid blend.
Image blended_supports(const Scene& scene, BlendMode mode, int w, int h) {
  MethodVariant v;
  v.method = Method::transform_blend;
  v.blend = mode;
  const Scene s = with_method(scene, v);
  const TexturedMesh mesh = build_textured_mesh(s, {});
  const Field field(s.model, s.iso, 0);
  const std::vector<Affine> transforms = {field.primitive_to_world(0), field.primitive_to_world(1)};
  const SupportSpec& spec = *s.texturing.support;
  std::vector<Polyline3> overlays;
  for (int k = 0; k < 7; ++k) {
    const double a1 = 0.9 - k * 0.8 / 6;
    const std::vector<double> alpha = {a1, 1 - a1};
    const Affine m = blend_transforms(transforms, alpha, mode).transform * spec.transform.at(0);
    const SupportSurface support(spec.shape, m);
    const Affine& world = support.canonical_to_world();
    const double r = std::get<SphereShape>(spec.shape).radius;
    const Color c = mix(kFirst, kSecond, k / 6.0);
    const double width = k == 0 || k == 3 || k == 6 ? 2.2 : 1.2;  // M_1, M_4, M_7 as in the caption
    overlays.push_back(circle(Vec3::Zero(), Vec3::UnitX(), Vec3::UnitZ(), r, c, width, world));
    overlays.push_back(circle(Vec3::Zero(), Vec3::UnitX(), Vec3::UnitY(), r, c, width, world));
  }
  return render_overlaid(s, mesh, overlays, w, h);
}

void figure9(const Figures& f) {
  const Scene scene = f.load("fig09.json");
  f.save(blended_supports(scene, BlendMode::linear, 480, 360), "fig09.png");
  const std::vector<Image> tiles = {blended_supports(scene, BlendMode::linear, 236, 177),
                                    blended_supports(scene, BlendMode::rigid, 236, 177)};
  f.save(montage(tiles, std::vector<std::string>{"linear", "rigid"}), "fig09-strip.png");
}

std::set<int> parse_only(const std::string& text) {
  std::set<int> out;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    try {
      std::size_t used = 0;
      const int n = std::stoi(item, &used);
      if (used != item.size() || n < 2 || n > 11) throw std::invalid_argument(item);
      out.insert(n);
    } catch (const std::exception&) {
      throw InputError("--only " + text + ": expected figure numbers 2..11, comma-separated");
    }
  }
  return out;
}

}  // namespace

int run_figures(const Options& o) {
  Figures f;
  f.scenes = o.scene.empty() ? fs::path("scenes/paper") : fs::path(o.scene);
  f.out = o.output;
  f.quiet = o.quiet;
  if (!fs::is_regular_file(f.scenes / "fig03.json"))
    throw InputError(f.scenes.string() + ": no figure scenes here (run from the source tree, or pass --scenes DIR)");
  const std::set<int> only = parse_only(o.only);
  std::error_code ec;
  fs::create_directories(f.out, ec);
  if (!fs::is_directory(f.out)) throw RunError(f.out.string() + ": cannot create the output folder");
  if (!find_ffmpeg()) throw RunError("figures: ffmpeg not found on PATH (scripts/setup.sh installs Debian's ffmpeg)");
  auto want = [&only](int n) { return only.empty() || only.count(n); };
  if (want(2)) figure2(f);
  if (want(3)) animated_figure(f, "fig03.json", "fig03");
  if (want(4)) animated_figure(f, "fig04.json", "fig04");
  if (want(5)) figure5(f);
  if (want(6)) still_figure(f, "fig06.json", "fig06");
  if (want(7)) animated_figure(f, "fig07.json", "fig07");
  if (want(8)) still_figure(f, "fig08.json", "fig08");
  if (want(9)) figure9(f);
  if (want(10)) animated_figure(f, "fig10.json", "fig10");
  if (want(11)) animated_figure(f, "fig11.json", "fig11");
  return 0;
}

}  // namespace blobtex::cli

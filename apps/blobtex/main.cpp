// blobtex command line (DESIGN §4): parses arguments, calls the library, prints.
#include "commands.hpp"

#include "blobtex/common.hpp"
#include "blobtex/scene.hpp"
#include "common/malloc_tuning.hpp"

#include <CLI/CLI.hpp>

#include <cmath>
#include <iostream>

using blobtex::cli::Options;

namespace {

void add_scene(CLI::App* sub, Options& o) {
  sub->add_option("scene", o.scene, "scene file (JSON)")->required();
  sub->add_flag("-q,--quiet", o.quiet, "no progress output");
}

// A time must be a finite number: NaN or infinity would give every transform NaN, an empty
// surface, and a run that looks as if it succeeded.
const CLI::Validator finite_number(
    [](std::string& text) {
      double x = 0;
      return CLI::detail::lexical_cast(text, x) && std::isfinite(x) ? std::string() : "must be a finite number, got " + text;
    },
    "FINITE");

// --resolution takes what mesh.resolution takes (the polygonizer runs at one cell too).
const CLI::Range resolution_range(1, blobtex::SceneLimits::max_resolution);

void add_time(CLI::App* sub, Options& o) {
  sub->add_option("--time", o.time, "scene time t (default: animation start, else 0)")->check(finite_number);
}
void add_refine(CLI::App* sub, Options& o) {
  sub->add_option("--refine", o.refine, "fault refinement levels (overrides mesh.refine; 0: off)")
      ->check(CLI::Range(0, blobtex::SceneLimits::max_refine));
}
CLI::Option* add_atlas(CLI::App* sub, Options& o) {
  return sub
      ->add_option("--atlas", o.atlas,
                   "color-blend to .glb/.obj: the baked atlas's largest side in texels (default 2048)")
      ->check(CLI::Range(64, blobtex::SceneLimits::max_texture_side));
}

void add_quantize(CLI::App* sub, Options& o) {
  sub->add_flag("--quantize", o.quantize,
                ".glb: KHR_mesh_quantization, about a third smaller (16-bit positions and uvs on their boxes, "
                "byte normals; viewers must support it and KHR_texture_transform)");
}

void add_y_up(CLI::App* sub, Options& o) {
  sub->add_flag("--y-up", o.y_up,
                "turn the vertex data so that the camera's up is +Y (as Blender's and three.js's OBJ readers expect; "
                "Blender's PLY reader takes +Z; .glb: in the data instead of its node)");
}

}  // namespace

int main(int argc, char** argv) {
  // Huge pages and reused blocks for malloc: 10–20% off a fresh run (docs/performance.md).
  blobtex::detail::reexec_with_malloc_tunables(argv);
  CLI::App app{"blobtex: 2D textures on composite, animated implicit surfaces (particle method)"};
  app.require_subcommand(1);
  Options o;

  auto* render = app.add_subcommand("render", "render the textured surface to a PNG");
  add_scene(render, o);
  render->add_option("-o,--output", o.output, "output PNG (default: <scene name>.png)");
  render->add_option("--renderer", o.renderer, "raster | ray")->check(CLI::IsMember({"raster", "ray"}));
  add_time(render, o);
  render->add_option("--width", o.width, "image width (pixels)")->check(CLI::Range(1, 16384));
  render->add_option("--height", o.height, "image height (pixels)")->check(CLI::Range(1, 16384));
  add_refine(render, o);
  render->add_flag("--trajectories", o.trajectories, "draw particle trajectories over the surface");
  render->add_option("--every", o.every, "with --trajectories: one path every K vertices")->check(CLI::Range(1, 1 << 30));

  auto* exp = app.add_subcommand("export", "write the textured mesh (.obj + .mtl + _texture.png, .ply + _texture.png, or .glb)");
  add_scene(exp, o);
  exp->add_option("-o,--output", o.output, "output mesh: .obj, .ply or .glb")->required();
  add_time(exp, o);
  exp->add_option("--resolution", o.resolution, "grid cells along the longest side")->check(resolution_range);
  add_refine(exp, o);
  add_atlas(exp, o);
  add_y_up(exp, o);
  add_quantize(exp, o);

  auto* trace = app.add_subcommand("trace", "write particle trajectories as polylines (.obj or .ply)");
  add_scene(trace, o);
  trace->add_option("-o,--output", o.output, "output: .obj (l elements) or .ply (edges)")->required();
  add_time(trace, o);
  trace->add_option("--every", o.every, "trace every K-th mesh vertex")->check(CLI::Range(1, 1 << 30));
  trace->add_option("--resolution", o.resolution, "grid cells along the longest side")->check(resolution_range);
  add_y_up(trace, o);

  auto* stats = app.add_subcommand("stats", "print model, mesh, particle and texture statistics");
  add_scene(stats, o);
  add_time(stats, o);
  stats->add_option("--resolution", o.resolution, "grid cells along the longest side")->check(resolution_range);
  add_refine(stats, o);
  stats->add_flag("--json", o.json, "machine-readable output");
  stats->add_flag("--sliding", o.sliding, "texture sliding over the animation");
  stats->add_option("--renderer", o.renderer, "ray: also ray-trace the image and report rays, hits, particles/s")
      ->check(CLI::IsMember({"raster", "ray"}));
  stats->add_option("--width", o.width, "with --renderer ray: image width")->check(CLI::Range(1, 16384));
  stats->add_option("--height", o.height, "with --renderer ray: image height")->check(CLI::Range(1, 16384));

  auto* animate = app.add_subcommand("animate",
                                     "render the animation's frames (DIR/frame_0000.png ...), optionally a video; "
                                     "or write their meshes (--meshes, -o FILE.glb)");
  add_scene(animate, o);
  animate->add_option("-o,--output", o.output, "output folder for the frames, or FILE.glb: one animated mesh (a flipbook)")
      ->required();
  // Through a function: an optional<string> would take --frames "" as not given (all frames).
  animate->add_option_function<std::string>(
      "--frames", [&o](const std::string& text) { o.frames = text; }, "frames A:B to render (half-open; default: all)");
  animate->add_option("--renderer", o.renderer, "raster | ray")->check(CLI::IsMember({"raster", "ray"}));
  animate->add_option("--video", o.video, "also assemble out.mp4 or out.gif with ffmpeg");
  add_refine(animate, o);
  auto* animate_width = animate->add_option("--width", o.width, "image width (pixels)")->check(CLI::Range(1, 16384));
  auto* animate_height = animate->add_option("--height", o.height, "image height (pixels)")->check(CLI::Range(1, 16384));
  animate->add_option("--resolution", o.resolution, "grid cells along the longest side")->check(resolution_range);
  animate
      ->add_option("--meshes", o.meshes,
                   "write each frame's textured mesh (DIR/frame_0000.glb ...) instead of an image: glb | ply | obj")
      ->check(CLI::IsMember({"glb", "ply", "obj"}))
      ->excludes(animate->get_option("--video"))
      ->excludes(animate->get_option("--renderer"))
      ->excludes(animate_width)
      ->excludes(animate_height);
  add_atlas(animate, o);  // with --meshes or -o FILE.glb (checked by run_animate)
  add_y_up(animate, o);   // with --meshes (checked by run_animate)
  add_quantize(animate, o);  // with --meshes glb or -o FILE.glb
  std::string stray_time;  // hidden: animate takes frames, and says so (rather than CLI11's "not expected")
  auto* animate_time = animate->add_option("--time", stray_time)->group("");

  auto* figures = app.add_subcommand("figures", "regenerate the paper's figures 2-11 from scenes/paper/");
  figures->add_option("-o,--output", o.output, "output folder")->required();
  figures->add_option("--scenes", o.scene, "folder of the figure scenes (default: scenes/paper of the source tree)");
  figures->add_option("--only", o.only, "comma-separated figure numbers, e.g. 3,10");
  figures->add_flag("-q,--quiet", o.quiet, "no progress output");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "blobtex: " << e.what() << "\n";
    return 2;
  }

  try {
    if (render->parsed()) return blobtex::cli::run_render(o);
    if (exp->parsed()) return blobtex::cli::run_export(o);
    if (trace->parsed()) return blobtex::cli::run_trace(o);
    if (stats->parsed()) return blobtex::cli::run_stats(o);
    if (animate->parsed()) {
      if (animate_time->count() > 0)
        throw blobtex::InputError("--time: animate renders the animation's frames, not one time; choose them with "
                                  "--frames A:B (frame indices, half-open), or make a still with render --time T");
      o.renderer_given = animate->get_option("--renderer")->count() > 0;
      return blobtex::cli::run_animate(o);
    }
    if (figures->parsed()) return blobtex::cli::run_figures(o);
  } catch (const blobtex::InputError& e) {
    std::cerr << "blobtex: " << e.what() << "\n";
    return 2;
  } catch (const blobtex::Cancelled&) {
    std::cerr << "blobtex: cancelled\n";
    return 1;
  } catch (const std::bad_alloc&) {
    // Memory grows with the mesh (resolution²) and the images: say which knobs bring it down.
    std::cerr << "blobtex: out of memory; a lower --resolution (mesh.resolution), a smaller image or --atlas needs less\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "blobtex: " << e.what() << "\n";
    return 1;
  }
  return 2;
}

// The CLI's subcommands: each parses nothing, calls the library, prints.
#pragma once

#include <nlohmann/json_fwd.hpp>

#include <optional>
#include <string>

namespace blobtex {
struct Scene;
struct TraceCounts;
}

namespace blobtex::cli {

// Options shared by the subcommands, as parsed by main.cpp.
struct Options {
  std::string scene;
  std::string output;
  std::optional<double> time;
  std::optional<int> resolution;
  std::optional<int> refine;  // overrides mesh.refine (fault refinement levels)
  std::optional<int> width, height;
  std::string renderer = "raster";
  bool renderer_given = false;  // animate: --renderer was on the command line
  bool trajectories = false;
  int every = 1;
  bool json = false;
  bool sliding = false;
  bool quiet = false;
  std::optional<std::string> frames;  // animate --frames A:B (half-open); unset: all
  std::string video;   // animate --video out.mp4|out.gif
  std::string meshes;  // animate --meshes glb|ply|obj (a mesh a frame instead of an image)
  bool y_up = false;  // export / animate --meshes: vertex data with the camera's up as +Y
  bool quantize = false;  // export / animate to .glb: KHR_mesh_quantization
  std::optional<int> atlas;  // export / animate --meshes: a baked atlas's largest side
  std::string only;    // figures --only 3,10
};

// The scene file with the options that override it (--refine) applied.
Scene load_scene_for(const Options& o);

int run_render(const Options& o);
int run_export(const Options& o);
int run_trace(const Options& o);
int run_stats(const Options& o);
int run_animate(const Options& o);
int run_figures(const Options& o);

// stats --sliding: sliding (and ghosting at `time`) of every comparison variant of the scene.
nlohmann::json sliding_json(const Scene& scene, const Options& o, double time);
void print_sliding(const nlohmann::json& sliding);

// `text` (surface_warning, …) as a warning line, when there is one.
void warn(const std::string& text);

// The warning line for lost particles (none when nothing was lost), with `where` (the frames
// that lost them, animate) and `hint` (lost_particles_hint) after it when there are.
void warn_lost(const Scene& scene, const TraceCounts& counts, const std::string& hint = "", const std::string& where = "");

// The warning line for a --time outside the scene's animation (outside_animation_warning).
void warn_time(const Scene& scene, const Options& o);

// Whether `path` names a .glb (any case).
bool is_glb(const std::string& path);

}  // namespace blobtex::cli

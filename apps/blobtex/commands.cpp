#include "commands.hpp"

#include "progress.hpp"

#include "blobtex/animation.hpp"
#include "blobtex/output.hpp"
#include "blobtex/pipeline.hpp"
#include "blobtex/raytrace.hpp"
#include "blobtex/scene.hpp"

#include <filesystem>
#include <iostream>
#include <sstream>

namespace blobtex::cli {
namespace fs = std::filesystem;

namespace {

double scene_time(const Scene& scene, const Options& o) {
  if (o.time) return *o.time;
  return scene.animation ? scene.animation->start : 0.0;
}

}  // namespace

bool is_glb(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".glb";
}

Scene load_scene_for(const Options& o) {
  Scene scene = load_scene(o.scene);
  if (o.refine) scene.mesh.refine = *o.refine;
  for (const std::string& w : keyframe_warnings(scene)) warn(w);
  for (const std::string& w : texture_seam_warnings(scene)) warn(w);
  for (const std::string& w : texture_alpha_warnings(scene)) warn(w);
  return scene;
}

void warn(const std::string& text) {
  if (!text.empty()) std::cerr << "blobtex: warning: " << text << "\n";
}

void warn_lost(const Scene& scene, const TraceCounts& counts, const std::string& hint, const std::string& where) {
  if (counts.lost == 0) return;
  std::cerr << "blobtex: warning: " << scene.file.string() << ": " << counts.lost << " of " << counts.particles()
            << " particles did not reach the support (given its closest point)" << where
            << (hint.empty() ? "" : "; " + hint) << "\n";
}

void warn_time(const Scene& scene, const Options& o) {
  if (!o.time) return;
  std::ostringstream label;
  label << "--time " << *o.time;
  warn(outside_animation_warning(scene, *o.time, label.str()));
}

int run_render(const Options& o) {
  const Scene loaded = load_scene_for(o);
  const int width = o.width.value_or(loaded.image.width), height = o.height.value_or(loaded.image.height);
  const Scene scene = with_still_camera(loaded, double(width) / height);  // a still frames as animate does
  const bool ray = o.renderer == "ray";
  if (ray && o.trajectories)
    throw InputError("--trajectories: only the raster renderer draws trajectories (use --renderer raster)");
  require_texturing(scene);
  const fs::path out = o.output.empty() ? fs::path(o.scene).filename().replace_extension(".png") : fs::path(o.output);
  check_destination(out);  // before the work
  check_image_format(out);
  warn_time(scene, o);  // before the work too: a mistyped time is soon fixed
  ProgressBar bar("render", o.quiet);
  const double time = scene_time(scene, o);
  Image image;
  TraceCounts c;
  std::string hint, surface;
  if (ray) {
    RayImage r = render_ray_traced(scene, time, width, height, bar.callback());
    image = std::move(r.image);
    c = r.stats.counts;
    hint = lost_particles_hint(scene, time, c);
    surface = surface_warning(scene, time, r.stats.hits);
  } else {
    PipelineSettings settings;
    settings.time = time;
    settings.record_paths = o.trajectories;
    settings.path_every = o.every;
    settings.progress = bar.callback();
    const TexturedMesh mesh = build_textured_mesh(scene, settings);
    image = render_textured_mesh(scene, mesh, width, height, bar.callback());
    c = mesh.texturing.counts;
    hint = lost_particles_hint(scene, mesh);
    surface = surface_warning(scene, mesh);
  }
  write_png(image, out);
  bar.done();
  warn(surface);
  warn_lost(scene, c, hint);
  if (!o.quiet) std::cerr << "blobtex: wrote " << out.string() << "\n";
  return 0;
}

int run_export(const Options& o) {
  const Scene scene = load_scene_for(o);
  const fs::path out = o.output;
  check_mesh_format(out);  // before the work
  if (o.quantize && !is_glb(out.string()))
    throw InputError("--quantize: " + out.string() + " is not a .glb (only glTF holds quantized meshes)");
  check_destination(out);
  warn_time(scene, o);
  ProgressBar bar("export", o.quiet);
  PipelineSettings settings;
  settings.time = scene_time(scene, o);
  settings.resolution = o.resolution;
  settings.texture = has_texturing(scene);
  settings.progress = bar.callback();
  const TexturedMesh mesh = build_textured_mesh(scene, settings);
  MeshExportSettings how;
  if (o.atlas) how.atlas.max_side = *o.atlas;
  how.y_up = o.y_up;
  how.quantize = o.quantize;
  const MeshFile file = export_textured_mesh(scene, mesh, out, how);
  bar.done();
  warn(surface_warning(scene, mesh));
  warn_lost(scene, mesh.texturing.counts, lost_particles_hint(scene, mesh));
  if (o.quiet) return 0;
  std::cerr << "blobtex: wrote " << out.string() << " (" << file.vertices << " vertices, " << file.triangles
            << " triangles";
  if (file.uv_sets > 1)
    std::cerr << ", " << file.uv_sets << " uv layers";
  else if (file.uv_sets == 1)
    std::cerr << ", textured";
  if (file.image_width > 0)
    std::cerr << ", " << file.image_width << "x" << file.image_height << (file.atlas ? " baked atlas" : " texture");
  else if (!file.image_file.empty())
    std::cerr << ", texture";  // an empty mesh counts no image size, but its image file is written
  if (!file.image_file.empty()) std::cerr << " in " << file.image_file.filename().string();
  std::cerr << ")\n";
  return 0;
}

int run_trace(const Options& o) {
  const Scene scene = load_scene_for(o);
  require_texturing(scene);
  check_trajectory_format(o.output);  // before the work
  check_destination(o.output);
  warn_time(scene, o);
  ProgressBar bar("trace", o.quiet);
  PipelineSettings settings;
  settings.time = scene_time(scene, o);
  settings.resolution = o.resolution;
  settings.record_paths = true;
  settings.path_every = o.every;
  settings.refine = 0;  // only the vertices' paths are written
  settings.progress = bar.callback();
  const TexturedMesh mesh = build_textured_mesh(scene, settings);
  const Eigen::Quaterniond turn = turn_up_to_y(scene);
  export_trajectories(mesh.texturing.trajectories, o.output, o.y_up ? &turn : nullptr);
  bar.done();
  if (!o.quiet) std::cerr << "blobtex: wrote " << o.output << "\n";
  return 0;
}

}  // namespace blobtex::cli

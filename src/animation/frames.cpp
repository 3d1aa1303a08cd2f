// Frame sequences of an animation (issue 6): one PNG per frame, two frames in flight.
#include "blobtex/animation.hpp"

#include "frame_loop.hpp"

#include "blobtex/pipeline.hpp"
#include "blobtex/raytrace.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <mutex>

namespace blobtex {
namespace fs = std::filesystem;

AnimationSettings animation_of(const Scene& scene) { return scene.animation.value_or(AnimationSettings{}); }

fs::path frame_path(const fs::path& dir, int frame, std::string_view extension) {
  char name[32];
  std::snprintf(name, sizeof name, "frame_%04d", frame);
  return dir / (name + std::string(extension));
}

Scene with_animation_camera(const Scene& scene, double aspect) {
  if (scene.camera) return scene;
  const AnimationSettings anim = animation_of(scene);
  const int samples = std::min(anim.frames, 16);
  Aabb box;
  for (int k = 0; k < samples; ++k) {
    const int frame = samples == 1 ? 0 : k * (anim.frames - 1) / (samples - 1);
    const Field field(scene.model, scene.iso, anim.time_of_frame(frame));
    PolygonizeSettings poly;
    poly.resolution = std::min(scene.mesh.resolution, 48);  // the extent only
    poly.bounds = scene.mesh.bounds;
    for (const Vec3& p : polygonize(field, poly).positions) box.extend(p);
  }
  Scene out = scene;
  if (!box.empty()) out.camera = frame_bounds(box, aspect);
  return out;
}

Scene with_still_camera(const Scene& scene, double aspect) {
  return scene.animation && !scene.camera ? with_animation_camera(scene, aspect) : scene;
}

TexturedMesh frame_mesh(const Scene& scene, double time, std::optional<int> resolution, bool texture,
                        const Progress& progress) {
  PipelineSettings settings;
  settings.time = time;
  settings.resolution = resolution;
  settings.texture = texture;
  settings.progress = progress;
  return build_textured_mesh(scene, settings);
}

Image render_frame(const Scene& scene, double time, Renderer renderer, int width, int height,
                   const Progress& progress, TraceCounts* counts, const TextureSet* textures,
                   std::optional<int> resolution, std::string* lost_hint, std::string* surface) {
  if (renderer == Renderer::ray) {
    RayImage r = render_ray_traced(scene, time, width, height, progress);
    if (counts) *counts = r.stats.counts;
    if (lost_hint) *lost_hint = lost_particles_hint(scene, time, r.stats.counts);
    if (surface) *surface = surface_warning(scene, time, r.stats.hits);
    return std::move(r.image);
  }
  Progress half = progress;  // meshing and texturing: the first half, rasterizing the second
  if (progress.report) half.report = [&progress](double f) { progress(0.5 * f); };
  const TexturedMesh mesh = frame_mesh(scene, time, resolution, true, half);
  Progress second = progress;
  if (progress.report) second.report = [&progress](double f) { progress(0.5 + 0.5 * f); };
  if (counts) *counts = mesh.texturing.counts;
  if (lost_hint) *lost_hint = lost_particles_hint(scene, mesh);
  if (surface) *surface = surface_warning(scene, mesh);
  if (textures) return render_textured_mesh(scene, mesh, *textures, width, height, second);
  return render_textured_mesh(scene, mesh, width, height, second);
}

void check_range(const Scene& scene, int first, int last, int frames) {
  if (first < 0 || last > frames || first >= last)
    throw InputError(scene.file.string() + ": frames " + std::to_string(first) + ":" + std::to_string(last) +
                     ": not a non-empty range within the animation's 0:" + std::to_string(frames));
}

TraceCounts for_each_frame(int n, const Progress& progress, const std::atomic<bool>* cancel,
                           const std::function<TraceCounts(int, const Progress&)>& frame,
                           std::vector<TraceCounts>* per_frame) {
  std::vector<double> fraction(n, 0.0);  // progress of each frame, under `mutex`
  if (per_frame) per_frame->assign(n, TraceCounts{});
  std::mutex mutex;
  TraceCounts total;
  Progress frame_progress;
  frame_progress.cancel = cancel ? cancel : progress.cancel;
  auto report = [&](int k, double f) {
    std::lock_guard lock(mutex);
    fraction[k] = f;
    double sum = 0;
    for (double x : fraction) sum += x;
    progress(sum / n);
  };
  tbb::parallel_for(tbb::blocked_range<int>(0, n, 1), [&](const tbb::blocked_range<int>& r) {
    for (int k = r.begin(); k != r.end(); ++k) {
      frame_progress.check();
      // Isolated: a thread waiting inside this frame helps with this frame only, so frames finish
      // in about the order they started.
      tbb::this_task_arena::isolate([&] {
        Progress p = frame_progress;
        if (progress.report) p.report = [&report, k](double f) { report(k, f); };
        const TraceCounts counts = frame(k, p);
        std::lock_guard lock(mutex);
        total.add(counts);
        if (per_frame) (*per_frame)[k] = counts;
      });
      report(k, 1.0);
    }
  });
  return total;
}

namespace {

void make_folder(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) throw RunError(dir.string() + ": cannot create the output folder: " + ec.message());
}

}  // namespace

FramesResult render_frames(const Scene& input, const FrameSettings& s) {
  const auto start = std::chrono::steady_clock::now();
  const AnimationSettings anim = animation_of(input);
  const int first = s.first, last = s.last < 0 ? anim.frames : s.last;
  check_range(input, first, last, anim.frames);
  const int width = s.width.value_or(input.image.width), height = s.height.value_or(input.image.height);
  if (width < 1 || height < 1) throw InputError("frame size must be positive");
  const bool meshes = !s.mesh_format.empty();
  if (meshes) check_mesh_format(frame_path(s.output_dir, first, s.mesh_format));
  check_frames_folder(s.output_dir);
  make_folder(s.output_dir);
  // A mesh needs no camera (framing the whole animation polygonizes up to 16 frames).
  const Scene scene = meshes ? input : with_animation_camera(input, double(width) / height);
  // Built once for all frames (the rasterizer's and the meshes'; the ray tracer builds its own per frame).
  const TextureSet textures = meshes || s.renderer == Renderer::raster ? load_textures(scene) : TextureSet{};

  const int n = last - first;
  FramesResult result;
  result.files.resize(n);
  // A mesh sequence's frames share the texture image (its placement is in each frame's uvs): the
  // first frame to be exported writes it, once, not a copy a frame. Atlases stay a frame's own.
  MeshExportSettings mesh_export = s.mesh_export;
  if (meshes && s.mesh_format != ".glb") mesh_export.texture_file = s.output_dir / "frames_texture.png";
  std::atomic<bool> texture_claimed{false};
  FirstHint hint, warning;
  result.counts = for_each_frame(n, s.progress, s.cancel, [&](int k, const Progress& p) {
    const double time = anim.time_of_frame(first + k);
    if (meshes) {
      const TexturedMesh mesh = frame_mesh(scene, time, s.resolution, has_texturing(scene), p);
      result.files[k] = frame_path(s.output_dir, first + k, s.mesh_format);
      MeshExportSettings e = mesh_export;
      e.write_texture = !texture_claimed.exchange(true);
      export_textured_mesh(scene, mesh, textures, result.files[k], e);
      if (hint.wanted(k)) hint.offer(k, lost_particles_hint(scene, mesh));
      if (warning.wanted(k)) warning.offer(k, surface_warning(scene, mesh));
      return mesh.texturing.counts;
    }
    TraceCounts counts;
    std::string lost, surface;
    const Image image =
        render_frame(scene, time, s.renderer, width, height, p, &counts, &textures, s.resolution,
                     hint.wanted(k) ? &lost : nullptr, warning.wanted(k) ? &surface : nullptr);
    hint.offer(k, lost);
    warning.offer(k, surface);
    result.files[k] = frame_path(s.output_dir, first + k);
    write_png(image, result.files[k]);
    return counts;
  }, &result.frame_counts);
  result.lost_hint = hint.text();
  result.surface_warning = warning.text();
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace blobtex

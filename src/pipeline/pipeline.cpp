#include "blobtex/pipeline.hpp"

#include <chrono>

namespace blobtex {

namespace {
double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// A sub-range of a progress callback.
Progress sub_progress(const Progress& p, double from, double to) {
  Progress s;
  s.cancel = p.cancel;
  if (p.report) s.report = [p, from, to](double f) { p.report(from + (to - from) * f); };
  return s;
}
}  // namespace

TexturedMesh build_textured_mesh(const Scene& scene, const PipelineSettings& settings) {
  TexturedMesh out;
  auto t0 = std::chrono::steady_clock::now();
  const Field field(scene.model, scene.iso, settings.time);
  out.times.field = seconds_since(t0);

  PolygonizeSettings poly;
  poly.resolution = settings.resolution.value_or(scene.mesh.resolution);
  poly.bounds = scene.mesh.bounds;
  poly.progress = sub_progress(settings.progress, 0, settings.texture ? 0.5 : 1.0);
  t0 = std::chrono::steady_clock::now();
  out.mesh = polygonize(field, poly, &out.polygonize);
  out.times.polygonize = seconds_since(t0);
  out.bounds = poly.bounds ? *poly.bounds : field.bounds();

  if (!settings.texture) return out;
  TexturingOptions options;
  options.record_paths = settings.record_paths;
  options.progress = sub_progress(settings.progress, 0.5, 1.0);
  t0 = std::chrono::steady_clock::now();
  out.texturing = compute_texture_coordinates(scene, field, settings.time, out.mesh.positions, options);
  out.times.texture = seconds_since(t0);
  out.mesh.uvs = out.texturing.uvs;
  out.textured = true;
  out.periodic = scene.texturing.support && periodic_u(scene.texturing.support->shape);
  if (settings.record_paths && settings.path_every > 1) {
    auto& paths = out.texturing.paths;
    for (std::size_t i = 0; i < paths.size(); ++i)
      if (i % settings.path_every != 0) paths[i].clear();
  }
  return out;
}

const Texture* find_texture(const Scene& scene, const std::map<std::string, Texture>& textures) {
  if (!scene.texturing.texture) return nullptr;
  auto it = textures.find(*scene.texturing.texture);
  return it == textures.end() ? nullptr : &it->second;
}

Image render_textured_mesh(const Scene& scene, const TexturedMesh& mesh, int width, int height,
                           const Progress& progress, RenderStats* stats) {
  const auto textures = load_textures(scene);
  RasterInput input;
  input.mesh = &mesh.mesh;
  if (mesh.textured) {
    const Texture* texture = find_texture(scene, textures);
    if (!texture) throw InputError(scene.file.string() + ": /texturing/texture: rendering needs a texture");
    TextureLayer layer;
    layer.texture = texture;
    layer.periodic_u = mesh.periodic;
    layer.poles = scene.texturing.support && std::holds_alternative<SphereShape>(scene.texturing.support->shape);
    input.layers.push_back(layer);
  }
  for (const auto& path : mesh.texturing.paths)
    if (path.size() >= 2) input.overlays.push_back(Polyline3{path, Color(1.0f, 0.85f, 0.1f), 1.2, true});
  // Frame what was actually extracted, not the (padded) polygonizer box.
  Aabb box;
  for (const Vec3& p : mesh.mesh.positions) box.extend(p);
  if (box.empty()) box = mesh.bounds;
  RenderSettings settings = render_settings(scene, box);
  settings.image.width = width;
  settings.image.height = height;
  settings.progress = progress;
  if (!scene.camera) settings.camera = frame_bounds(box, double(width) / height, settings.camera.fov);
  return rasterize(input, settings, stats);
}

}  // namespace blobtex

#include "blobtex/pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <string_view>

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
// Trajectory colors: yellow for a single support; one hue per primitive under color-blend.
Color trajectory_color(int primitive) {
  static const Color palette[] = {{1.0f, 0.85f, 0.1f}, {0.2f, 0.8f, 1.0f}, {0.4f, 1.0f, 0.4f},
                                  {1.0f, 0.4f, 0.9f}, {1.0f, 0.55f, 0.2f}, {0.7f, 0.6f, 1.0f}};
  return palette[(primitive + 1) % 6];
}

}  // namespace

TexturedMesh build_textured_mesh(const Scene& scene, const PipelineSettings& settings) {
  TexturedMesh out;
  out.time = settings.time;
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
  if (scene.mesh.creases) {
    CreaseRefinement creases;
    creases.progress.cancel = settings.progress.cancel;
    out.creases = refine_creases(field, out.mesh, creases);
    out.times.creases = out.creases.seconds;
  }
  out.bounds = poly.bounds ? *poly.bounds : field.bounds();

  if (!settings.texture) return out;
  require_reachable_supports(scene, field, settings.time, out.mesh.positions);
  TexturingOptions options;
  options.record_paths = settings.record_paths;
  options.path_every = settings.path_every;
  options.triangles = &out.mesh.triangles;
  options.progress = sub_progress(settings.progress, 0.5, 1.0);
  t0 = std::chrono::steady_clock::now();
  out.texturing = compute_texture_coordinates(scene, field, settings.time, out.mesh.positions, options);
  out.times.texture = seconds_since(t0);
  FaultRefinement refine;
  refine.levels = settings.refine.value_or(scene.mesh.refine);
  refine.progress.cancel = settings.progress.cancel;
  out.faults = refine_faults(scene, field, settings.time, out.mesh, out.texturing, refine);
  trace_sheet_uvs(scene, field, settings.time, out.mesh, out.texturing, settings.progress);
  out.times.refine = out.faults.seconds;
  out.textured = true;
  if (out.texturing.layers.size() == 1) {  // one uv set: it is the mesh's own
    out.mesh.uvs = out.texturing.layers[0].dense_uvs(out.mesh.positions.size());
    out.periodic = out.texturing.layers[0].periodic;
    out.poles = out.texturing.layers[0].poles;
    out.periodic_v = out.texturing.layers[0].periodic_v;
  }
  return out;
}

std::vector<StretchMeasures> texture_stretch(const TexturedMesh& mesh) {
  if (!mesh.textured) return {};
  if (mesh.texturing.layers.size() != 1) return measure_layer_stretch(mesh.mesh, mesh.texturing);
  const auto measure = [&](const TriangleMesh& m) {
    return std::vector{measure_stretch(m, mesh.periodic, mesh.poles, mesh.periodic_v, mesh.faults.straddling)};
  };
  if (mesh.mesh.sheet_normals.empty()) return measure(mesh.mesh);  // no creases: no copy
  TriangleMesh sides = mesh.mesh;  // split_creases keeps the triangles' order, so `straddling` holds
  split_creases(sides);
  return measure(sides);
}

RasterInput raster_input(const Scene& scene, const TexturedMesh& mesh, const TextureSet& textures) {
  RasterInput input;
  input.mesh = &mesh.mesh;
  for (const UvLayer& l : mesh.texturing.layers) {
    auto it = textures.find(l.texture);
    if (it == textures.end()) throw InputError(scene.file.string() + ": texture '" + l.texture + "' is not defined");
    TextureLayer layer;
    layer.uvs = &l.uvs;
    layer.weights = l.weights.empty() ? nullptr : &l.weights;
    layer.points = l.sparse ? &l.points : nullptr;
    layer.texture = &it->second;
    layer.periodic_u = l.periodic;
    layer.poles = l.poles;
    layer.periodic_v = l.periodic_v;
    if (mesh.texturing.layers.size() == 1 && mesh.mesh.sheet_uvs.size() == mesh.mesh.positions.size())
      layer.sheet_uvs = &mesh.mesh.sheet_uvs;
    input.layers.push_back(layer);
  }
  return input;
}

Image render_textured_mesh(const Scene& scene, const TexturedMesh& mesh, int width, int height,
                           const Progress& progress, RenderStats* stats) {
  return render_textured_mesh(scene, mesh, load_textures(scene), width, height, progress, stats);
}

Image render_textured_mesh(const Scene& scene, const TexturedMesh& mesh, const TextureSet& textures, int width,
                           int height, const Progress& progress, RenderStats* stats) {
  const TextureSet placed = textures_at(textures, mesh.time);  // outlives `input`, which points into it
  RasterInput input = raster_input(scene, mesh, placed);
  for (const Trajectory& t : mesh.texturing.trajectories)
    if (t.path.size() >= 2) input.overlays.push_back(Polyline3{t.path, trajectory_color(t.primitive), 1.2, true});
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

namespace {

// The support kind a hint names, or nullptr when lost particles have no cause the scene shows:
// only one sphere, cylinder, plane or capsule support (single, transform-blend) is read for handles.
const char* handle_bound_support(const Scene& scene) {
  const Method method = scene.texturing.method;
  if (!scene.texturing.support || (method != Method::single && method != Method::transform_blend)) return nullptr;
  const auto& shape = scene.texturing.support->shape;
  if (std::holds_alternative<SphereShape>(shape)) return "sphere";
  if (std::holds_alternative<CylinderShape>(shape)) return "cylinder";
  if (std::holds_alternative<PlaneShape>(shape)) return "plane";
  if (std::holds_alternative<CapsuleShape>(shape)) return "capsule";
  return nullptr;
}

// What maps a surface of `genus` handles. One torus maps one handle; a ring among other
// primitives (a mug's handle on its body) wants a torus on the ring under color-blend, the others
// keeping supports of their own, as more handles want one on each ring (chain.json). A handle
// of other primitives (a loop of segments) is still one torus's.
std::string handle_remedy(const Scene& scene, long long genus) {
  if (genus > 1) return "color-blend with a torus support on each ring can";
  const std::vector<const Node*> primitives = primitives_depth_first(scene.model);
  const bool ring = std::any_of(primitives.begin(), primitives.end(), [](const Node* p) {
    return std::holds_alternative<RingSkeleton>(p->primitive.skeleton);
  });
  if (ring && primitives.size() > 1)
    return "color-blend with a torus support on the ring (and the other primitives' own supports) can";
  return "a torus support can";
}

std::string handle_hint(const Scene& scene, const char* kind, const TriangleMesh& surface) {
  const MeshMeasures m = measure(surface);
  const long long genus = (2 * m.components - m.euler_characteristic) / 2;  // Σ (2 − χ_i) / 2
  if (m.boundary_edges > 0 || genus < 1) return "";
  const std::string remedy = handle_remedy(scene, genus);
  return "the surface has " + std::to_string(genus) + (genus == 1 ? " handle" : " handles") + " (genus " +
         std::to_string(genus) + "), which a " + kind + " support cannot map without faults; " + remedy +
         " (docs/method.md §2)";
}

// The plane support as the particles meet it: the one plane (single), or each primitive's copy
// of it (transform-blend).
std::vector<SupportSurface> placed_planes(const Scene& scene, double time) {
  if (scene.texturing.method == Method::single) return {global_support(scene, time)};
  return carried_supports(scene, Field(scene.model, scene.iso, time), time);
}

// Whether the surface has vertices strictly on both sides of some placed plane.
bool straddles_plane(const Scene& scene, double time, const TriangleMesh& surface) {
  for (const SupportSurface& plane : placed_planes(scene, time)) {
    bool behind = false, in_front = false;
    for (const Vec3& x : surface.positions) {
      const double g = plane.implicit(x);
      behind |= g < 0, in_front |= g > 0;
      if (behind && in_front) return true;
    }
  }
  return false;
}

// A plane through the object: auto sends a particle outward where it starts inside T (DESIGN §2),
// and a plane's inside is the half-space behind it, so those particles run away from it; inward
// sends every particle towards the plane.
std::string plane_direction_hint(const Scene& scene) {
  const std::string sent = scene.texturing.direction == Direction::outward
                               ? "\"direction\": \"outward\" sends the particles away from it"
                               : "\"direction\": \"auto\" sends the particles that start behind it away from it "
                                 "(auto moves a particle outward where it starts inside the support, and a plane's "
                                 "inside is the half-space behind its normal)";
  return "the surface lies on both sides of the plane support, and " + sent +
         "; \"direction\": \"inward\" (/texturing/direction) sends every particle in towards the plane";
}

// The likely cause of lost particles on a `kind` support, for the surface at `time`, or "".
std::string surface_hint(const Scene& scene, const char* kind, double time, const TriangleMesh& surface) {
  if (std::string_view(kind) == "plane" && scene.texturing.direction != Direction::inward &&
      straddles_plane(scene, time, surface))
    return plane_direction_hint(scene);
  return handle_hint(scene, kind, surface);
}

// Under color-blend each part traces to its own support: the parts that lost particles, most
// first (up to three), named as in the file, or "".
std::string parts_that_lost(const Scene& scene, const TexturingResult& texturing) {
  const std::vector<long long>& lost = texturing.primitive_lost;
  std::vector<int> order;
  for (std::size_t i = 0; i < lost.size(); ++i)
    if (lost[i] > 0) order.push_back(static_cast<int>(i));
  if (order.empty()) return "";
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return lost[a] > lost[b]; });
  const std::vector<const Node*> nodes = primitives_depth_first(scene.model);
  std::string out = "lost by ";
  for (std::size_t k = 0; k < order.size() && k < 3; ++k) {
    const int i = order[k];
    const Node& n = *nodes[static_cast<std::size_t>(i)];
    out += (k ? ", " : "") + (n.name.empty() ? "primitive " + std::to_string(i) : "'" + n.name + "'") + " (" +
           n.pointer + "): " + std::to_string(lost[i]) + " of its " + std::to_string(texturing.primitive_particles[i]);
  }
  if (order.size() > 3) out += ", and " + std::to_string(order.size() - 3) + " more";
  return out + "; a part loses particles where its own support does not fit it (docs/method.md §5)";
}

}  // namespace

std::string lost_particles_hint(const Scene& scene, const TexturedMesh& mesh) {
  if (mesh.texturing.counts.lost == 0) return "";
  if (const char* kind = handle_bound_support(scene)) return surface_hint(scene, kind, mesh.time, mesh.mesh);
  return scene.texturing.method == Method::color_blend ? parts_that_lost(scene, mesh.texturing) : "";
}

std::string lost_particles_hint(const Scene& scene, double time, const TraceCounts& counts) {
  const char* kind = handle_bound_support(scene);
  if (counts.lost == 0 || !kind) return "";
  PolygonizeSettings poly;  // build_textured_mesh's mesh, so both renderers give the same hint
  poly.resolution = scene.mesh.resolution;
  poly.bounds = scene.mesh.bounds;
  return surface_hint(scene, kind, time, polygonize(Field(scene.model, scene.iso, time), poly));
}

}  // namespace blobtex

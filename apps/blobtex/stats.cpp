// `blobtex stats`: model, mesh, particle and texture-map statistics, as text or JSON.
#include "commands.hpp"

#include "progress.hpp"

#include "blobtex/pipeline.hpp"
#include "blobtex/raytrace.hpp"
#include "blobtex/scene.hpp"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <iostream>

namespace blobtex::cli {

namespace {

nlohmann::json vec(const Vec3& v) { return {v.x(), v.y(), v.z()}; }

nlohmann::json stretch_json(const StretchMeasures& s) {
  return {{"l2", s.l2}, {"linf", s.linf}, {"conformal_mean", s.conformal_mean}, {"conformal_max", s.conformal_max},
          {"flipped", s.flipped}, {"flipped_area", s.flipped_area}, {"mirrored", s.mirrored}, {"seam_triangles", s.seam}, {"fault_triangles", s.fault},
          {"degenerate", s.degenerate}, {"measured", s.measured}, {"area", s.area}};
}

nlohmann::json collect(const Scene& scene, const TexturedMesh& m, double time) {
  using nlohmann::json;
  const MeshMeasures mm = measure(m.mesh);
  json j;
  j["scene"] = scene.file.string();
  j["time"] = time;
  j["primitives"] = primitives_depth_first(scene.model).size();
  j["bounds"] = {{"min", vec(m.bounds.min)}, {"max", vec(m.bounds.max)}};
  j["mesh"] = {{"vertices", mm.vertices}, {"triangles", mm.triangles}, {"edges", mm.edges},
               {"boundary_edges", mm.boundary_edges}, {"nonmanifold_edges", mm.nonmanifold_edges},
               {"components", mm.components}, {"euler_characteristic", mm.euler_characteristic},
               {"area", mm.area}, {"volume", mm.volume}};
  if (const std::string w = surface_warning(scene, m); !w.empty()) j["mesh"]["warning"] = w;
  j["polygonizer"] = {{"cells_total", m.polygonize.cells_total}, {"cells_visited", m.polygonize.cells_visited},
                      {"field_evaluations", m.polygonize.field_evaluations}};
  j["seconds"] = {{"field", m.times.field}, {"polygonize", m.times.polygonize}, {"creases", m.times.creases},
                  {"texture", m.times.texture}, {"refine", m.times.refine}};
  j["creases"] = {{"edges_split", m.creases.edges_split}, {"held_back", m.creases.held_back}};
  if (m.textured)
    j["faults"] = {{"levels", m.faults.levels}, {"edges_tested", m.faults.tested}, {"edges_split", m.faults.split},
                   {"vertices_added", m.faults.vertices_added}};
  if (m.textured) {
    const TraceCounts& c = m.texturing.counts;
    const double n = std::max<long long>(1, c.particles());
    j["particles"] = {{"count", c.particles()}, {"reached", c.reached}, {"coasted", c.coasted}, {"lost", c.lost},
                      {"steps_per_particle", c.steps / n},
                      {"field_evaluations_per_particle", c.field_evaluations / n},
                      {"seconds", m.texturing.seconds},
                      {"particles_per_second", m.texturing.seconds > 0 ? c.particles() / m.texturing.seconds : 0.0}};
    if (!m.texturing.primitive_particles.empty()) {
      j["particles"]["per_primitive"] = m.texturing.primitive_particles;
      j["particles"]["lost_per_primitive"] = m.texturing.primitive_lost;
    }
    if (const std::string hint = lost_particles_hint(scene, m); !hint.empty()) j["particles"]["lost_hint"] = hint;
    if (scene.texturing.method == Method::transform_blend) {
      // Without particles (an empty surface) the range is empty: null, not ±inf.
      const BlendStats& b = m.texturing.blend;
      const bool any = b.det_min <= b.det_max;
      j["blend"] = {{"mode", scene.texturing.blend == BlendMode::rigid ? "rigid" : "linear"},
                    {"det_min", any ? json(b.det_min) : json(nullptr)}, {"det_max", any ? json(b.det_max) : json(nullptr)},
                    {"collapsed", b.collapsed}};
    }
    j["ghosting"] = ghosting(m.mesh, m.texturing, load_textures(scene));
    const std::vector<StretchMeasures> stretch = texture_stretch(m);
    if (m.texturing.layers.size() == 1) {
      j["stretch"] = stretch_json(stretch[0]);
    } else {
      const std::vector<const Node*> nodes = primitives_depth_first(scene.model);
      for (std::size_t l = 0; l < stretch.size(); ++l) {
        json part = stretch_json(stretch[l]);
        const int i = m.texturing.layers[l].primitive;
        part["primitive"] = i;
        if (i >= 0 && i < static_cast<int>(nodes.size()))
          part["name"] = nodes[i]->name, part["pointer"] = nodes[i]->pointer;
        j["stretch_per_part"].push_back(part);
      }
    }
  }
  return j;
}

// A color blend's stretch, a line per part.
void print_parts_stretch(const nlohmann::json& parts) {
  std::printf("stretch per part%22s %8s %8s %9s %9s %8s %8s %9s\n", "", "l2", "linf", "conf_mean", "conf_max", "flipped",
              "seam", "measured");
  for (const auto& p : parts) {
    std::string who = p.contains("name") && !p["name"].get<std::string>().empty()
                          ? "'" + p["name"].get<std::string>() + "'"
                          : "primitive " + std::to_string(p["primitive"].get<int>());
    if (p.contains("pointer")) who += " (" + p["pointer"].get<std::string>() + ")";
    std::printf("  %-36.36s %8.4g %8.4g %9.4g %9.4g %8lld %8lld %9lld\n", who.c_str(), p["l2"].get<double>(),
                p["linf"].get<double>(), p["conformal_mean"].get<double>(), p["conformal_max"].get<double>(),
                p["flipped"].get<long long>(), p["seam_triangles"].get<long long>(), p["measured"].get<long long>());
  }
}

void print_text(const nlohmann::json& j) {
  auto num = [](const nlohmann::json& v) {
    char buf[64];
    if (v.is_null()) return std::string("-");
    if (v.is_number_integer()) std::snprintf(buf, sizeof buf, "%lld", v.get<long long>());
    else if (v.is_boolean()) std::snprintf(buf, sizeof buf, "%s", v.get<bool>() ? "yes" : "no");
    else std::snprintf(buf, sizeof buf, "%.6g", v.get<double>());
    return std::string(buf);
  };
  std::printf("scene       %s (t = %g)\n", j["scene"].get<std::string>().c_str(), j["time"].get<double>());
  std::printf("primitives  %s\n", num(j["primitives"]).c_str());
  const auto& b = j["bounds"];
  std::printf("bounds      [%.4g %.4g %.4g] .. [%.4g %.4g %.4g]\n", b["min"][0].get<double>(), b["min"][1].get<double>(),
              b["min"][2].get<double>(), b["max"][0].get<double>(), b["max"][1].get<double>(), b["max"][2].get<double>());
  if (j.contains("ghosting")) std::printf("ghosting    %s\n", num(j["ghosting"]).c_str());
  for (const char* section : {"mesh", "polygonizer", "creases", "seconds", "faults", "particles", "blend", "stretch", "rays"}) {
    if (!j.contains(section)) continue;
    std::printf("%s\n", section);
    for (const auto& [key, value] : j[section].items()) {
      if (value.is_array()) {
        std::string list;
        for (const auto& v : value) list += num(v) + " ";
        std::printf("  %-32s %s\n", key.c_str(), list.c_str());
      } else if (value.is_string()) {
        std::printf("  %-32s %s\n", key.c_str(), value.get<std::string>().c_str());
      } else {
        std::printf("  %-32s %s\n", key.c_str(), num(value).c_str());
      }
    }
  }
  if (j.contains("stretch_per_part")) print_parts_stretch(j["stretch_per_part"]);
}

}  // namespace

int run_stats(const Options& o) {
  const Scene scene = load_scene_for(o);
  warn_time(scene, o);
  ProgressBar bar("stats", o.quiet);
  PipelineSettings settings;
  settings.time = o.time ? *o.time : (scene.animation ? scene.animation->start : 0.0);
  settings.resolution = o.resolution;
  settings.texture = scene.texturing.method == Method::color_blend || (scene.texturing.support && scene.texturing.texture);
  settings.progress = bar.callback();
  const TexturedMesh mesh = build_textured_mesh(scene, settings);
  bar.done();
  nlohmann::json j = collect(scene, mesh, settings.time);
  if (o.sliding) j["sliding"] = sliding_json(scene, o, settings.time);
  if (o.renderer == "ray" && settings.texture) {
    // The ray tracer at the scene's image size: rays, hits and particles per second.
    const RayImage r = render_ray_traced(scene, settings.time, o.width.value_or(scene.image.width),
                                         o.height.value_or(scene.image.height));
    const RayStats& rs = r.stats;
    const double sec = rs.seconds > 0 ? rs.seconds : 1e-300;
    j["rays"] = {{"primary", rs.primary_rays}, {"shadow", rs.shadow_rays}, {"hits", rs.hits},
                 {"shadowed", rs.shadowed}, {"particles", rs.particles}, {"reached", rs.counts.reached},
                 {"coasted", rs.counts.coasted}, {"lost", rs.counts.lost}, {"seconds", rs.seconds},
                 {"rays_per_second", rs.rays() / sec}, {"particles_per_second", rs.particles / sec}};
  }
  if (o.json) std::cout << j.dump(2) << "\n";
  else print_text(j);
  if (o.sliding && !o.json) print_sliding(j["sliding"]);
  return 0;
}

}  // namespace blobtex::cli

// Texturing methods compared on one scene: variants, and their sliding and ghosting side by side.
#include "blobtex/animation.hpp"

#include "blobtex/pipeline.hpp"

namespace blobtex {

namespace {

bool support_moves(const Scene& scene) {
  return scene.texturing.support && (scene.texturing.support->transform.animated() || scene.texturing.follow);
}

std::string method_name(Method m) {
  switch (m) {
    case Method::single: return "single";
    case Method::color_blend: return "color-blend";
    case Method::transform_blend: return "transform-blend";
    case Method::projection: return "projection";
    case Method::solid: return "solid";
  }
  return "?";
}

MethodVariant variant(Method m, BlendMode b = BlendMode::linear, bool fixed = false) {
  MethodVariant v;
  v.method = m;
  v.blend = b;
  v.fixed_support = fixed;
  v.label = method_name(m);
  if (m == Method::transform_blend) v.label += b == BlendMode::rigid ? " rigid" : " linear";
  if (fixed && (m == Method::single || m == Method::projection || m == Method::solid)) v.label += " fixed";
  return v;
}

// Clears a node tree's own supports and textures (transform-blend takes texturing's only).
void strip_supports(Node& node) {
  node.support.reset();
  node.texture.reset();
  for (Node& child : node.children) strip_supports(child);
}

}  // namespace

Scene with_method(const Scene& scene, const MethodVariant& v) {
  Scene s = scene;
  s.texturing.method = v.method;
  s.texturing.blend = v.blend;
  const bool global = v.method != Method::color_blend;
  if (global && (!s.texturing.support || !s.texturing.texture))
    throw InputError(scene.file.string() + ": /texturing: " + method_name(v.method) +
                     " needs texturing.support and texturing.texture");
  if (v.method == Method::color_blend) primitive_supports(s, animation_of(s).start);  // throws if one lacks
  if (v.method == Method::transform_blend) strip_supports(s.model);
  if (v.fixed_support && s.texturing.support) {
    const double t0 = animation_of(s).start;
    SupportSpec& spec = *s.texturing.support;
    // A global method holds the support where it is at t0 in the world (carried by the followed
    // node then). The blend methods read it in the scene's rest coordinates and carry it with each
    // primitive, whose motion already holds the followed node's: only its own keys are held.
    const bool blends = v.method == Method::color_blend || v.method == Method::transform_blend;
    const Affine carrier = s.texturing.follow && !blends
                               ? node_to_world(s.model, find_node(s.model, *s.texturing.follow), t0)
                               : Affine::Identity();
    TransformSpec held;
    held.matrix = (carrier * spec.transform.at(t0)).matrix();
    spec.transform = AnimatedTransform{held, {}};
    s.texturing.follow.reset();
  }
  return s;
}

std::vector<MethodVariant> comparison_variants(const Scene& scene) {
  const bool moves = support_moves(scene);
  std::vector<MethodVariant> out;
  auto add = [&out](const MethodVariant& v) {
    for (const MethodVariant& o : out)
      if (o.method == v.method && o.blend == v.blend && o.fixed_support == v.fixed_support) return;
    out.push_back(v);
  };
  const Method own = scene.texturing.method;
  add(variant(own, scene.texturing.blend));
  add(variant(Method::single));
  if (moves) add(variant(Method::single, BlendMode::linear, true));
  // The blend methods move their supports with the primitives: a support keyed to follow the
  // object would be moved twice.
  const bool hold = moves && (own == Method::single || own == Method::projection || own == Method::solid);
  add(variant(Method::color_blend, BlendMode::linear, hold));
  add(variant(Method::transform_blend, BlendMode::linear, hold));
  add(variant(Method::transform_blend, BlendMode::rigid, hold));
  add(variant(Method::projection));
  add(variant(Method::solid));
  return out;
}

std::vector<MethodReport> compare_methods(const Scene& scene, std::span<const MethodVariant> variants,
                                          const SlidingSettings& settings, std::optional<double> ghosting_time) {
  const SlidingSamples samples = sliding_samples(scene, settings);
  std::vector<MethodReport> out;
  const double n = std::max<std::size_t>(1, variants.size());
  for (std::size_t k = 0; k < variants.size(); ++k) {
    MethodReport r;
    r.variant = variants[k];
    SlidingSettings s = settings;
    s.progress.report = settings.progress.report ? [&settings, k, n](double f) { settings.progress((k + f) / n); }
                                                 : std::function<void(double)>{};
    try {
      const Scene v = with_method(scene, variants[k]);
      r.sliding = measure_sliding(v, samples, s);
      if (ghosting_time) {
        PipelineSettings p;
        p.time = *ghosting_time;
        p.resolution = settings.resolution;
        p.progress.cancel = settings.progress.cancel;
        const TexturedMesh mesh = build_textured_mesh(v, p);
        r.ghosting = ghosting(mesh.mesh, mesh.texturing, textures_at(load_textures(v), mesh.time));
      }
    } catch (const InputError& e) {
      r.available = false;
      r.error = e.what();
    }
    out.push_back(std::move(r));
  }
  return out;
}

}  // namespace blobtex

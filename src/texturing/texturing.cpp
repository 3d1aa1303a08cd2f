// The texturing methods of DESIGN §2: which particles to trace, against which support.
#include "blobtex/texturing.hpp"

#include "blobtex/blending.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <chrono>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>

namespace blobtex {

SupportSurface global_support(const Scene& scene, double time) {
  const auto& spec = scene.texturing.support;
  if (!spec) throw InputError(scene.file.string() + ": /texturing/support: the method needs a support surface");
  // A support that follows a node is carried by that node's motion (paper §4, Figure 4).
  const Affine carrier = scene.texturing.follow
                             ? node_to_world(scene.model, find_node(scene.model, *scene.texturing.follow), time)
                             : Affine::Identity();
  return SupportSurface(spec->shape, carrier * spec->transform.at(time));
}

bool periodic_u(const SupportShape& shape) { return !std::holds_alternative<PlaneShape>(shape); }
bool periodic_v(const SupportShape& shape) { return std::holds_alternative<TorusShape>(shape); }

bool has_texturing(const Scene& scene) {
  return scene.texturing.method == Method::color_blend || (scene.texturing.support && scene.texturing.texture);
}

void require_texturing(const Scene& scene) {
  // The loader refuses a texturing section of another method without both: here there is none.
  if (!has_texturing(scene))
    throw InputError(scene.file.string() + ": /texturing: rendering needs a texturing with a support and a texture" +
                     own_supports_note(scene.model, R"("texturing": {"method": "color-blend"})"));
}

namespace {
void used_textures(const Node& node, std::set<std::string>& out) {
  if (node.texture) out.insert(*node.texture);
  for (const Node& child : node.children) used_textures(child, out);
}
}  // namespace

std::set<std::string> used_texture_names(const Scene& scene) {
  std::set<std::string> used;
  if (scene.texturing.texture) used.insert(*scene.texturing.texture);
  used_textures(scene.model, used);
  return used;
}

TextureSet load_textures(const Scene& scene) {
  const std::set<std::string> used = used_texture_names(scene);
  TextureSet out;
  for (const auto& [name, spec] : scene.textures)
    if (used.count(name)) out.emplace(name, Texture(spec));
  return out;
}

TextureSet textures_at(const TextureSet& textures, double time) {
  TextureSet out;
  for (const auto& [name, texture] : textures)
    out.emplace(name, texture.spec().keys.empty() ? texture : texture.placed(texture.spec().at(time)));
  return out;
}

namespace {

struct Inherited {
  const SupportSpec* support = nullptr;
  Affine placement = Affine::Identity();
  const std::string* texture = nullptr;
  std::string pointer;
};

void collect_supports(const Scene& scene, const Node& node, const Affine& parent, Inherited inherited, double time,
                      std::vector<PrimitiveSupport>& out) {
  const Affine world = parent * node.transform.at(time);
  if (node.support) {
    inherited.support = &*node.support;
    inherited.placement = world * node.support->transform.at(time);
    inherited.pointer = (node.pointer.empty() ? std::string("/model") : node.pointer) + "/support";
  }
  if (node.texture) inherited.texture = &*node.texture;
  if (node.kind != NodeKind::primitive) {
    for (const Node& child : node.children) collect_supports(scene, child, world, inherited, time, out);
    return;
  }
  PrimitiveSupport p;
  if (inherited.support) {
    p.support = inherited.support;
    p.placement = inherited.placement;
    p.pointer = inherited.pointer;
  } else if (scene.texturing.support) {  // the fallback sits in the primitive's own frame
    p.support = &*scene.texturing.support;
    p.placement = world * scene.texturing.support->transform.at(time);
    p.pointer = "/texturing/support";
  }
  if (inherited.texture) p.texture = *inherited.texture;
  else if (scene.texturing.texture) p.texture = *scene.texturing.texture;
  if (!p.support || p.texture.empty())
    throw InputError(scene.file.string() + ": " + (node.pointer.empty() ? "/model" : node.pointer) +
                     ": color-blend needs a support and a texture for every primitive (its own, an "
                     "ancestor's, or texturing's)");
  out.push_back(std::move(p));
}

// Throws unless one of `supports` holds a point of the surface or lies inside the object. A
// support whose region holds no surface point lies either wholly inside the object (its point
// nearest any surface point is inside too) or wholly outside it. A cylinder is infinite for
// crossings but only its middle need be inside (a thin limb's own support): T's point nearest
// its own centre is tried as well.
void require_reachable(const Scene& scene, const Field& field, double time, std::span<const SupportSurface> supports,
                       std::span<const Vec3> surface, const std::string& pointer) {
  if (surface.empty() || supports.empty()) return;
  for (const SupportSurface& t : supports) {
    const Vec3 middle = t.closest_point(t.from_canonical(Vec3::Zero()));
    if (field.value(t.closest_point(surface[0])) > field.iso() || field.value(middle) > field.iso()) return;
  }
  std::atomic<bool> held{false};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, surface.size(), 4096), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end() && !held.load(std::memory_order_relaxed); ++i)
      for (const SupportSurface& t : supports)
        if (t.inside(surface[i])) held = true;
  });
  if (held) return;
  std::ostringstream at;
  at << time;
  throw InputError(scene.file.string() + ": " + pointer + ": the support neither encloses any of the surface nor lies " +
                   "inside it (at time " + at.str() + "): no particle could reach it");
}

Outcome worse(Outcome a, Outcome b) { return static_cast<int>(a) > static_cast<int>(b) ? a : b; }

// One particle of a batch with what its job points to (held choices, its own support).
struct TraceSlot {
  std::vector<int> held;
  std::optional<SupportSurface> support;
  TraceJob job;
};

constexpr std::size_t kTraceBatch = 64;  // consecutive starts lie close: one batch stays clustered

// Traces [0, count) in lockstep batches of kTraceBatch, in parallel: `make(index, slot)` fills a
// particle's slot, `store(index, result)` takes its result. Each result depends on its particle
// alone, so neither thread count nor batching changes any bit; the counts are integer sums.
template <class Make, class Store>
TraceCounts parallel_traces(std::size_t count, const TraceSettings& settings, const Progress& progress, Make&& make,
                            Store&& store) {
  std::mutex merge;
  TraceCounts total;
  std::size_t done = 0;
  const std::size_t batches = (count + kTraceBatch - 1) / kTraceBatch;
  tbb::parallel_for(std::size_t(0), batches, [&](std::size_t b) {
    progress.check();
    const std::size_t first = b * kTraceBatch, n = std::min(kTraceBatch, count - first);
    std::vector<TraceSlot> slots(n);
    std::vector<TraceJob> jobs(n);
    for (std::size_t m = 0; m < n; ++m) {
      make(first + m, slots[m]);
      jobs[m] = slots[m].job;
    }
    std::vector<TraceResult> results(n);
    trace_batch(jobs, settings, results);
    TraceCounts local;
    for (std::size_t m = 0; m < n; ++m) {
      local.add(results[m]);
      store(first + m, results[m]);
    }
    std::lock_guard lock(merge);
    total.add(local);
    done += n;
    progress(static_cast<double>(done) / static_cast<double>(count));
  });
  return total;
}

// Capacity for fault refinement's vertices (refine_faults), as the polygonizer leaves in the
// mesh: untouched, it costs address space only.
std::size_t with_slack(std::size_t points) { return points + points / 8 + 1024; }

UvLayer layer_for(const SupportShape& shape, std::string texture, int primitive, std::size_t points) {
  UvLayer layer;
  layer.uvs.reserve(with_slack(points));
  layer.texture = std::move(texture);
  layer.primitive = primitive;
  layer.periodic = periodic_u(shape);
  layer.poles = std::holds_alternative<SphereShape>(shape) || std::holds_alternative<CapsuleShape>(shape);
  layer.periodic_v = periodic_v(shape);
  layer.uvs.assign(points, Vec2::Zero());
  return layer;
}

TraceSettings trace_settings(const Scene& scene, const Field& field, const TexturingOptions& options) {
  TraceSettings s = resolve_trace_settings(scene.texturing, field.bounds().diagonal());
  s.record_path = options.record_paths;
  return s;
}

bool records(const TexturingOptions& o, std::size_t point) {
  return o.record_paths && point % static_cast<std::size_t>(std::max(1, o.path_every)) == 0;
}

void texture_single(const Scene& scene, const Field& field, double time, std::span<const Vec3> points,
                    const TexturingOptions& options, TexturingResult& result) {
  const SupportSurface support = global_support(scene, time);
  UvLayer layer = layer_for(support.shape(), scene.texturing.texture.value_or(""), -1, points.size());
  if (scene.texturing.method == Method::solid) {
    // A solid texture made of the 2D one extruded along the support's local z axis: the point's
    // position in the support's frame, x and y scaled so the support's size spans [0,1].
    layer.periodic = layer.poles = layer.periodic_v = false;
    const double r = support.size() / support.placement_scale();
    for (std::size_t i = 0; i < points.size(); ++i) {
      const Vec3 p = support.to_canonical(points[i]);
      layer.uvs[i] = Vec2(0.5 + 0.5 * p.x() / r, 0.5 + 0.5 * p.y() / r);
    }
    result.counts.reached = static_cast<long long>(points.size());
  } else if (scene.texturing.method == Method::projection) {
    // The support's parametrization is itself the radial (sphere, cylinder, torus) or orthogonal
    // (plane) projection, so reading it at the point is the projection baseline.
    for (std::size_t i = 0; i < points.size(); ++i) layer.uvs[i] = support.uv(points[i]);
    result.counts.reached = static_cast<long long>(points.size());
  } else {
    TraceSettings settings = trace_settings(scene, field, options);
    std::vector<std::vector<Vec3>> paths(options.record_paths ? points.size() : 0);
    const auto make = [&](std::size_t i, TraceSlot& slot) {
      slot.held = field.crease_choices(points[i]);
      slot.job = {points[i], {&field, -1, slot.held}, &support, records(options, i)};
    };
    layer.hits.reserve(with_slack(points.size()));
    layer.hits.resize(points.size());
    result.counts = parallel_traces(points.size(), settings, options.progress, make, [&](std::size_t i, TraceResult& t) {
      layer.uvs[i] = t.uv;
      layer.hits[i] = t.hit;
      result.outcomes[i] = t.outcome;
      if (records(options, i)) paths[i] = std::move(t.path);
    });
    for (std::size_t i = 0; i < paths.size(); ++i)
      if (!paths[i].empty()) result.trajectories.push_back({static_cast<int>(i), -1, std::move(paths[i])});
  }
  result.layers.push_back(std::move(layer));
}

void texture_color_blend(const Scene& scene, const Field& field, double time, std::span<const Vec3> points,
                         const TexturingOptions& options, TexturingResult& result) {
  const std::vector<PrimitiveSupport> prims = primitive_supports(scene, time);
  const int count = static_cast<int>(prims.size());
  const double eps = scene.texturing.contribution_epsilon;
  std::vector<SupportSurface> supports;
  for (const auto& p : prims) supports.emplace_back(p.support->shape, p.placement);
  // α_i at every start point, held fixed along the trajectories: the nonzero ones per point, and
  // a bit for each primitive with α_i > ε, which gets a particle (bits: K/8 bytes a point, not K).
  const std::size_t words = (static_cast<std::size_t>(count) + 63) / 64;
  std::vector<std::uint64_t> needed(points.size() * words, 0), held(points.size() * words, 0);
  std::vector<std::vector<float>> nonzero(points.size());  // per point: its α_i ≠ 0, i ascending
  tbb::parallel_for(std::size_t(0), points.size(), [&](std::size_t k) {
    std::vector<double> alpha(count);
    field.contributions(points[k], alpha);
    for (int i = 0; i < count; ++i) {
      if (alpha[i] == 0) continue;
      nonzero[k].push_back(static_cast<float>(alpha[i]));
      held[k * words + i / 64] |= std::uint64_t(1) << (i % 64);
      if (alpha[i] > eps) needed[k * words + i / 64] |= std::uint64_t(1) << (i % 64);
    }
  });
  if (options.triangles) {  // also trace where an interpolated weight reaches from a neighbour
    std::vector<std::uint64_t> grown = needed;
    for (const auto& t : *options.triangles)
      for (std::size_t w = 0; w < words; ++w) {
        const std::uint64_t any = needed[t[0] * words + w] | needed[t[1] * words + w] | needed[t[2] * words + w];
        for (int c = 0; c < 3; ++c) grown[t[c] * words + w] |= any;
      }
    needed.swap(grown);
  }
  // A sparse layer per primitive: the points where it weighs or is traced, in point order.
  result.layers.resize(count);
  std::vector<std::size_t> entries(count, 0);
  for (std::size_t k = 0; k < points.size(); ++k)
    for (std::size_t w = 0; w < words; ++w)
      for (std::uint64_t bits = held[k * words + w] | needed[k * words + w]; bits; bits &= bits - 1)
        ++entries[64 * w + std::countr_zero(bits)];
  tbb::parallel_for(0, count, [&](int i) {
    result.layers[i] = layer_for(prims[i].support->shape, prims[i].texture, i, entries[i]);
    result.layers[i].sparse = true;
    result.layers[i].points.reserve(entries[i]);
    result.layers[i].weights.assign(entries[i], 0.0f);
  });
  struct Job {
    int point, primitive;
    std::size_t entry;  // in the primitive's layer
  };
  std::vector<Job> jobs;  // primitives ascending per point
  for (std::size_t k = 0; k < points.size(); ++k) {
    std::size_t next = 0;  // in nonzero[k]
    for (std::size_t w = 0; w < words; ++w) {
      const std::uint64_t weighs = held[k * words + w], traced = needed[k * words + w];
      for (std::uint64_t bits = weighs | traced; bits; bits &= bits - 1) {
        const int i = static_cast<int>(64 * w) + std::countr_zero(bits);
        const std::uint64_t bit = std::uint64_t(1) << (i % 64);
        UvLayer& layer = result.layers[i];
        const std::size_t e = layer.points.size();
        layer.points.push_back(static_cast<int>(k));
        if (weighs & bit) layer.weights[e] = nonzero[k][next++];
        if (traced & bit) jobs.push_back({static_cast<int>(k), i, e});
      }
    }
  }
  const bool own = scene.texturing.effective_trace_field() == TraceField::own;
  const TraceSettings settings = trace_settings(scene, field, options);
  std::vector<Outcome> outcome(jobs.size(), Outcome::reached);
  std::vector<std::vector<Vec3>> paths(options.record_paths ? jobs.size() : 0);
  const auto make = [&](std::size_t j, TraceSlot& slot) {
    const auto [k, i, e] = jobs[j];
    if (!own) slot.held = field.crease_choices(points[k]);
    else if (const int piece = field.primitive_piece(i, points[k]); piece >= 0) slot.held = {piece};
    slot.job = {points[k], {&field, own ? i : -1, slot.held}, &supports[i], records(options, k)};
  };
  result.counts = parallel_traces(jobs.size(), settings, options.progress, make, [&](std::size_t j, TraceResult& t) {
    const auto [k, i, e] = jobs[j];
    result.layers[i].uvs[e] = t.uv;
    outcome[j] = t.outcome;
    if (records(options, k)) paths[j] = std::move(t.path);
  });
  result.primitive_particles.assign(count, 0);
  result.primitive_lost.assign(count, 0);
  for (std::size_t j = 0; j < jobs.size(); ++j) {
    const auto [k, i, e] = jobs[j];
    ++result.primitive_particles[i];
    result.primitive_lost[i] += outcome[j] == Outcome::lost;
    result.outcomes[k] = worse(result.outcomes[k], outcome[j]);
    if (!paths.empty() && !paths[j].empty()) result.trajectories.push_back({k, i, std::move(paths[j])});
  }
}

void texture_transform_blend(const Scene& scene, const Field& field, double time, std::span<const Vec3> points,
                             const TexturingOptions& options, TexturingResult& result) {
  const SupportSpec& spec = *scene.texturing.support;
  const Affine support_own = spec.transform.at(time);
  const int count = field.primitive_count();
  std::vector<Affine> transforms;
  for (int i = 0; i < count; ++i) transforms.push_back(field.primitive_to_world(i));
  UvLayer layer = layer_for(spec.shape, scene.texturing.texture.value_or(""), -1, points.size());
  const TraceSettings settings = trace_settings(scene, field, options);
  std::vector<BlendedTransform> blended(points.size());
  std::vector<std::vector<Vec3>> paths(options.record_paths ? points.size() : 0);
  const auto make = [&](std::size_t k, TraceSlot& slot) {
    std::vector<double> alpha(count);
    field.contributions(points[k], alpha);
    blended[k] = blend_transforms(transforms, alpha, scene.texturing.blend);
    // T moved by M_c; its canonical frame is M_c⁻¹ of the world, so uv is read at M_c⁻¹(hit).
    slot.support.emplace(spec.shape, blended[k].transform * support_own);
    slot.held = field.crease_choices(points[k]);
    slot.job = {points[k], {&field, -1, slot.held}, &*slot.support, records(options, k)};
  };
  layer.hits.reserve(with_slack(points.size()));
  layer.hits.resize(points.size());
  result.counts = parallel_traces(points.size(), settings, options.progress, make, [&](std::size_t k, TraceResult& t) {
    layer.uvs[k] = t.uv;
    layer.hits[k] = t.hit;
    result.outcomes[k] = t.outcome;
    if (records(options, k)) paths[k] = std::move(t.path);
  });
  for (std::size_t k = 0; k < points.size(); ++k) {
    result.blend.det_min = std::min(result.blend.det_min, blended[k].determinant);
    result.blend.det_max = std::max(result.blend.det_max, blended[k].determinant);
    result.blend.collapsed += blended[k].collapsed;
    if (!paths.empty() && !paths[k].empty()) result.trajectories.push_back({static_cast<int>(k), -1, std::move(paths[k])});
  }
  result.layers.push_back(std::move(layer));
}

}  // namespace

void require_reachable_supports(const Scene& scene, const Field& field, double time, std::span<const Vec3> surface) {
  switch (scene.texturing.method) {
    case Method::single: {
      const SupportSurface t = global_support(scene, time);
      require_reachable(scene, field, time, std::span(&t, 1), surface, "/texturing/support");
      break;
    }
    case Method::color_blend:
      for (const PrimitiveSupport& p : primitive_supports(scene, time)) {
        const SupportSurface t(p.support->shape, p.placement);
        require_reachable(scene, field, time, std::span(&t, 1), surface, p.pointer);
      }
      break;
    case Method::transform_blend:
      require_reachable(scene, field, time, carried_supports(scene, field, time), surface, "/texturing/support");
      break;
    case Method::projection:
    case Method::solid: break;  // no particles: any support gives a mapping
  }
}

std::vector<SupportSurface> carried_supports(const Scene& scene, const Field& field, double time) {
  if (!scene.texturing.support) global_support(scene, time);  // throws the clear error
  const SupportSpec& spec = *scene.texturing.support;
  std::vector<SupportSurface> copies;
  for (int i = 0; i < field.primitive_count(); ++i)
    copies.emplace_back(spec.shape, field.primitive_to_world(i) * spec.transform.at(time));
  return copies;
}

std::vector<PrimitiveSupport> primitive_supports(const Scene& scene, double time) {
  std::vector<PrimitiveSupport> out;
  collect_supports(scene, scene.model, Affine::Identity(), {}, time, out);
  return out;
}

TexturingResult compute_texture_coordinates(const Scene& scene, const Field& field, double time,
                                            std::span<const Vec3> points, const TexturingOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  TexturingResult result;
  result.outcomes.reserve(with_slack(points.size()));
  result.outcomes.assign(points.size(), Outcome::reached);
  switch (scene.texturing.method) {
    case Method::single:
    case Method::projection:
    case Method::solid: texture_single(scene, field, time, points, options, result); break;
    case Method::color_blend: texture_color_blend(scene, field, time, points, options, result); break;
    case Method::transform_blend:
      if (!scene.texturing.support) global_support(scene, time);  // throws the clear error
      texture_transform_blend(scene, field, time, points, options, result);
      break;
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace blobtex

#include "blobtex/texturing.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <mutex>

namespace blobtex {

SupportSurface global_support(const Scene& scene, double time) {
  const auto& spec = scene.texturing.support;
  if (!spec) throw InputError(scene.file.string() + ": /texturing/support: the method needs a support surface");
  return SupportSurface(spec->shape, spec->transform.at(time));
}

bool periodic_u(const SupportShape& shape) { return !std::holds_alternative<PlaneShape>(shape); }

std::map<std::string, Texture> load_textures(const Scene& scene) {
  std::map<std::string, Texture> out;
  for (const auto& [name, spec] : scene.textures) out.emplace(name, Texture(spec));
  return out;
}

namespace {

const char* method_name(Method m) {
  switch (m) {
    case Method::single: return "single";
    case Method::color_blend: return "color-blend";
    case Method::transform_blend: return "transform-blend";
    case Method::projection: return "projection";
    case Method::solid: return "solid";
  }
  return "?";
}

// Runs `body(i)` for every point in parallel chunks, reporting progress and honouring cancel.
template <class Body>
void for_points(std::size_t count, const Progress& progress, Body&& body) {
  std::atomic<std::size_t> done{0};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, 256), [&](const tbb::blocked_range<std::size_t>& r) {
    progress.check();
    for (std::size_t i = r.begin(); i != r.end(); ++i) body(i);
    const std::size_t now = done.fetch_add(r.size()) + r.size();
    progress(static_cast<double>(now) / static_cast<double>(count));
  });
}

}  // namespace

TexturingResult compute_texture_coordinates(const Scene& scene, const Field& field, double time,
                                            std::span<const Vec3> points, const TexturingOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const Method method = scene.texturing.method;
  if (method == Method::color_blend || method == Method::transform_blend || method == Method::solid)
    throw InputError(scene.file.string() + ": /texturing/method: '" + method_name(method) +
                     "' is not available in this build yet (use single or projection)");
  const SupportSurface support = global_support(scene, time);
  TexturingResult result;
  result.uvs.resize(points.size());
  result.outcomes.assign(points.size(), Outcome::reached);
  if (options.record_paths) result.paths.resize(points.size());

  if (method == Method::projection) {
    // The support's parametrization is itself a radial (sphere, cylinder) or orthogonal (plane)
    // projection, so reading it at the point is the projection baseline.
    for_points(points.size(), options.progress, [&](std::size_t i) { result.uvs[i] = support.uv(points[i]); });
    result.counts.reached = static_cast<long long>(points.size());
  } else {
    TraceSettings settings = resolve_trace_settings(scene.texturing, field.bounds().diagonal());
    settings.record_path = options.record_paths;
    const ParticleTracer tracer({&field}, support, settings);
    std::mutex merge;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 64), [&](const tbb::blocked_range<std::size_t>& r) {
      options.progress.check();
      TraceCounts local;
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        TraceResult t = tracer.trace(points[i]);
        result.uvs[i] = t.uv;
        result.outcomes[i] = t.outcome;
        local.add(t);
        if (options.record_paths) result.paths[i] = std::move(t.path);
      }
      std::lock_guard lock(merge);
      result.counts.add(local);
      options.progress(static_cast<double>(result.counts.particles()) / static_cast<double>(points.size()));
    });
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace blobtex

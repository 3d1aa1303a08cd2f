// Fault refinement: halving the edges across which neighbouring particles part (texturing.hpp).
#include "blobtex/texturing.hpp"
#include "mesh/edge_split.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdint>
#include <unordered_map>

namespace blobtex {

namespace {

using mesh_detail::edge_key;
using mesh_detail::key_first;
using mesh_detail::key_second;
using mesh_detail::split_triangles;

// Support distance per unit length along an edge: how far the mapping stretches it.
double spread(const TriangleMesh& mesh, const std::vector<Vec3>& hits, std::uint64_t k) {
  const int a = key_first(k), b = key_second(k);
  const double length = (mesh.positions[a] - mesh.positions[b]).norm();
  return length > 0 ? (hits[a] - hits[b]).norm() / length : 0;
}

// Whether an end of the edge lost its particle: its hit is only T's point nearest the start, so
// the edge's spread says nothing of a fault (and particles near lost ones tend to be lost, dearly).
bool lost(const TexturingResult& texturing, std::uint64_t k) {
  return texturing.outcomes[key_first(k)] == Outcome::lost || texturing.outcomes[key_second(k)] == Outcome::lost;
}

// The median spread of the triangles' edges, from at most 8192 of them evenly spread over the
// mesh (an edge inside counts from both its triangles).
double median_spread(const TriangleMesh& mesh, const std::vector<Vec3>& hits) {
  const std::size_t edges = 3 * mesh.triangles.size(), stride = std::max<std::size_t>(1, edges / 8192);
  std::vector<double> v;
  for (std::size_t e = 0; e < edges; e += stride) {
    const auto& t = mesh.triangles[e / 3];
    const int c = static_cast<int>(e % 3);
    v.push_back(spread(mesh, hits, edge_key(t[c], t[(c + 1) % 3])));
  }
  if (v.empty()) return 0;
  auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// A new vertex: the edge's midpoint moved onto S (kept in place if Newton wanders off further
// than the edge is long), with the outward normal there (the ends' mean where ∇F vanishes).
void midpoint_vertex(const Field& field, const TriangleMesh& mesh, std::uint64_t k, Vec3& position, Vec3& normal) {
  const int a = key_first(k), b = key_second(k);
  const Vec3 mid = 0.5 * (mesh.positions[a] + mesh.positions[b]);
  const Vec3 moved = project_to_surface(field, mid, 6);
  const double length = (mesh.positions[a] - mesh.positions[b]).norm();
  position = moved.allFinite() && (moved - mid).norm() <= length ? moved : mid;
  const Vec3 g = field.sample(position).gradient;
  const double n = g.norm();
  if (std::isfinite(n) && n > 0) normal = -g / n;
  else normal = (mesh.normals[a] + mesh.normals[b]).normalized();
}

// A level's candidates: the active triangles' edges with a new end (index ≥ fresh), no lost end
// and a spread above the threshold, each once, in key order.
std::vector<std::uint64_t> fault_candidates(const TriangleMesh& mesh, const TexturingResult& texturing,
                                            const std::vector<int>& active, int fresh, double threshold) {
  const std::vector<Vec3>& hits = texturing.layers[0].hits;
  std::vector<std::uint64_t> candidates;
  for (int f : active) {
    const auto& t = mesh.triangles[f];
    for (int c = 0; c < 3; ++c) {
      const std::uint64_t k = edge_key(t[c], t[(c + 1) % 3]);
      if ((key_first(k) >= fresh || key_second(k) >= fresh) && !lost(texturing, k) && spread(mesh, hits, k) > threshold)
        candidates.push_back(k);
    }
  }
  std::sort(candidates.begin(), candidates.end());
  candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
  return candidates;
}

// The candidates along which the mapping is not linear (their midpoint's particle lands off the
// chord), each appended as a new vertex with its particle's results; edge key → new vertex.
std::unordered_map<std::uint64_t, int> keep_nonlinear(const std::vector<std::uint64_t>& candidates,
                                                      const std::vector<Vec3>& points, const std::vector<Vec3>& normals,
                                                      const TexturingResult& traced, const FaultRefinement& settings,
                                                      TriangleMesh& mesh, TexturingResult& texturing) {
  UvLayer& layer = texturing.layers[0];
  const UvLayer& got = traced.layers.at(0);
  std::unordered_map<std::uint64_t, int> mid;
  for (std::size_t c = 0; c < candidates.size(); ++c) {
    const int a = key_first(candidates[c]), b = key_second(candidates[c]);
    const Vec3 chord_mean = 0.5 * (layer.hits[a] + layer.hits[b]);
    const double span = (layer.hits[a] - layer.hits[b]).norm();
    if (traced.outcomes[c] == Outcome::lost) continue;  // its hit says nothing of the mapping
    if (!((got.hits[c] - chord_mean).norm() > settings.deviation * span)) continue;  // linear enough
    mid.emplace(candidates[c], static_cast<int>(mesh.positions.size()));
    mesh.positions.push_back(points[c]);
    mesh.normals.push_back(normals[c]);
    if (!mesh.sheet_normals.empty()) mesh.sheet_normals.push_back({Vec3::Zero(), Vec3::Zero()});
    layer.uvs.push_back(got.uvs[c]);
    if (!mesh.uvs.empty()) mesh.uvs.push_back(got.uvs[c]);
    layer.hits.push_back(got.hits[c]);
    texturing.outcomes.push_back(traced.outcomes[c]);
  }
  return mid;
}

// The active triangles with an edge the next level would test, ascending.
std::vector<int> straddling(const TriangleMesh& mesh, const TexturingResult& texturing, const std::vector<int>& active,
                            int fresh, double threshold) {
  const std::vector<std::uint64_t> across = fault_candidates(mesh, texturing, active, fresh, threshold);
  std::vector<int> out;
  for (int f : active) {
    const auto& t = mesh.triangles[f];
    for (int c = 0; c < 3; ++c)
      if (std::binary_search(across.begin(), across.end(), edge_key(t[c], t[(c + 1) % 3]))) {
        out.push_back(f);
        break;
      }
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

FaultStats refine_faults(const Scene& scene, const Field& field, double time, TriangleMesh& mesh,
                         TexturingResult& texturing, const FaultRefinement& settings) {
  const auto start = std::chrono::steady_clock::now();
  FaultStats stats;
  if (settings.levels <= 0 || texturing.layers.size() != 1) return stats;
  UvLayer& layer = texturing.layers[0];
  if (layer.hits.size() != mesh.positions.size() || layer.uvs.size() != mesh.positions.size()) return stats;

  // The mapping's usual stretch: the median over (a sample of) the unrefined mesh's edges.
  // A level looks only at its active triangles: at first all, then those the previous level
  // made, as only their edges are new; an edge that passed once is not tested again.
  const double threshold = settings.screen * median_spread(mesh, layer.hits);
  std::vector<int> active(mesh.triangles.size());
  for (std::size_t f = 0; f < active.size(); ++f) active[f] = static_cast<int>(f);
  int fresh = 0;  // vertices from this index on were added by the previous level
  const double budget = settings.budget * static_cast<double>(mesh.positions.size());
  bool settled = threshold <= 0;  // whether the last level found no edge still across a fault
  for (int level = 0; level < settings.levels && !settled; ++level) {
    if (static_cast<double>(stats.vertices_added) > budget) break;
    settings.progress.check();
    const std::vector<std::uint64_t> candidates = fault_candidates(mesh, texturing, active, fresh, threshold);
    settled = candidates.empty();
    if (settled) break;

    std::vector<Vec3> points(candidates.size()), normals(candidates.size());
    tbb::parallel_for(std::size_t(0), candidates.size(),
                      [&](std::size_t c) { midpoint_vertex(field, mesh, candidates[c], points[c], normals[c]); });
    TexturingOptions options;
    options.progress.cancel = settings.progress.cancel;
    TexturingResult traced = compute_texture_coordinates(scene, field, time, points, options);
    texturing.counts.add(traced.counts);
    stats.tested += static_cast<long long>(candidates.size());

    const std::unordered_map<std::uint64_t, int> mid =
        keep_nonlinear(candidates, points, normals, traced, settings, mesh, texturing);
    settled = mid.empty();
    if (settled) break;
    fresh = static_cast<int>(mesh.positions.size() - mid.size());
    active = split_triangles(mesh, active, mid);
    stats.split += static_cast<long long>(mid.size());
    stats.vertices_added += static_cast<long long>(mid.size());
    ++stats.levels;
  }
  if (!settled && stats.levels > 0) stats.straddling = straddling(mesh, texturing, active, fresh, threshold);
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

}  // namespace blobtex

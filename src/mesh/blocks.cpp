// Arenas, and the assembly of the blocks' outputs into the mesh.
#include "mesh/blocks.hpp"

#include "common/huge_pages.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <climits>
#include <memory>
#include <new>
#include <mutex>
#include <stdexcept>

namespace blobtex::mesh_detail {
namespace {

class ArenaPool {
 public:
  std::unique_ptr<Arena> take() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (free_.empty()) return std::make_unique<Arena>();
    std::unique_ptr<Arena> a = std::move(free_.back());
    free_.pop_back();
    return a;
  }
  // Called while unwinding too: when the list cannot grow, the arena is freed instead.
  void give(std::unique_ptr<Arena> a) noexcept {
    a->clear();
    std::lock_guard<std::mutex> lock(mutex_);
    try {
      free_.push_back(std::move(a));
    } catch (const std::bad_alloc&) {
    }
  }

 private:
  std::mutex mutex_;
  std::vector<std::unique_ptr<Arena>> free_;
};

ArenaPool& pool() {
  static ArenaPool p;
  return p;
}

template <class T>
void reserve_huge(std::vector<T>& v, size_t n) {
  if (v.capacity() >= n) return;  // already there (and touched, when reused)
  v.reserve(n);
  detail::advise_huge_pages(v.data(), v.capacity() * sizeof(T));
}

template <class T>
void append(std::vector<T>& to, const std::vector<T>& from) {
  to.insert(to.end(), from.begin(), from.end());
}

// Global index of every foreign vertex a block references, through its owner's sorted keys.
void resolve_foreign(const BlockResult& block, const std::vector<long long>& ids,
                     const std::vector<BlockResult>& results, const std::vector<long long>& offsets,
                     std::vector<int>& out) {
  const std::span<const ForeignEdge> foreign = block.foreign();
  out.resize(foreign.size());
  long long last_owner = -1;  // consecutive edges mostly share their owner: look it up once
  size_t o = 0;
  for (size_t f = 0; f < foreign.size(); ++f) {
    const long long key = foreign[f].key, id = foreign[f].owner;
    if (id != last_owner) {
      const auto owner = std::lower_bound(ids.begin(), ids.end(), id);
      if (owner == ids.end() || *owner != id) throw std::logic_error("polygonize: owner block not processed");
      o = owner - ids.begin(), last_owner = id;
    }
    const std::span<const std::pair<long long, int>> keys = results[o].keys();
    const auto hit = std::lower_bound(keys.begin(), keys.end(), std::pair<long long, int>{key, INT_MIN});
    if (hit == keys.end() || hit->first != key) throw std::logic_error("polygonize: shared edge vertex missing");
    out[f] = static_cast<int>(offsets[o] + hit->second);
  }
}

}  // namespace

void Arena::reserve(size_t vertices, size_t triangle_count) {
  reserve_huge(positions, vertices), reserve_huge(normals, vertices), reserve_huge(keys, vertices);
  reserve_huge(foreign, vertices), reserve_huge(triangles, triangle_count);
}

Arena* take_arena() { return pool().take().release(); }
void give_arena(Arena* arena) { pool().give(std::unique_ptr<Arena>(arena)); }

BlockResult commit(const BlockOutput& out, Arena& arena) {
  BlockResult r;
  r.arena = &arena;
  r.vertex0 = arena.positions.size(), r.vertex_count = out.positions.size();
  r.key0 = arena.keys.size(), r.key_count = out.keys.size();
  r.foreign0 = arena.foreign.size(), r.foreign_count = out.foreign.size();
  r.triangle0 = arena.triangles.size(), r.triangle_count = out.triangles.size();
  append(arena.positions, out.positions);
  append(arena.normals, out.normals);
  append(arena.keys, out.keys);
  append(arena.foreign, out.foreign);
  append(arena.triangles, out.triangles);
  r.cells = out.cells, r.evaluations = out.evaluations, r.flat_normals = out.flat_normals;
  return r;
}

TriangleMesh assemble(const std::vector<long long>& ids, const std::vector<BlockResult>& results) {
  const size_t n = results.size();
  std::vector<long long> vertex_offset(n + 1, 0), triangle_offset(n + 1, 0);
  for (size_t b = 0; b < n; ++b) {
    vertex_offset[b + 1] = vertex_offset[b] + static_cast<long long>(results[b].vertex_count);
    triangle_offset[b + 1] = triangle_offset[b] + static_cast<long long>(results[b].triangle_count);
  }
  if (vertex_offset[n] > INT_MAX) throw RunError("polygonize: mesh too large (over 2^31 vertices)");
  TriangleMesh mesh;
  // Eigen vectors stay uninitialized here: their pages are first touched by the parallel copy,
  // as huge pages where the kernel has them.
  // Capacity to spare for fault refinement's vertices (refine_faults): never touched unless
  // used, so it costs address space only, and spares that step a copy into fresh pages.
  const auto slack = [](long long count) { return static_cast<size_t>(count + count / 8 + 1024); };
  mesh.positions.reserve(slack(vertex_offset[n]));
  mesh.normals.reserve(slack(vertex_offset[n]));
  mesh.triangles.reserve(slack(2 * triangle_offset[n]) / 2);
  mesh.positions.resize(vertex_offset[n]);
  mesh.normals.resize(vertex_offset[n]);
  mesh.triangles.resize(triangle_offset[n]);
  detail::advise_huge_pages(mesh.positions.data(), mesh.positions.size() * sizeof(Vec3));
  detail::advise_huge_pages(mesh.normals.data(), mesh.normals.size() * sizeof(Vec3));
  detail::advise_huge_pages(mesh.triangles.data(), mesh.triangles.size() * sizeof(Eigen::Vector3i));
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 16), [&](const tbb::blocked_range<size_t>& range) {
    std::vector<int> foreign;
    for (size_t b = range.begin(); b != range.end(); ++b) {
      const BlockResult& r = results[b];
      std::copy(r.positions().begin(), r.positions().end(), mesh.positions.begin() + vertex_offset[b]);
      std::copy(r.normals().begin(), r.normals().end(), mesh.normals.begin() + vertex_offset[b]);
      resolve_foreign(r, ids, results, vertex_offset, foreign);
      const auto global = [&](int ref) { return ref >= 0 ? static_cast<int>(vertex_offset[b] + ref) : foreign[-1 - ref]; };
      const std::span<const Eigen::Vector3i> tris = r.triangles();
      for (size_t t = 0; t < tris.size(); ++t)
        mesh.triangles[triangle_offset[b] + t] = {global(tris[t][0]), global(tris[t][1]), global(tris[t][2])};
    }
  });
  return mesh;
}

void fix_flat_normals(TriangleMesh& mesh) {
  std::vector<Vec3> sum(mesh.positions.size(), Vec3::Zero());
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const Vec3 n = (mesh.positions[t[1]] - mesh.positions[t[0]]).cross(mesh.positions[t[2]] - mesh.positions[t[0]]);
    for (int c = 0; c < 3; ++c)
      if (mesh.normals[t[c]].isZero(0)) sum[t[c]] += n;
  }
  for (size_t v = 0; v < mesh.positions.size(); ++v) {
    if (!mesh.normals[v].isZero(0)) continue;
    const double len = sum[v].norm();
    mesh.normals[v] = len > 0 ? Vec3(sum[v] / len) : Vec3::UnitZ();
  }
}

}  // namespace blobtex::mesh_detail

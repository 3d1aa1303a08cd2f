// Private to the polygonizer: the block grid, what each block produces, and the assembly of
// the blocks' outputs into one welded mesh.
#pragma once

#include "blobtex/mesh.hpp"

#include <array>
#include <span>
#include <utility>
#include <vector>

namespace blobtex::mesh_detail {

constexpr int kBlock = 16;  // cells per block side

struct Grid {
  Vec3 origin = Vec3::Zero();
  double h = 1;
  std::array<long long, 3> cells{};   // cells per axis
  std::array<long long, 3> blocks{};  // blocks per axis

  // Every sample position is computed by this one expression, so shared samples agree bitwise.
  Vec3 point(long long i, long long j, long long k) const {
    return {origin.x() + h * double(i), origin.y() + h * double(j), origin.z() + h * double(k)};
  }
  long long edge_key(long long i, long long j, long long k, int axis) const {
    return ((k * (cells[1] + 1) + j) * (cells[0] + 1) + i) * 3 + axis;
  }
  // The block owning a corner index on an axis (the last block also owns the grid's far face).
  long long owner(int axis, long long index) const { return std::min(index / kBlock, blocks[axis] - 1); }
  long long block_id(long long bx, long long by, long long bz) const { return (bz * blocks[1] + by) * blocks[0] + bx; }
  long long cells_total() const { return cells[0] * cells[1] * cells[2]; }
};

// An edge whose vertex another block owns: its key, and the id of the block that owns it.
struct ForeignEdge {
  long long key, owner;
};

// What one block produces, as it is produced (per thread, reused). Vertex references r ≥ 0 are
// this block's vertices; r < 0 names foreign[−1 − r], an edge whose vertex another block owns.
struct BlockOutput {
  std::vector<Vec3> positions, normals;
  std::vector<std::pair<long long, int>> keys;  // owned edge key → local vertex, sorted; only
                                                // the edges other blocks can meet (low faces)
  std::vector<ForeignEdge> foreign;
  std::vector<Eigen::Vector3i> triangles;
  long long cells = 0, evaluations = 0;
  bool flat_normals = false;  // some normal could not come from ∇F

  void clear() {
    positions.clear(), normals.clear(), keys.clear(), foreign.clear(), triangles.clear();
    cells = evaluations = 0;
    flat_normals = false;
  }
};

// Where the blocks one thread processed keep their output until assembly. Arenas come from a
// pool and go back to it after each call, so that later calls reuse their memory.
struct Arena {
  std::vector<Vec3> positions, normals;
  std::vector<std::pair<long long, int>> keys;
  std::vector<ForeignEdge> foreign;
  std::vector<Eigen::Vector3i> triangles;

  void clear() { positions.clear(), normals.clear(), keys.clear(), foreign.clear(), triangles.clear(); }
  // Room for a share of the mesh, backed by huge pages where it is new (advise_huge_pages).
  void reserve(size_t vertices, size_t triangle_count);
};
Arena* take_arena();
void give_arena(Arena* arena);  // cleared, kept for the next call

// One block's output, as ranges of its thread's arena.
struct BlockResult {
  const Arena* arena = nullptr;
  size_t vertex0 = 0, vertex_count = 0, key0 = 0, key_count = 0, foreign0 = 0, foreign_count = 0, triangle0 = 0,
         triangle_count = 0;
  long long cells = 0, evaluations = 0;
  bool flat_normals = false;

  std::span<const Vec3> positions() const { return {arena->positions.data() + vertex0, vertex_count}; }
  std::span<const Vec3> normals() const { return {arena->normals.data() + vertex0, vertex_count}; }
  std::span<const std::pair<long long, int>> keys() const { return {arena->keys.data() + key0, key_count}; }
  std::span<const ForeignEdge> foreign() const { return {arena->foreign.data() + foreign0, foreign_count}; }
  std::span<const Eigen::Vector3i> triangles() const { return {arena->triangles.data() + triangle0, triangle_count}; }
};

// Appends a block's output to the arena.
BlockResult commit(const BlockOutput& out, Arena& arena);

// The blocks' outputs (results[b] of block ids[b], ids ascending) as one mesh, vertices in
// block order; shared edge vertices are resolved through their owners' keys.
TriangleMesh assemble(const std::vector<long long>& ids, const std::vector<BlockResult>& results);

// Where ∇F vanished, the area-weighted normal of the surrounding triangles.
void fix_flat_normals(TriangleMesh& mesh);

}  // namespace blobtex::mesh_detail

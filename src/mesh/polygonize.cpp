// Marching cubes over a uniform grid, processed in blocks that some primitive's support
// reaches; ambiguous faces resolved by the asymptotic decider (cube_table.hpp).
#include "blobtex/mesh.hpp"
#include "mesh/cube_table.hpp"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace blobtex {
namespace {

using namespace mesh_detail;

constexpr int kBlock = 16;      // cells per block side
constexpr int kRootSteps = 4;   // Illinois steps on a crossed edge before Newton projection
constexpr int kUnset = INT_MIN;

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
  long long owner_of_key(long long key) const {
    long long corner = key / 3;
    const long long i = corner % (cells[0] + 1);
    corner /= cells[0] + 1;
    const long long j = corner % (cells[1] + 1), k = corner / (cells[1] + 1);
    return block_id(owner(0, i), owner(1, j), owner(2, k));
  }
  long long cells_total() const { return cells[0] * cells[1] * cells[2]; }
};

// A grid with cubic cells, centred on the box, `resolution` cells along its longest side.
std::optional<Grid> make_grid(const Field& field, const PolygonizeSettings& settings) {
  if (settings.resolution < 1)
    throw InputError("mesh resolution must be at least 1, got " + std::to_string(settings.resolution));
  const Aabb box = settings.bounds ? *settings.bounds : field.bounds();
  if (box.empty() || !box.size().allFinite()) return std::nullopt;
  const double longest = box.size().maxCoeff();
  if (!(longest > 0)) return std::nullopt;
  const int pad = settings.bounds ? 0 : 1;
  Grid grid;
  grid.h = longest / std::max(settings.resolution - 2 * pad, 1);
  for (int a = 0; a < 3; ++a) {
    const long long inner = std::max(1LL, static_cast<long long>(std::ceil(box.size()[a] / grid.h - 1e-9)));
    grid.cells[a] = inner + 2 * pad;
    grid.blocks[a] = (grid.cells[a] + kBlock - 1) / kBlock;
    grid.origin[a] = box.center()[a] - 0.5 * grid.h * double(grid.cells[a]);
  }
  return grid;
}

// Blocks whose box meets some primitive's support box, in block-id order. Outside every
// support F_c = 0 < iso, so no other block can hold an inside corner.
std::vector<long long> active_blocks(const Field& field, const Grid& grid) {
  std::vector<long long> ids;
  if (!(field.iso() > 0)) {  // F = 0 counts as inside: the surface may be anywhere
    ids.resize(grid.blocks[0] * grid.blocks[1] * grid.blocks[2]);
    std::iota(ids.begin(), ids.end(), 0LL);
    return ids;
  }
  const double side = kBlock * grid.h;
  const auto block_index = [&](double x, int a) {  // clamped in floating point: boxes may be infinite
    const double q = std::floor((x - grid.origin[a]) / side);
    return q > 0 ? static_cast<long long>(std::min(q, double(grid.blocks[a] - 1))) : 0LL;
  };
  for (int p = 0; p < field.primitive_count(); ++p) {
    const Aabb b = field.primitive_bounds(p);
    if (b.empty()) continue;
    std::array<long long, 3> lo{}, hi{};
    bool overlaps = true;
    for (int a = 0; a < 3; ++a) {
      const double far = grid.origin[a] + grid.h * double(grid.cells[a]);
      if (b.max[a] < grid.origin[a] || b.min[a] > far) overlaps = false;
      lo[a] = block_index(b.min[a], a);
      hi[a] = block_index(b.max[a], a);
    }
    if (!overlaps) continue;
    for (long long z = lo[2]; z <= hi[2]; ++z)
      for (long long y = lo[1]; y <= hi[1]; ++y)
        for (long long x = lo[0]; x <= hi[0]; ++x) ids.push_back(grid.block_id(x, y, z));
  }
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  return ids;
}

// What one block produced. Vertex references r ≥ 0 are this block's vertices; r < 0 names
// foreign[−1 − r], the key of an edge whose vertex another block owns.
struct BlockResult {
  std::vector<Vec3> positions, normals;
  std::vector<std::pair<long long, int>> keys;  // owned edge key → local vertex, sorted
  std::vector<long long> foreign;
  std::vector<Eigen::Vector3i> triangles;
  long long cells = 0, evaluations = 0;
  bool flat_normals = false;  // some normal could not come from ∇F
};

struct Scratch {
  std::vector<Vec3> points;             // samples to evaluate, and where they go in `values`
  std::vector<int> where;
  std::vector<double> batch, values;
  std::vector<Aabb> boxes;              // support boxes meeting the block
  std::vector<std::pair<double, double>> spans;
  std::vector<int> slots = std::vector<int>((kBlock + 1) * (kBlock + 1) * (kBlock + 1) * 3, kUnset);
  std::vector<int> touched;
};

double triangle_quality(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double l2 = (b - a).squaredNorm() + (c - b).squaredNorm() + (a - c).squaredNorm();
  return l2 > 0 ? 2 * std::sqrt(3.0) * (b - a).cross(c - a).norm() / l2 : 0;
}

class BlockMesher {
 public:
  BlockMesher(const Field& field, const Grid& grid, const PolygonizeSettings& settings, Scratch& scratch,
              BlockResult& out, long long block)
      : field_(field), grid_(grid), settings_(settings), s_(scratch), out_(out) {
    long long rest = block;
    for (int a = 0; a < 3; ++a) {
      block_[a] = rest % grid.blocks[a];
      rest /= grid.blocks[a];
      first_[a] = block_[a] * kBlock;
      n_[a] = static_cast<int>(std::min<long long>(kBlock, grid.cells[a] - first_[a]));
    }
    stride_y_ = n_[0] + 1;
    stride_z_ = stride_y_ * (n_[1] + 1);
  }

  void run() {
    if (sample())
      for (int k = 0; k < n_[2]; ++k)
        for (int j = 0; j < n_[1]; ++j) row(j, k);
    for (int slot : s_.touched) s_.slots[slot] = kUnset;
    s_.touched.clear();
    std::sort(out_.keys.begin(), out_.keys.end());
    out_.cells = static_cast<long long>(n_[0]) * n_[1] * n_[2];
  }

 private:
  int sample_index(int i, int j, int k) const { return i + stride_y_ * j + stride_z_ * k; }
  int corner_index(int base, int c) const { return base + (c & 1) + stride_y_ * (c >> 1 & 1) + stride_z_ * (c >> 2); }

  // The block's (n+1)³ corner values, minus iso. A sample outside every support box is
  // F = 0 without evaluation (a rule of position alone, so neighbouring blocks agree); the
  // others go to the field in one batch. False when all samples are on one side.
  bool sample() {
    const int count = stride_z_ * (n_[2] + 1);
    s_.values.assign(count, -field_.iso());
    s_.points.clear();
    s_.where.clear();
    const Aabb block{grid_.point(first_[0], first_[1], first_[2]),
                     grid_.point(first_[0] + n_[0], first_[1] + n_[1], first_[2] + n_[2])};
    s_.boxes.clear();
    for (int p = 0; p < field_.primitive_count(); ++p) {
      const Aabb b = field_.primitive_bounds(p);
      if (!b.empty() && b.overlaps(block)) s_.boxes.push_back(b);
    }
    if (!(field_.iso() > 0)) s_.boxes.assign(1, block);  // F = 0 is inside: evaluate everything
    for (int k = 0; k <= n_[2]; ++k)
      for (int j = 0; j <= n_[1]; ++j) {
        const Vec3 row = grid_.point(first_[0], first_[1] + j, first_[2] + k);
        s_.spans.clear();  // x-ranges of the boxes this row passes through
        for (const Aabb& b : s_.boxes)
          if (b.min.y() <= row.y() && row.y() <= b.max.y() && b.min.z() <= row.z() && row.z() <= b.max.z())
            s_.spans.emplace_back(b.min.x(), b.max.x());
        if (s_.spans.empty()) continue;
        for (int i = 0; i <= n_[0]; ++i) {
          const Vec3 p = grid_.point(first_[0] + i, first_[1] + j, first_[2] + k);
          for (const auto& [lo, hi] : s_.spans)
            if (lo <= p.x() && p.x() <= hi) {
              s_.points.push_back(p);
              s_.where.push_back(sample_index(i, j, k));
              break;
            }
        }
      }
    s_.batch.resize(s_.points.size());
    field_.values(s_.points, s_.batch);
    int inside = 0;
    for (size_t m = 0; m < s_.where.size(); ++m) {
      s_.values[s_.where[m]] = s_.batch[m] - field_.iso();
      inside += s_.values[s_.where[m]] > 0;
    }
    out_.evaluations += static_cast<long long>(s_.points.size());
    const int outside = count - inside;
    return inside > 0 && outside > 0;
  }

  // Asymptotic decider: are the inside corners of an ambiguous face joined through it?
  bool joined(int base, int f) const {
    const auto& q = face_corners()[f];
    const double v00 = s_.values[corner_index(base, q[0])], v10 = s_.values[corner_index(base, q[1])];
    const double v01 = s_.values[corner_index(base, q[2])], v11 = s_.values[corner_index(base, q[3])];
    const double num = v00 * v11 - v10 * v01, den = v00 + v11 - v10 - v01;
    return (num > 0 && den > 0) || (num < 0 && den < 0);  // bilinear saddle value > 0
  }

  // The cells of one x-row: each corner column's 4 inside bits are read once, not per cell.
  void row(int j, int k) {
    static constexpr std::array<int, 16> spread = [] {  // column bit b → corner bit 2b (x = 0)
      std::array<int, 16> out{};
      for (int m = 0; m < 16; ++m)
        for (int b = 0; b < 4; ++b) out[m] |= (m >> b & 1) << (2 * b);
      return out;
    }();
    const double* v = s_.values.data() + sample_index(0, j, k);
    const auto column = [&](int i) {
      return int(v[i] > 0) | int(v[i + stride_y_] > 0) << 1 | int(v[i + stride_z_] > 0) << 2 |
             int(v[i + stride_y_ + stride_z_] > 0) << 3;
    };
    int left = column(0);
    for (int i = 0; i < n_[0]; ++i) {
      const int right = column(i + 1);
      const int config = spread[left] | spread[right] << 1;
      left = right;
      if (config != 0 && config != 255) cell(i, j, k, config);
    }
  }

  void cell(int i, int j, int k, int config) {
    const int base = sample_index(i, j, k);
    int joined_mask = 0;
    for (int amb = ambiguous_faces(config), f = 0; amb; amb >>= 1, ++f)
      if ((amb & 1) && joined(base, f)) joined_mask |= 1 << f;
    const CubeCase& cc = cube_case(config, joined_mask);
    const std::uint8_t* edges = cc.edges.data();
    for (int l = 0; l < cc.loop_count; ++l) {
      std::array<int, 12> refs;
      std::array<Vec3, 12> guess;
      const int m = cc.loop_length[l];
      for (int v = 0; v < m; ++v) refs[v] = edge_vertex(i, j, k, base, edges[v], guess[v]);
      triangulate(refs.data(), guess.data(), m, cc.apex_mask[l], i, j, k);
      edges += m;
    }
  }

  // The vertex of a cell's edge: looked up, created (owned edge) or referenced (foreign edge).
  // `guess` gets the linear-interpolation point, used to choose the triangulation.
  int edge_vertex(int i, int j, int k, int base, int e, Vec3& guess) {
    const CubeEdge& edge = cube_edges()[e];
    const std::array<int, 3> lc{i + (edge.corner0 & 1), j + (edge.corner0 >> 1 & 1), k + (edge.corner0 >> 2)};
    const std::array<long long, 3> gc{first_[0] + lc[0], first_[1] + lc[1], first_[2] + lc[2]};
    const double f0 = s_.values[corner_index(base, edge.corner0)], f1 = s_.values[corner_index(base, edge.corner1)];
    std::array<long long, 3> g1 = gc;
    ++g1[edge.axis];
    const Vec3 p0 = grid_.point(gc[0], gc[1], gc[2]), p1 = grid_.point(g1[0], g1[1], g1[2]);
    guess = p0 + (f0 / (f0 - f1)) * (p1 - p0);

    const int slot = sample_index(lc[0], lc[1], lc[2]) * 3 + edge.axis;
    if (s_.slots[slot] != kUnset) return s_.slots[slot];
    s_.touched.push_back(slot);
    const long long key = grid_.edge_key(gc[0], gc[1], gc[2], edge.axis);
    bool owned = true;
    for (int a = 0; a < 3; ++a) owned = owned && grid_.owner(a, gc[a]) == block_[a];
    if (!owned) {
      out_.foreign.push_back(key);
      return s_.slots[slot] = -static_cast<int>(out_.foreign.size());
    }
    const int index = add_vertex(refine_on_edge(p0, p1, f0, f1), grid_.h, nullptr);
    out_.keys.emplace_back(key, index);
    return s_.slots[slot] = index;
  }

  // Illinois (modified regula falsi) on the edge; one end has F > iso, the other F ≤ iso.
  Vec3 refine_on_edge(const Vec3& p0, const Vec3& p1, double f0, double f1) {
    double a = 0, b = 1, fa = f0, fb = f1;
    double t = fa / (fa - fb);
    int side = 0;
    for (int step = 0; step < kRootSteps; ++step) {
      const double ft = field_.value(p0 + t * (p1 - p0)) - field_.iso();
      ++out_.evaluations;
      if (ft == 0) break;
      if ((ft > 0) == (fa > 0)) {
        a = t, fa = ft;
        if (side == -1) fb *= 0.5;
        side = -1;
      } else {
        b = t, fb = ft;
        if (side == 1) fa *= 0.5;
        side = 1;
      }
      t = (a * fb - b * fa) / (fb - fa);
    }
    return p0 + t * (p1 - p0);
  }

  // Projects x onto the surface (kept only if it stays within `reach` of x, or inside `cell`
  // when given) and adds it with its normal −∇F/|∇F|.
  int add_vertex(Vec3 x, double reach, const Aabb* cell) {
    if (settings_.newton_steps > 0) {
      const Vec3 y = project_to_surface(field_, x, settings_.newton_steps);
      out_.evaluations += settings_.newton_steps;
      const bool near = cell ? cell->contains(y) : (y - x).norm() <= reach;
      if (y.allFinite() && near) x = y;
    }
    const FieldSample s = field_.sample(x);
    ++out_.evaluations;
    const double g = s.gradient.norm();
    Vec3 normal = Vec3::Zero();
    if (std::isfinite(g) && g * grid_.h > 1e-9) normal = -s.gradient / g;
    else out_.flat_normals = true;
    out_.positions.push_back(x);
    out_.normals.push_back(normal);
    return static_cast<int>(out_.positions.size()) - 1;
  }

  void emit(int a, int b, int c) {
    if (a != b && b != c && c != a) out_.triangles.emplace_back(a, b, c);
  }

  // A fan from the apex giving the best worst triangle, among the fans whose diagonals stay
  // off the cube's faces; without such a fan, a fan around a new centre vertex.
  void triangulate(const int* refs, const Vec3* guess, int m, unsigned apex_mask, int i, int j, int k) {
    if (m == 3) return emit(refs[0], refs[1], refs[2]);
    if (apex_mask) {
      int best = -1;
      double best_q = -1;
      for (int a = 0; a < m; ++a) {
        if (!(apex_mask >> a & 1)) continue;
        double q = 1;
        for (int t = 1; t + 1 < m; ++t)
          q = std::min(q, triangle_quality(guess[a], guess[(a + t) % m], guess[(a + t + 1) % m]));
        if (q > best_q) best_q = q, best = a;
      }
      for (int t = 1; t + 1 < m; ++t) emit(refs[best], refs[(best + t) % m], refs[(best + t + 1) % m]);
      return;
    }
    Vec3 centre = Vec3::Zero();
    for (int v = 0; v < m; ++v) centre += guess[v];
    centre /= m;
    const Aabb box{grid_.point(first_[0] + i, first_[1] + j, first_[2] + k),
                   grid_.point(first_[0] + i + 1, first_[1] + j + 1, first_[2] + k + 1)};
    const int c = add_vertex(centre, 0, &box);
    for (int v = 0; v < m; ++v) emit(c, refs[v], refs[(v + 1) % m]);
  }

  const Field& field_;
  const Grid& grid_;
  const PolygonizeSettings& settings_;
  Scratch& s_;
  BlockResult& out_;
  std::array<long long, 3> block_{}, first_{};
  std::array<int, 3> n_{};
  int stride_y_ = 0, stride_z_ = 0;
};

// Global index of every foreign vertex a block references, through its owner's sorted keys.
std::vector<int> resolve_foreign(const BlockResult& block, const Grid& grid, const std::vector<long long>& ids,
                                 const std::vector<BlockResult>& results, const std::vector<long long>& offsets) {
  std::vector<int> out(block.foreign.size());
  for (size_t f = 0; f < block.foreign.size(); ++f) {
    const long long key = block.foreign[f];
    const auto owner = std::lower_bound(ids.begin(), ids.end(), grid.owner_of_key(key));
    if (owner == ids.end() || *owner != grid.owner_of_key(key)) throw std::logic_error("polygonize: owner block not processed");
    const size_t o = owner - ids.begin();
    const auto& keys = results[o].keys;
    const auto hit = std::lower_bound(keys.begin(), keys.end(), std::pair<long long, int>{key, INT_MIN});
    if (hit == keys.end() || hit->first != key) throw std::logic_error("polygonize: shared edge vertex missing");
    out[f] = static_cast<int>(offsets[o] + hit->second);
  }
  return out;
}

TriangleMesh assemble(const Grid& grid, const std::vector<long long>& ids, const std::vector<BlockResult>& results) {
  const size_t n = results.size();
  std::vector<long long> vertex_offset(n + 1, 0), triangle_offset(n + 1, 0);
  for (size_t b = 0; b < n; ++b) {
    vertex_offset[b + 1] = vertex_offset[b] + static_cast<long long>(results[b].positions.size());
    triangle_offset[b + 1] = triangle_offset[b] + static_cast<long long>(results[b].triangles.size());
  }
  if (vertex_offset[n] > INT_MAX) throw RunError("polygonize: mesh too large (over 2^31 vertices)");
  TriangleMesh mesh;
  mesh.positions.resize(vertex_offset[n]);
  mesh.normals.resize(vertex_offset[n]);
  mesh.triangles.resize(triangle_offset[n]);
  tbb::parallel_for(size_t(0), n, [&](size_t b) {
    const BlockResult& r = results[b];
    std::copy(r.positions.begin(), r.positions.end(), mesh.positions.begin() + vertex_offset[b]);
    std::copy(r.normals.begin(), r.normals.end(), mesh.normals.begin() + vertex_offset[b]);
    const std::vector<int> foreign = resolve_foreign(r, grid, ids, results, vertex_offset);
    const auto global = [&](int ref) { return ref >= 0 ? static_cast<int>(vertex_offset[b] + ref) : foreign[-1 - ref]; };
    for (size_t t = 0; t < r.triangles.size(); ++t) {
      const Eigen::Vector3i& tri = r.triangles[t];
      mesh.triangles[triangle_offset[b] + t] = {global(tri[0]), global(tri[1]), global(tri[2])};
    }
  });
  return mesh;
}

// Where ∇F vanished, the area-weighted normal of the surrounding triangles.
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

}  // namespace

TriangleMesh polygonize(const Field& field, const PolygonizeSettings& settings, PolygonizeStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  PolygonizeStats st;
  TriangleMesh mesh;
  settings.progress(0.0);
  if (const std::optional<Grid> grid = make_grid(field, settings)) {
    st.cells_total = grid->cells_total();
    const std::vector<long long> ids = active_blocks(field, *grid);
    std::vector<BlockResult> results(ids.size());
    tbb::enumerable_thread_specific<Scratch> scratch;
    std::atomic<size_t> done{0};
    tbb::parallel_for(tbb::blocked_range<size_t>(0, ids.size(), 1), [&](const tbb::blocked_range<size_t>& range) {
      for (size_t b = range.begin(); b != range.end(); ++b) {
        settings.progress.check();
        BlockMesher(field, *grid, settings, scratch.local(), results[b], ids[b]).run();
        const size_t finished = ++done;
        if (finished * 100 / ids.size() != (finished - 1) * 100 / ids.size()) settings.progress(0.95 * finished / ids.size());
      }
    });
    settings.progress.check();
    bool flat = false;
    for (const BlockResult& r : results) {
      st.cells_visited += r.cells;
      st.field_evaluations += r.evaluations;
      flat = flat || r.flat_normals;
    }
    mesh = assemble(*grid, ids, results);
    if (flat) fix_flat_normals(mesh);
  }
  st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats) *stats = st;
  settings.progress(1.0);
  return mesh;
}

}  // namespace blobtex

// Marching cubes over a uniform grid, processed in blocks of 16³ cells. A block, and within it
// each 4³ sub-block, is skipped when the field's value range over it lies wholly on one side
// of iso (Field::value_range), so only a band of samples around the surface is evaluated, and
// those in x-rows through the block's gathered primitives (FieldWindow::values_lattice).
// Vertices are created in one pass over the cells and then refined, projected and given
// normals in batches. Ambiguous faces are resolved by the asymptotic decider (cube_table.hpp).
#include "blobtex/mesh.hpp"
#include "mesh/blocks.hpp"
#include "mesh/cube_table.hpp"
#include "mesh/fans.hpp"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdint>
#include <span>
#include <numeric>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace blobtex {
namespace {

using namespace mesh_detail;

constexpr int kSub = 4;         // cells per sub-block side (the finer skipping unit)
constexpr int kSubs = kBlock / kSub;
constexpr int kGroup = 4;       // blocks per side of the groups that gather for classification
constexpr int kRootSteps = 4;   // Illinois steps on a crossed edge before Newton projection
constexpr int kUnset = INT_MIN;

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

// Which side of iso a box lies on by the field's bounds: +1 all inside (F > iso), −1 all
// outside (F ≤ iso), 0 either.
int side_of(const ValueRange& r, double iso) { return r.lo > iso ? 1 : (r.hi <= iso ? -1 : 0); }

// The blocks that may hold the surface, in block-id order: each group of kGroup³ blocks
// gathers its primitives once, then each block is bounded over its closed box of corners.
std::vector<long long> active_blocks(const Field& field, const Grid& grid) {
  const std::array<long long, 3> groups{(grid.blocks[0] + kGroup - 1) / kGroup, (grid.blocks[1] + kGroup - 1) / kGroup,
                                        (grid.blocks[2] + kGroup - 1) / kGroup};
  std::vector<char> active(grid.blocks[0] * grid.blocks[1] * grid.blocks[2], 0);
  const auto corner = [&](const std::array<long long, 3>& block, int offset) {  // a block corner's grid index
    std::array<long long, 3> c{};
    for (int a = 0; a < 3; ++a) c[a] = std::min((block[a] + offset) * kBlock, grid.cells[a]);
    return grid.point(c[0], c[1], c[2]);
  };
  tbb::parallel_for(tbb::blocked_range<long long>(0, groups[0] * groups[1] * groups[2], 1),
                    [&](const tbb::blocked_range<long long>& range) {
    FieldWindow window;
    for (long long g = range.begin(); g != range.end(); ++g) {
      const std::array<long long, 3> first{g % groups[0] * kGroup, g / groups[0] % groups[1] * kGroup,
                                           g / groups[0] / groups[1] * kGroup};
      std::array<long long, 3> last{};
      for (int a = 0; a < 3; ++a) last[a] = std::min(first[a] + kGroup, grid.blocks[a]);
      window.reset(field, Aabb{corner(first, 0), corner({last[0] - 1, last[1] - 1, last[2] - 1}, 1)});
      for (long long z = first[2]; z < last[2]; ++z)
        for (long long y = first[1]; y < last[1]; ++y)
          for (long long x = first[0]; x < last[0]; ++x) {
            const Aabb box{corner({x, y, z}, 0), corner({x, y, z}, 1)};
            active[grid.block_id(x, y, z)] = side_of(window.value_range(box), field.iso()) == 0;
          }
    }
  });
  std::vector<long long> ids;
  for (long long b = 0; b < static_cast<long long>(active.size()); ++b)
    if (active[b]) ids.push_back(b);
  return ids;
}

// A vertex waiting for its position: on a crossed edge (p0 → p1, values f0, f1), or a loop's
// centre (p0, kept inside its cell `box` by the projection).
struct Pending {
  int index;
  Vec3 p0, p1;
  double f0, f1;
};
struct PendingCentre {
  int index;
  Aabb box;
};
// A cell edge met in this block: its vertex reference and its linear-interpolation point.
struct EdgeSlot {
  int ref;
  Vec3 guess;
};

// Per-thread storage, reused from block to block and from call to call (first touches of
// fresh pages are expensive on our machines).
struct Scratch {
  FieldWindow window;
  std::vector<double> values;           // the block's corner values minus iso
  std::vector<double> xs, ys, zs;       // sample coordinates per axis
  std::vector<LatticeRow> rows;
  std::array<signed char, kSubs * kSubs * kSubs> sub{};  // side_of per sub-block
  std::vector<int> slots = std::vector<int>((kBlock + 1) * (kBlock + 1) * (kBlock + 1) * 3, kUnset);
  std::vector<int> touched;
  std::vector<EdgeSlot> entries;        // what slots[] points at
  std::vector<Pending> edges;
  std::vector<PendingCentre> centres;
  std::vector<Vec3> points, moved;
  std::vector<double> batch;
  std::vector<FieldSample> start, end;
  BlockOutput out;
  std::vector<std::uint8_t> vertex_key;  // per vertex of the block: its sub-block
  std::vector<int> vertex_centre, order;
  std::vector<double> t, a, b, fa, fb, root;  // Illinois state per edge
  std::vector<int> side, live;
};

Scratch& thread_scratch() {
  thread_local Scratch scratch;
  return scratch;
}

class BlockMesher {
 public:
  BlockMesher(const Field& field, const Grid& grid, const PolygonizeSettings& settings, Scratch& scratch,
              BlockOutput& out, long long block)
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
    if (sample()) {
      s_.edges.clear();
      s_.centres.clear();
      s_.vertex_key.clear();
      s_.vertex_centre.clear();
      for (int k = 0; k < n_[2]; ++k)
        for (int j = 0; j < n_[1]; ++j) row(j, k);
      refine_edges();
      finish_vertices();
    }
    for (int slot : s_.touched) s_.slots[slot] = kUnset;
    s_.touched.clear();
    s_.entries.clear();
    std::sort(out_.keys.begin(), out_.keys.end());
  }

 private:
  int sample_index(int i, int j, int k) const { return i + stride_y_ * j + stride_z_ * k; }
  int corner_index(int base, int c) const { return base + (c & 1) + stride_y_ * (c >> 1 & 1) + stride_z_ * (c >> 2); }
  int sub_index(int a, int b, int c) const { return a + kSubs * (b + kSubs * c); }
  // Cells [lo, hi) of sub-block q on axis a (empty past the grid's end).
  int sub_lo(int q) const { return q * kSub; }
  int sub_hi(int a, int q) const { return std::min((q + 1) * kSub, n_[a]); }

  // The block's (n+1)³ corner values minus iso, where they are needed: the closed boxes of
  // corners of the sub-blocks whose bounds straddle iso, evaluated row by row over the hull of
  // those along x. Other sub-blocks hold no crossing cell; row() visits only cells whose
  // corners all lie in those rows' hulls, so other entries are never read. False when no
  // sub-block may cross.
  bool sample() {
    Scratch& s = s_;
    s.xs.resize(n_[0] + 1), s.ys.resize(n_[1] + 1), s.zs.resize(n_[2] + 1);
    for (int i = 0; i <= n_[0]; ++i) s.xs[i] = grid_.point(first_[0] + i, 0, 0).x();
    for (int j = 0; j <= n_[1]; ++j) s.ys[j] = grid_.point(0, first_[1] + j, 0).y();
    for (int k = 0; k <= n_[2]; ++k) s.zs[k] = grid_.point(0, 0, first_[2] + k).z();
    const double h = grid_.h;
    s.window.reset(field_, Aabb{Vec3(s.xs.front(), s.ys.front(), s.zs.front()) - Vec3::Constant(2 * h),
                                Vec3(s.xs.back(), s.ys.back(), s.zs.back()) + Vec3::Constant(2 * h)});
    const int count = stride_z_ * (n_[2] + 1);
    s.values.resize(count);
    s.rows.assign((n_[1] + 1) * (n_[2] + 1), LatticeRow{INT_MAX, INT_MIN});
    bool any = false;
    std::array<int, 3> subs{};  // sub-blocks per axis, and their corner coordinates
    std::array<std::array<double, kSubs + 1>, 3> edges{};
    for (int a = 0; a < 3; ++a) {
      subs[a] = (n_[a] + kSub - 1) / kSub;
      const std::vector<double>& coords = a == 0 ? s.xs : a == 1 ? s.ys : s.zs;
      for (int q = 0; q <= subs[a]; ++q) edges[a][q] = coords[std::min(q * kSub, n_[a])];
    }
    std::array<ValueRange, kSubs * kSubs * kSubs> ranges;
    s.window.value_ranges(std::span(edges[0].data(), subs[0] + 1), std::span(edges[1].data(), subs[1] + 1),
                          std::span(edges[2].data(), subs[2] + 1), std::span(ranges.data(), subs[0] * subs[1] * subs[2]));
    for (int c = 0; c < subs[2]; ++c)
      for (int b = 0; b < subs[1]; ++b)
        for (int a = 0; a < subs[0]; ++a) {
          const int i0 = sub_lo(a), i1 = sub_hi(0, a), j0 = sub_lo(b), j1 = sub_hi(1, b), k0 = sub_lo(c), k1 = sub_hi(2, c);
          const int side = side_of(ranges[a + subs[0] * (b + subs[1] * c)], field_.iso());
          s.sub[sub_index(a, b, c)] = static_cast<signed char>(side);
          if (side != 0) continue;
          any = true;
          out_.cells += static_cast<long long>(i1 - i0) * (j1 - j0) * (k1 - k0);
          for (int k = k0; k <= k1; ++k)
            for (int j = j0; j <= j1; ++j) {
              LatticeRow& r = s.rows[j + (n_[1] + 1) * k];
              r.begin = std::min(r.begin, i0), r.end = std::max(r.end, i1 + 1);
            }
        }
    if (!any) return false;
    for (LatticeRow& r : s.rows)
      if (r.begin >= r.end) r = {0, 0};
    s.window.values_lattice(s.xs, s.ys, s.zs, s.rows, s.values);
    const double iso = field_.iso();
    for (int k = 0; k <= n_[2]; ++k)
      for (int j = 0; j <= n_[1]; ++j) {
        const LatticeRow r = s.rows[j + (n_[1] + 1) * k];
        double* v = &s.values[sample_index(0, j, k)];
        for (int i = r.begin; i < r.end; ++i) v[i] -= iso;
        out_.evaluations += r.end - r.begin;
      }
    return true;
  }

  // Asymptotic decider: are the inside corners of an ambiguous face joined through it?
  bool joined(int base, int f) const {
    const auto& q = face_corners()[f];
    const double v00 = s_.values[corner_index(base, q[0])], v10 = s_.values[corner_index(base, q[1])];
    const double v01 = s_.values[corner_index(base, q[2])], v11 = s_.values[corner_index(base, q[3])];
    const double num = v00 * v11 - v10 * v01, den = v00 + v11 - v10 - v01;
    return (num > 0 && den > 0) || (num < 0 && den < 0);  // bilinear saddle value > 0
  }

  // The cells of one x-row that lie in sub-blocks which may cross (the others cannot), in x
  // order; each corner column's 4 inside bits are read once, not per cell.
  void row(int j, int k) {
    static constexpr std::array<int, 16> spread = [] {  // column bit b → corner bit 2b (x = 0)
      std::array<int, 16> out{};
      for (int m = 0; m < 16; ++m)
        for (int b = 0; b < 4; ++b) out[m] |= (m >> b & 1) << (2 * b);
      return out;
    }();
    int lo = INT_MAX, hi = INT_MIN;
    for (int a = 0; a * kSub < n_[0]; ++a)
      if (s_.sub[sub_index(a, j / kSub, k / kSub)] == 0) lo = std::min(lo, sub_lo(a)), hi = sub_hi(0, a);
    if (lo >= hi) return;
    const double* v = s_.values.data() + sample_index(0, j, k);
    const auto column = [&](int i) {
      return int(v[i] > 0) | int(v[i + stride_y_] > 0) << 1 | int(v[i + stride_z_] > 0) << 2 |
             int(v[i + stride_y_ + stride_z_] > 0) << 3;
    };
    int left = column(lo);
    for (int i = lo; i < hi; ++i) {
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

  // The vertex of a cell's edge: looked up, created (owned edge; refined later) or referenced
  // (foreign edge). `guess` gets the linear-interpolation point, used to choose the
  // triangulation; it is kept with the slot, as the four cells around an edge all ask.
  int edge_vertex(int i, int j, int k, int base, int e, Vec3& guess) {
    const CubeEdge& edge = cube_edges()[e];
    const std::array<int, 3> lc{i + (edge.corner0 & 1), j + (edge.corner0 >> 1 & 1), k + (edge.corner0 >> 2)};
    const int slot = sample_index(lc[0], lc[1], lc[2]) * 3 + edge.axis;
    if (s_.slots[slot] != kUnset) {
      const EdgeSlot& known = s_.entries[s_.slots[slot]];
      guess = known.guess;
      return known.ref;
    }
    const std::array<long long, 3> gc{first_[0] + lc[0], first_[1] + lc[1], first_[2] + lc[2]};
    const double f0 = s_.values[corner_index(base, edge.corner0)], f1 = s_.values[corner_index(base, edge.corner1)];
    std::array<long long, 3> g1 = gc;
    ++g1[edge.axis];
    const Vec3 p0 = grid_.point(gc[0], gc[1], gc[2]), p1 = grid_.point(g1[0], g1[1], g1[2]);
    guess = p0 + (f0 / (f0 - f1)) * (p1 - p0);

    s_.touched.push_back(slot);
    s_.slots[slot] = static_cast<int>(s_.entries.size());
    const long long key = grid_.edge_key(gc[0], gc[1], gc[2], edge.axis);
    std::array<long long, 3> owner{};
    for (int a = 0; a < 3; ++a) owner[a] = grid_.owner(a, gc[a]);
    if (owner != block_) {
      out_.foreign.push_back({key, grid_.block_id(owner[0], owner[1], owner[2])});
      s_.entries.push_back({-static_cast<int>(out_.foreign.size()), guess});
      return s_.entries.back().ref;
    }
    const int index = new_vertex(sub_key(lc[0], lc[1], lc[2]), -1);
    s_.edges.push_back({index, p0, p1, f0, f1});
    // Only an edge on the block's low face across its axis can be met by another block's
    // cells (those cells' far corners), so only those are looked up at assembly.
    const int u = edge.axis == 0 ? 1 : 0, w = edge.axis == 2 ? 1 : 2;
    if (lc[u] == 0 || lc[w] == 0) out_.keys.emplace_back(key, index);
    s_.entries.push_back({index, guess});
    return index;
  }

  // A new vertex of this block; `key` is the sub-block it lies in (batches go through the
  // vertices sub-block by sub-block, so that each batch meets few primitives), `centre` its
  // index among the loop centres or −1 for an edge vertex.
  int new_vertex(int key, int centre) {
    out_.positions.emplace_back(Vec3::Zero());
    s_.vertex_key.push_back(static_cast<std::uint8_t>(key));
    s_.vertex_centre.push_back(centre);
    return static_cast<int>(out_.positions.size()) - 1;
  }
  int sub_key(int i, int j, int k) const {
    return sub_index(std::min(i / kSub, kSubs - 1), std::min(j / kSub, kSubs - 1), std::min(k / kSub, kSubs - 1));
  }
  // Indices 0…n−1 ordered by key(index) (a counting sort over the 64 sub-blocks).
  template <class Key>
  void order_by_sub_block(size_t n, Key&& key, std::vector<int>& out) {
    std::array<int, kSubs * kSubs * kSubs + 1> start{};
    for (size_t v = 0; v < n; ++v) ++start[key(v) + 1];
    for (size_t b = 1; b < start.size(); ++b) start[b] += start[b - 1];
    out.resize(n);
    for (size_t v = 0; v < n; ++v) out[start[key(v)]++] = static_cast<int>(v);
  }

  // Illinois (modified regula falsi) on every crossed edge at once; one end has F > iso, the
  // other F ≤ iso. Each round evaluates the edges still refining in one batch. (A faster root
  // would move the vertices: Newton projects from where these four steps end, not from the
  // edge's exact root.)
  void refine_edges() {
    Scratch& s = s_;
    const size_t n = s.edges.size();
    order_by_sub_block(n, [&](size_t e) { return s.vertex_key[s.edges[e].index]; }, s.live);
    // The state of the edges still refining, packed in their order (live[m] is the edge).
    s.t.resize(n), s.a.assign(n, 0.0), s.b.assign(n, 1.0), s.fa.resize(n), s.fb.resize(n), s.side.assign(n, 0);
    s.root.resize(n);
    for (size_t m = 0; m < n; ++m) {
      const Pending& p = s.edges[s.live[m]];
      s.fa[m] = p.f0, s.fb[m] = p.f1;
      s.t[m] = s.fa[m] / (s.fa[m] - s.fb[m]);
    }
    const double iso = field_.iso();
    size_t count = n;
    for (int step = 0; step < kRootSteps && count > 0; ++step) {
      s.points.resize(count);
      for (size_t m = 0; m < count; ++m) {
        const Pending& p = s.edges[s.live[m]];
        s.points[m] = p.p0 + s.t[m] * (p.p1 - p.p0);
      }
      s.batch.resize(count);
      s.window.values(s.points, s.batch);
      out_.evaluations += static_cast<long long>(count);
      size_t kept = 0;
      for (size_t m = 0; m < count; ++m) {
        const double ft = s.batch[m] - iso, t = s.t[m];
        if (ft == 0) {  // exact root: done
          s.root[s.live[m]] = t;
          continue;
        }
        // The Illinois step without branches: the end on ft's side moves to t, the other end's
        // value is halved when the same side moved last time too.
        const bool same = (ft > 0) == (s.fa[m] > 0);
        const int side = s.side[m];
        const double a = same ? t : s.a[m], b = same ? s.b[m] : t;
        const double fa = same ? ft : s.fa[m] * (side == 1 ? 0.5 : 1.0);
        const double fb = same ? s.fb[m] * (side == -1 ? 0.5 : 1.0) : ft;
        s.live[kept] = s.live[m];
        s.a[kept] = a, s.b[kept] = b, s.fa[kept] = fa, s.fb[kept] = fb, s.side[kept] = same ? -1 : 1;
        s.t[kept] = (a * fb - b * fa) / (fb - fa);
        ++kept;
      }
      count = kept;
    }
    for (size_t m = 0; m < count; ++m) s.root[s.live[m]] = s.t[m];
    for (size_t e = 0; e < n; ++e) {
      const Pending& p = s.edges[e];
      out_.positions[p.index] = p.p0 + s.root[e] * (p.p1 - p.p0);
    }
  }

  // Projects every vertex onto the surface (kept only if it stays within a cell's size of an
  // edge vertex, or inside its cell for a centre) and gives it the normal −∇F/|∇F|. Newton
  // stops once its step is below 1e-10 cells: the positions then differ from those of the
  // full steps by far less than 1e-9 cells, and the samples at the final points come free.
  void finish_vertices() {
    Scratch& s = s_;
    std::vector<Vec3>& pos = out_.positions;
    const size_t n = pos.size();
    order_by_sub_block(n, [&](size_t v) { return s.vertex_key[v]; }, s.order);
    s.moved.resize(n), s.start.resize(n), s.end.resize(n);
    for (size_t m = 0; m < n; ++m) s.moved[m] = pos[s.order[m]];
    const int steps = std::max(settings_.newton_steps, 0);
    out_.evaluations += s.window.project(s.moved, steps, 1e-10 * grid_.h, s.start, s.end);
    out_.normals.resize(n);
    for (size_t m = 0; m < n; ++m) {
      const int v = s.order[m], c = s.vertex_centre[v];
      const bool near = c < 0 ? (s.moved[m] - pos[v]).norm() <= grid_.h : s.centres[c].box.contains(s.moved[m]);
      const bool keep = steps > 0 && near && s.moved[m].allFinite();
      if (keep) pos[v] = s.moved[m];
      const Vec3& gradient = (keep ? s.end[m] : s.start[m]).gradient;  // F where it stays
      const double g = gradient.norm();
      Vec3 normal = Vec3::Zero();
      if (std::isfinite(g) && g * grid_.h > 1e-9) normal = -gradient / g;
      else out_.flat_normals = true;
      out_.normals[v] = normal;
    }
  }

  void emit(int a, int b, int c) {
    if (a != b && b != c && c != a) out_.triangles.emplace_back(a, b, c);
  }

  // A fan from the apex giving the best worst triangle, among the fans whose diagonals stay
  // off the cube's faces; without such a fan, a fan around a new centre vertex.
  void triangulate(const int* refs, const Vec3* guess, int m, unsigned apex_mask, int i, int j, int k) {
    if (m == 3) return emit(refs[0], refs[1], refs[2]);
    if (apex_mask) {
      const auto wrap = [m](int v) { return v < m ? v : v - m; };  // (v mod m) for v < 2m, no division
      const int best = best_fan(guess, m, apex_mask);
      for (int t = 1; t + 1 < m; ++t) emit(refs[best], refs[wrap(best + t)], refs[wrap(best + t + 1)]);
      return;
    }
    Vec3 centre = Vec3::Zero();
    for (int v = 0; v < m; ++v) centre += guess[v];
    centre /= m;
    const Aabb box{grid_.point(first_[0] + i, first_[1] + j, first_[2] + k),
                   grid_.point(first_[0] + i + 1, first_[1] + j + 1, first_[2] + k + 1)};
    const int c = new_vertex(sub_key(i, j, k), static_cast<int>(s_.centres.size()));
    out_.positions[c] = centre;
    s_.centres.push_back({c, box});
    for (int v = 0; v < m; ++v) emit(c, refs[v], refs[v + 1 < m ? v + 1 : 0]);
  }

  const Field& field_;
  const Grid& grid_;
  const PolygonizeSettings& settings_;
  Scratch& s_;
  BlockOutput& out_;
  std::array<long long, 3> block_{}, first_{};
  std::array<int, 3> n_{};
  int stride_y_ = 0, stride_z_ = 0;
};

}  // namespace

TriangleMesh polygonize(const Field& field, const PolygonizeSettings& settings, PolygonizeStats* stats) {
  const auto start = std::chrono::steady_clock::now();
  PolygonizeStats st;
  TriangleMesh mesh;
  settings.progress(0.0);
  if (const std::optional<Grid> grid = make_grid(field, settings)) {
    st.cells_total = grid->cells_total();
    const std::vector<long long> ids = active_blocks(field, *grid);
    settings.progress.check();
    std::vector<BlockResult> results(ids.size());
    std::atomic<size_t> done{0};
    // Arenas from the pool, one per thread that takes part; back to the pool however this ends.
    // Each reserves room for a generous share up front (blocks make some 200 vertices): growing
    // by copies would touch the pages twice, and reserved pages cost nothing until touched.
    // A thread's slot starts empty and holds its arena before the reservation, which may throw
    // bad_alloc: an initializer that threw would leave a slot that was never set, and handing
    // that back crashed.
    const size_t share = 3 * ids.size() / (2 * std::max(1, tbb::this_task_arena::max_concurrency())) + 1;
    tbb::enumerable_thread_specific<Arena*> arenas(nullptr);
    struct GiveBack {
      tbb::enumerable_thread_specific<Arena*>& arenas;
      ~GiveBack() {
        for (Arena* a : arenas)
          if (a) give_arena(a);
      }
    } give_back{arenas};
    const auto local_arena = [&]() -> Arena& {
      Arena*& slot = arenas.local();
      if (!slot) {
        slot = take_arena();
        slot->reserve(256 * share, 512 * share);
      }
      return *slot;
    };
    tbb::parallel_for(tbb::blocked_range<size_t>(0, ids.size(), 1), [&](const tbb::blocked_range<size_t>& range) {
      Scratch& scratch = thread_scratch();
      Arena& arena = local_arena();
      for (size_t b = range.begin(); b != range.end(); ++b) {
        settings.progress.check();
        scratch.out.clear();
        BlockMesher(field, *grid, settings, scratch, scratch.out, ids[b]).run();
        results[b] = commit(scratch.out, arena);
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
    mesh = assemble(ids, results);
    if (flat) fix_flat_normals(mesh);
  }
  st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats) *stats = st;
  settings.progress(1.0);
  return mesh;
}

}  // namespace blobtex

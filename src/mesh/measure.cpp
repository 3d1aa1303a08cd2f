#include "blobtex/mesh.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <stdexcept>

namespace blobtex {
namespace {

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];  // path halving
    return x;
  }
  void join(int a, int b) {
    a = find(a), b = find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

// Every triangle's edges as undirected keys, sorted (in parallel: the sort of 1.6 M keys was most
// of a `measure` at 256³, and the order it leaves does not depend on the threads). A degenerate
// edge a → a counts as none.
std::vector<std::uint64_t> sorted_edges(const TriangleMesh& mesh) {
  std::vector<std::uint64_t> edges(mesh.triangles.size() * 3);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, mesh.triangles.size(), 1 << 14), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i)
      for (int c = 0; c < 3; ++c) {
        const Eigen::Vector3i& t = mesh.triangles[i];
        const auto a = static_cast<std::uint32_t>(t[c]), b = static_cast<std::uint32_t>(t[(c + 1) % 3]);
        edges[3 * i + c] = a == b ? ~std::uint64_t(0) : std::uint64_t(std::min(a, b)) << 32 | std::max(a, b);
      }
  });
  tbb::parallel_sort(edges.begin(), edges.end());
  while (!edges.empty() && edges.back() == ~std::uint64_t(0)) edges.pop_back();  // the degenerate ones, sorted last
  return edges;
}

void count_edges(const TriangleMesh& mesh, MeshMeasures& m) {
  const std::vector<std::uint64_t> edges = sorted_edges(mesh);
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j] == edges[i]) ++j;
    ++m.edges;
    if (j - i == 1) ++m.boundary_edges;
    if (j - i > 2) ++m.nonmanifold_edges;
    i = j;
  }
}

long long count_components(const TriangleMesh& mesh) {
  UnionFind uf(mesh.positions.size());
  std::vector<char> used(mesh.positions.size(), 0);
  for (const Eigen::Vector3i& t : mesh.triangles) {
    uf.join(t[0], t[1]);
    uf.join(t[1], t[2]);
    used[t[0]] = used[t[1]] = used[t[2]] = 1;
  }
  long long count = 0;
  for (size_t v = 0; v < used.size(); ++v) count += used[v] && uf.find(static_cast<int>(v)) == static_cast<int>(v);
  return count;
}

}  // namespace

long long count_boundary_edges(const TriangleMesh& mesh) {
  MeshMeasures m;
  count_edges(mesh, m);  // the edge pass alone
  return m.boundary_edges;
}

MeshMeasures measure(const TriangleMesh& mesh) {
  const long long nv = static_cast<long long>(mesh.positions.size());
  for (const Eigen::Vector3i& t : mesh.triangles)
    if ((t.array() < 0).any() || (t.array() >= nv).any()) throw std::invalid_argument("measure: triangle index out of range");
  MeshMeasures m;
  m.vertices = nv;
  m.triangles = static_cast<long long>(mesh.triangles.size());
  count_edges(mesh, m);
  m.components = count_components(mesh);
  m.euler_characteristic = m.vertices - m.edges + m.triangles;
  // Volume about the bounding-box centre: exact for closed meshes, and better conditioned.
  Aabb box;
  for (const Vec3& p : mesh.positions) box.extend(p);
  const Vec3 o = box.empty() ? Vec3::Zero() : box.center();
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const Vec3 a = mesh.positions[t[0]] - o, b = mesh.positions[t[1]] - o, c = mesh.positions[t[2]] - o;
    const Vec3 n = (b - a).cross(c - a);
    m.area += 0.5 * n.norm();
    m.volume += a.dot(b.cross(c)) / 6;
  }
  return m;
}

}  // namespace blobtex

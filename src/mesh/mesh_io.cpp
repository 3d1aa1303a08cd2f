// OBJ and binary PLY export. OBJ numbers go through std::to_chars into a buffer flushed in large
// chunks, coordinates as the shortest text that reads back to the same float; PLY's fixed-size
// binary records are encoded in parallel, a chunk at a time.
#include "blobtex/mesh.hpp"
#include "blobtex/output.hpp"
#include "mesh/ply_records.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <charconv>
#include <cstdint>
#include <cstring>
#include <memory>
#include <ostream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace blobtex {
namespace {

constexpr size_t kFlushBytes = 1 << 20;

class Buffer {
 public:
  explicit Buffer(std::ostream& out) : out_(out), data_(kFlushBytes + 4096) {}
  ~Buffer() = default;

  Buffer& text(std::string_view s) { append(s.data(), s.size()); return maybe_flush(); }
  Buffer& number(float x) { return chars(x); }
  Buffer& number(long long x) { return chars(x); }
  void flush() {
    out_.write(data_.data(), static_cast<std::streamsize>(used_));
    used_ = 0;
  }

 private:
  template <class T>
  Buffer& chars(T x) {
    char tmp[40];
    const auto result = std::to_chars(tmp, tmp + sizeof(tmp), x);
    append(tmp, static_cast<size_t>(result.ptr - tmp));
    return maybe_flush();
  }
  Buffer& maybe_flush() {
    if (used_ >= kFlushBytes) flush();
    return *this;
  }

  // Appends below kFlushBytes' slack go in place; a longer one (a long header line) is written through.
  void append(const char* p, size_t n) {
    if (used_ + n > data_.size()) {
      flush();
      if (n > data_.size()) return void(out_.write(p, static_cast<std::streamsize>(n)));
    }
    std::memcpy(data_.data() + used_, p, n);
    used_ += n;
  }

  std::ostream& out_;
  std::vector<char> data_;
  size_t used_ = 0;
};

// Which optional per-vertex attributes the mesh carries; a size mismatch is a caller's bug.
struct Attributes {
  bool normals = false, uvs = false;
};
Attributes attributes(const TriangleMesh& mesh) {
  const size_t n = mesh.positions.size();
  if (!mesh.normals.empty() && mesh.normals.size() != n) throw std::invalid_argument("mesh: normals and positions differ in count");
  if (!mesh.uvs.empty() && mesh.uvs.size() != n) throw std::invalid_argument("mesh: uvs and positions differ in count");
  for (const Eigen::Vector3i& t : mesh.triangles)
    if ((t.array() < 0).any() || (t.array() >= static_cast<int>(n)).any())
      throw std::invalid_argument("mesh: triangle index out of range");
  return {!mesh.normals.empty(), !mesh.uvs.empty()};
}

void obj_vectors(Buffer& b, std::string_view tag, const std::vector<Vec3>& v) {
  for (const Vec3& p : v) {
    b.text(tag).number(float(p.x())).text(" ").number(float(p.y())).text(" ").number(float(p.z())).text("\n");
  }
}

void obj_faces(Buffer& b, const TriangleMesh& mesh, Attributes at) {
  for (const Eigen::Vector3i& t : mesh.triangles) {
    b.text("f");
    for (int c = 0; c < 3; ++c) {
      const long long i = t[c] + 1LL;
      b.text(" ").number(i);
      if (at.uvs) b.text("/").number(i);
      if (at.normals) b.text(at.uvs ? "/" : "//").number(i);
    }
    b.text("\n");
  }
}

// The vertex records (x y z [nx ny nz] [u v] as float32), then the faces (uchar 3, three int32).
void write_ply_body(std::ostream& out, const TriangleMesh& mesh, Attributes at) {
  using mesh_detail::put_le;
  mesh_detail::PlyRecords records(out);
  const size_t floats = 3 + (at.normals ? 3 : 0) + (at.uvs ? 2 : 0);
  records.write(mesh.positions.size(), 4 * floats, [&](size_t v, char* p) {
    const auto put = [&p](double x) {
      put_le(p, float(x));
      p += 4;
    };
    for (int c = 0; c < 3; ++c) put(mesh.positions[v][c]);
    if (at.normals)
      for (int c = 0; c < 3; ++c) put(mesh.normals[v][c]);
    if (at.uvs) put(mesh.uvs[v].x()), put(mesh.uvs[v].y());
  });
  records.write(mesh.triangles.size(), 13, [&](size_t t, char* p) {
    p[0] = 3;
    for (int c = 0; c < 3; ++c) put_le(p + 1 + 4 * c, static_cast<std::uint32_t>(mesh.triangles[t][c]));
  });
}

}  // namespace

void write_obj(const TriangleMesh& mesh, const std::filesystem::path& path,
               const std::optional<std::filesystem::path>& material) {
  const Attributes at = attributes(mesh);
  write_atomically(path, [&](std::ostream& out) {
    Buffer b(out);
    b.text("# blobtex: ").number(static_cast<long long>(mesh.positions.size())).text(" vertices, ");
    b.number(static_cast<long long>(mesh.triangles.size())).text(" triangles\n");
    if (material) b.text("mtllib ").text(material->filename().string()).text("\n");
    obj_vectors(b, "v ", mesh.positions);
    if (at.normals) obj_vectors(b, "vn ", mesh.normals);
    for (const Vec2& uv : mesh.uvs) b.text("vt ").number(float(uv.x())).text(" ").number(float(uv.y())).text("\n");
    if (material) b.text("usemtl blobtex\n");
    obj_faces(b, mesh, at);
    b.flush();
  });
}

void write_ply(const TriangleMesh& mesh, const std::filesystem::path& path) {
  const Attributes at = attributes(mesh);
  write_atomically(path, [&](std::ostream& out) {
    Buffer b(out);
    b.text("ply\nformat binary_little_endian 1.0\ncomment written by blobtex\n");
    b.text("element vertex ").number(static_cast<long long>(mesh.positions.size())).text("\n");
    b.text("property float x\nproperty float y\nproperty float z\n");
    if (at.normals) b.text("property float nx\nproperty float ny\nproperty float nz\n");
    if (at.uvs) b.text("property float u\nproperty float v\n");
    b.text("element face ").number(static_cast<long long>(mesh.triangles.size())).text("\n");
    b.text("property list uchar int vertex_indices\nend_header\n");
    b.flush();
    write_ply_body(out, mesh, at);
  });
}

}  // namespace blobtex

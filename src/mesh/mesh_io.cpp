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

// A number as std::to_chars writes it (floats: the shortest text that reads back the same).
template <class T>
std::string_view format_number(char (&tmp)[40], T x) {
  return {tmp, static_cast<size_t>(std::to_chars(tmp, tmp + sizeof(tmp), x).ptr - tmp)};
}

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
    const std::string_view text = format_number(tmp, x);
    append(text.data(), text.size());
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

// A number appended to a line chunk, formatted as Buffer formats it.
template <class T>
void append_number(std::string& s, T x) {
  char tmp[40];
  s.append(format_number(tmp, x));
}

// Lines of text encoded in parallel, chunk by chunk, and written in order: a round of chunks
// is encoded at once, so memory stays at a few MiB whatever the mesh. (Serial, the OBJ text of
// bench_blobs_64, 43 MB, took ~150 ms; the lines are independent.)
class ObjLines {
 public:
  explicit ObjLines(std::ostream& out) : out_(out), chunks_(kChunks) {}

  // encode(k, line) appends line k (with its newline) for k in [0, count).
  template <class Encode>
  void write(size_t count, const Encode& encode) {
    for (size_t first = 0; first < count; first += kChunks * kLines) {
      const size_t round = std::min(count - first, kChunks * kLines), n = (round + kLines - 1) / kLines;
      tbb::parallel_for(size_t(0), n, [&](size_t c) {
        std::string& text = chunks_[c];
        text.clear();
        const size_t begin = first + c * kLines, end = std::min(first + round, begin + kLines);
        for (size_t k = begin; k < end; ++k) encode(k, text);
      });
      for (size_t c = 0; c < n; ++c) out_.write(chunks_[c].data(), static_cast<std::streamsize>(chunks_[c].size()));
    }
  }

 private:
  static constexpr size_t kLines = 8192, kChunks = 16;
  std::ostream& out_;
  std::vector<std::string> chunks_;
};

void obj_vectors(ObjLines& lines, std::string_view tag, const std::vector<Vec3>& v) {
  lines.write(v.size(), [&](size_t k, std::string& s) {
    s.append(tag);
    append_number(s, float(v[k].x()));
    s += ' ';
    append_number(s, float(v[k].y()));
    s += ' ';
    append_number(s, float(v[k].z()));
    s += '\n';
  });
}

void obj_faces(ObjLines& lines, const TriangleMesh& mesh, Attributes at) {
  lines.write(mesh.triangles.size(), [&](size_t k, std::string& s) {
    s += 'f';
    for (int c = 0; c < 3; ++c) {
      const long long i = mesh.triangles[k][c] + 1LL;
      s += ' ';
      append_number(s, i);
      if (at.uvs) s += '/', append_number(s, i);
      if (at.normals) s.append(at.uvs ? "/" : "//"), append_number(s, i);
    }
    s += '\n';
  });
}

// The vertex records (x y z [nx ny nz] [u v s t] as float32), then the faces (uchar 3, three int32).
void write_ply_body(std::ostream& out, const TriangleMesh& mesh, Attributes at) {
  using mesh_detail::put_le;
  mesh_detail::PlyRecords records(out);
  const size_t floats = 3 + (at.normals ? 3 : 0) + (at.uvs ? 4 : 0);
  records.write(mesh.positions.size(), 4 * floats, [&](size_t v, char* p) {
    const auto put = [&p](double x) {
      put_le(p, float(x));
      p += 4;
    };
    for (int c = 0; c < 3; ++c) put(mesh.positions[v][c]);
    if (at.normals)
      for (int c = 0; c < 3; ++c) put(mesh.normals[v][c]);
    if (at.uvs)
      for (int twice = 0; twice < 2; ++twice) put(mesh.uvs[v].x()), put(mesh.uvs[v].y());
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
    b.flush();
    ObjLines lines(out);
    obj_vectors(lines, "v ", mesh.positions);
    if (at.normals) obj_vectors(lines, "vn ", mesh.normals);
    lines.write(mesh.uvs.size(), [&](size_t k, std::string& s) {
      s.append("vt ");
      append_number(s, float(mesh.uvs[k].x()));
      s += ' ';
      append_number(s, float(mesh.uvs[k].y()));
      s += '\n';
    });
    if (material) out << "usemtl blobtex\n";
    obj_faces(lines, mesh, at);
  });
}

void write_ply(const TriangleMesh& mesh, const std::filesystem::path& path,
               const std::optional<std::filesystem::path>& texture, bool clamp_texture) {
  const Attributes at = attributes(mesh);
  write_atomically(path, [&](std::ostream& out) {
    Buffer b(out);
    b.text("ply\nformat binary_little_endian 1.0\ncomment written by blobtex\n");
    if (texture) {
      b.text("comment TextureFile ").text(texture->filename().string()).text("\n");
      b.text(clamp_texture ? "comment TextureWrap clamp\n" : "comment TextureWrap repeat\n");
    }
    b.text("element vertex ").number(static_cast<long long>(mesh.positions.size())).text("\n");
    b.text("property float x\nproperty float y\nproperty float z\n");
    if (at.normals) b.text("property float nx\nproperty float ny\nproperty float nz\n");
    // The uvs twice: VTK reads u v, Blender's importer before 4.0 only s t.
    if (at.uvs) b.text("property float u\nproperty float v\nproperty float s\nproperty float t\n");
    b.text("element face ").number(static_cast<long long>(mesh.triangles.size())).text("\n");
    b.text("property list uchar int vertex_indices\nend_header\n");
    b.flush();
    write_ply_body(out, mesh, at);
  });
}

}  // namespace blobtex

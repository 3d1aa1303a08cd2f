// Mesh and trajectory files.
#include "blobtex/output.hpp"
#include "blobtex/pipeline.hpp"

#include <charconv>
#include <string>

namespace blobtex {
namespace fs = std::filesystem;

namespace {

std::string lower_extension(const fs::path& p) {
  std::string e = p.extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

void append_number(std::string& s, double v) {
  char buf[32];
  auto r = std::to_chars(buf, buf + sizeof buf, v);
  s.append(buf, r.ptr);
}

// The MTL beside an OBJ: one material whose diffuse map is the texture PNG.
void write_material(const fs::path& mtl, const fs::path& png) {
  write_atomically(mtl, [&](std::ostream& out) {
    out << "# blobtex material\nnewmtl blobtex\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\nmap_Kd "
        << png.filename().string() << "\n";
  });
}

}  // namespace

void export_textured_mesh(const Scene& scene, const TexturedMesh& textured, const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext != ".obj" && ext != ".ply")
    throw InputError(path.string() + ": unknown mesh format '" + ext + "' (use .obj or .ply)");
  const TriangleMesh mesh = textured.textured ? split_seams(textured.mesh, textured.periodic) : textured.mesh;
  if (ext == ".ply") return write_ply(mesh, path);
  if (!textured.textured) return write_obj(mesh, path);
  // OBJ with its material and texture image beside it; the OBJ goes last so a complete OBJ
  // never points at a missing material.
  const auto textures = load_textures(scene);
  const Texture* texture = nullptr;
  if (scene.texturing.texture) {
    auto it = textures.find(*scene.texturing.texture);
    if (it != textures.end()) texture = &it->second;
  }
  fs::path mtl = path;
  mtl.replace_extension(".mtl");
  if (texture) {
    fs::path png = path;
    png.replace_extension(".png");
    write_png(texture->level(0), png);
    write_material(mtl, png);
    write_obj(mesh, path, mtl);
  } else {
    write_obj(mesh, path);
  }
}

void export_trajectories(const std::vector<std::vector<Vec3>>& paths, const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext != ".obj" && ext != ".ply")
    throw InputError(path.string() + ": unknown trajectory format '" + ext + "' (use .obj or .ply)");
  long long vertices = 0, edges = 0;
  for (const auto& p : paths)
    if (p.size() >= 2) { vertices += static_cast<long long>(p.size()); edges += static_cast<long long>(p.size()) - 1; }
  if (ext == ".obj") {
    write_atomically(path, [&](std::ostream& out) {
      std::string s = "# blobtex particle trajectories\n";
      for (const auto& p : paths)
        for (const Vec3& x : p) {
          if (p.size() < 2) break;
          s += "v ";
          append_number(s, x.x()); s += ' ';
          append_number(s, x.y()); s += ' ';
          append_number(s, x.z()); s += '\n';
        }
      long long base = 1;
      for (const auto& p : paths) {
        if (p.size() < 2) continue;
        s += 'l';
        for (std::size_t k = 0; k < p.size(); ++k) { s += ' '; s += std::to_string(base + static_cast<long long>(k)); }
        s += '\n';
        base += static_cast<long long>(p.size());
      }
      out.write(s.data(), static_cast<std::streamsize>(s.size()));
    });
    return;
  }
  write_atomically(path, [&](std::ostream& out) {
    out << "ply\nformat binary_little_endian 1.0\ncomment blobtex particle trajectories\n"
        << "element vertex " << vertices << "\nproperty float x\nproperty float y\nproperty float z\n"
        << "element edge " << edges << "\nproperty int vertex1\nproperty int vertex2\nend_header\n";
    for (const auto& p : paths) {
      if (p.size() < 2) continue;
      for (const Vec3& x : p) {
        const float f[3] = {float(x.x()), float(x.y()), float(x.z())};
        out.write(reinterpret_cast<const char*>(f), sizeof f);
      }
    }
    int base = 0;
    for (const auto& p : paths) {
      if (p.size() < 2) continue;
      for (std::size_t k = 0; k + 1 < p.size(); ++k) {
        const int e[2] = {base + int(k), base + int(k) + 1};
        out.write(reinterpret_cast<const char*>(e), sizeof e);
      }
      base += static_cast<int>(p.size());
    }
  });
}

}  // namespace blobtex

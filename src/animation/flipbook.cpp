// An animation as one .glb flipbook: a mesh a frame, shown in turn by STEP scale keys.
#include "blobtex/animation.hpp"
#include "blobtex/output.hpp"

#include "frame_loop.hpp"
#include "pipeline/gltf.hpp"

#include <chrono>
#include <cstdio>
#include <map>
#include <mutex>

namespace blobtex {
namespace fs = std::filesystem;

MeshAnimationFile export_mesh_animation(const Scene& scene, const fs::path& path, const MeshAnimationSettings& s) {
  const auto start = std::chrono::steady_clock::now();
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext != ".glb")
    throw InputError(path.string() + ": an animated mesh is written as .glb (for a mesh file a frame, use a folder)");
  const AnimationSettings anim = animation_of(scene);
  const int first = s.first, last = s.last < 0 ? anim.frames : s.last;
  check_range(scene, first, last, anim.frames);
  check_destination(path);
  const TextureSet textures = load_textures(scene);
  const Eigen::Quaterniond turn = turn_up_to_y(scene);
  const int n = last - first;
  MeshAnimationFile file;
  // Frames finish in about the order they start: each goes into the file's buffer once those
  // before it are in, and its own mesh is dropped.
  GlbFlipbook book(n, anim.fps, s.y_up ? Vec3::UnitY() : scene_up(scene), s.quantize);
  std::mutex order;
  std::map<int, GlbMesh> waiting;
  int next = 0;
  FirstHint hint, warning;
  file.counts = for_each_frame(n, s.progress, s.cancel, [&](int k, const Progress& p) {
    const TexturedMesh mesh = frame_mesh(scene, anim.time_of_frame(first + k), s.resolution, has_texturing(scene), p);
    if (hint.wanted(k)) hint.offer(k, lost_particles_hint(scene, mesh));
    if (warning.wanted(k)) warning.offer(k, surface_warning(scene, mesh));
    GlbMesh g = glb_mesh(scene, mesh, textures, s.atlas, path, nullptr, s.y_up ? &turn : nullptr);
    char name[32];
    std::snprintf(name, sizeof name, "frame_%04d", first + k);  // the frame's index in the whole animation
    g.name = name;
    std::lock_guard lock(order);
    file.vertices += g.positions.size() / 3;
    file.triangles += g.indices.size() / 3;
    waiting.emplace(k, std::move(g));
    for (auto it = waiting.find(next); it != waiting.end(); it = waiting.find(next)) {
      book.add(it->second, it->second.name);
      waiting.erase(it);
      ++next;
    }
    return mesh.texturing.counts;
  }, &file.frame_counts);
  book.write(path);
  file.lost_hint = hint.text();
  file.surface_warning = warning.text();
  file.frames = n;
  file.images = book.images();
  file.duration = n / anim.fps;
  file.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return file;
}

}  // namespace blobtex

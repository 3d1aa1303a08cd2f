// An animation as one .glb flipbook: a mesh a frame, shown in turn by STEP scale keys.
#include "blobtex/animation.hpp"
#include "blobtex/output.hpp"

#include "frame_loop.hpp"
#include "pipeline/gltf.hpp"

#include <chrono>
#include <cstdio>
#include <set>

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
  std::vector<GlbMesh> frames(n);
  std::vector<std::string> names(n);
  MeshAnimationFile file;
  file.counts = for_each_frame(n, s.progress, s.cancel, [&](int k, const Progress& p) {
    const TexturedMesh mesh = frame_mesh(scene, anim.time_of_frame(first + k), s.resolution, has_texturing(scene), p);
    frames[k] = glb_mesh(scene, mesh, textures, s.atlas, path, nullptr, s.y_up ? &turn : nullptr);
    char name[32];
    std::snprintf(name, sizeof name, "frame_%04d", first + k);  // the frame's index in the whole animation
    frames[k].name = names[k] = name;
    return mesh.texturing.counts;
  });
  write_glb_frames(frames, names, anim.fps, s.y_up ? Vec3::UnitY() : scene_up(scene), path);
  std::set<const Image*> images;
  for (const GlbMesh& f : frames) {
    file.vertices += f.positions.size() / 3;
    file.triangles += f.indices.size() / 3;
    if (f.texture.image && !f.uvs.empty() && !f.indices.empty()) images.insert(f.texture.image.get());
  }
  file.frames = n;
  file.images = static_cast<int>(images.size());
  file.duration = n / anim.fps;
  file.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return file;
}

}  // namespace blobtex

// Private: binary glTF export, one mesh or a flipbook of frames.
#pragma once

#include "blobtex/mesh.hpp"
#include "blobtex/pipeline.hpp"
#include "blobtex/texture.hpp"

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>

namespace blobtex {

// The texture of a .glb mesh: its image and how viewers are to sample it. Meshes that share an
// image (the frames of a single-support animation) share it in the file too.
struct GlbTexture {
  std::shared_ptr<const Image> image;  // none: an untextured material
  WrapModes wrap = Wrap::repeat;       // glTF's REPEAT, CLAMP_TO_EDGE or MIRRORED_REPEAT, per axis
  bool mipmaps = true;                 // minFilter LINEAR_MIPMAP_LINEAR, else LINEAR
};

// A non-owning handle on an image that outlives the write (a scene texture's level).
inline std::shared_ptr<const Image> borrowed(const Image& image) { return {std::shared_ptr<const Image>(), &image}; }

// One mesh as a .glb stores it: float positions, normals and TEXCOORD_0 (t down the image),
// 32-bit indices, and the positions' bounds, which glTF requires. Encoded frame by frame, so that
// a long sequence holds floats, not the doubles of its meshes.
struct GlbMesh {
  std::vector<float> positions, normals, uvs;  // uvs empty: no TEXCOORD_0
  std::vector<std::uint32_t> indices;
  std::array<float, 3> lo{}, hi{};
  GlbTexture texture;
  std::string name = "surface";
};

// Encodes `mesh` (its uvs, when present, as TEXCOORD_0) with `texture`.
GlbMesh encode_glb_mesh(const TriangleMesh& mesh, GlbTexture texture);

// Writes a .glb of one mesh, texture embedded as PNG, through a temporary file. glTF is +Y up:
// the mesh's node turns the scene's `up` (the camera's) to +Y, so that viewers show the surface
// upright, with the vertex data left in scene coordinates. An empty mesh gives a file with no
// scene (glTF forbids empty accessors).
// With `quantize`, KHR_mesh_quantization (required): see MeshExportSettings::quantize.
void write_glb(const GlbMesh& mesh, const Vec3& up, const std::filesystem::path& path, bool quantize = false);

// Writes a flipbook .glb: frame k's mesh on its own node, shown from k/fps to (k+1)/fps by an
// animation of STEP scale keys (1 while shown, 0 otherwise), the only way glTF 2.0 has to show
// and hide a node. The nodes hang under one root that turns `up` to +Y; without playback, viewers
// show the first frame (with a mesh). A frame with an empty mesh gets no node (nothing shows in its time); the clip
// lasts n/fps all the same. Each distinct image is embedded once. `names` (one per frame) name
// the nodes.
void write_glb_frames(std::span<const GlbMesh> frames, std::span<const std::string> names, double fps,
                      const Vec3& up, const std::filesystem::path& path);

// write_glb_frames a frame at a time: each frame's data goes into the file's buffer as it is
// added (in frame order), so that a long sequence is not also held as its meshes. The same bytes.
class GlbFlipbook {
 public:
  GlbFlipbook(int frames, double fps, const Vec3& up, bool quantize = false);
  ~GlbFlipbook();
  void add(const GlbMesh& frame, const std::string& name);  // frame k at its k-th call
  int images() const;                                        // images embedded so far
  void write(const std::filesystem::path& path);             // after every frame was added

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// The .glb mesh of a textured surface, as export_textured_mesh writes it: a color-blend
// surface's layers baked into one atlas (`atlas`; *is_atlas set), else its seams split and its
// uvs in the texture's placement, with the scene's texture borrowed from `textures` (which must
// outlive the result). `path` names the file in messages. `turn` (optional) rotates positions and
// normals (MeshExportSettings::y_up).
GlbMesh glb_mesh(const Scene& scene, const TexturedMesh& textured, const TextureSet& textures,
                 const AtlasSettings& atlas, const std::filesystem::path& path, bool* is_atlas = nullptr,
                 const Eigen::Quaterniond* turn = nullptr);

// The camera's up, which the renders show as up (glTF's root node turns it to +Y).
Vec3 scene_up(const Scene& scene);

// The shortest rotation that takes `up` to +Y.
Eigen::Quaterniond turn_to_y(const Vec3& up);

}  // namespace blobtex

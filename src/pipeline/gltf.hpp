// Private: binary glTF export.
#pragma once

#include "blobtex/mesh.hpp"
#include "blobtex/texture.hpp"

#include <filesystem>

namespace blobtex {

// The texture of a .glb: its image and how viewers are to sample it.
struct GlbTexture {
  const Image* image = nullptr;  // none: an untextured material
  Wrap wrap = Wrap::repeat;      // glTF's REPEAT, CLAMP_TO_EDGE or MIRRORED_REPEAT
  bool mipmaps = true;           // minFilter LINEAR_MIPMAP_LINEAR, else LINEAR
};

// Writes a .glb with positions, normals, TEXCOORD_0 (when uvs are present) and the texture
// embedded as PNG (when given), through a temporary file. glTF is +Y up: the mesh's node turns
// the scene's `up` (the camera's) to +Y, so that viewers show the surface upright, with the
// vertex data left in scene coordinates.
void write_glb(const TriangleMesh& mesh, const GlbTexture& texture, const Vec3& up, const std::filesystem::path& path);

}  // namespace blobtex

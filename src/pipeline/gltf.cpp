// Binary glTF 2.0 (.glb) export through tinygltf: one mesh, one material with the texture.
// Eigen's FromTwoVectors instantiates JacobiSVD, whose AVX-512 intrinsics draw GCC 12's false
// -Wmaybe-uninitialized warnings (as in seams.cpp): silenced before any header is read.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "gltf.hpp"

#include "blobtex/output.hpp"

#include <stb_image_write.h>
#include <tiny_gltf.h>

#include <cstring>
#include <fstream>

namespace blobtex {

namespace {

// Appends raw bytes to the single buffer, 4-byte aligned, and returns a buffer view on them.
int add_view(tinygltf::Model& model, const void* data, std::size_t bytes, int target) {
  auto& buffer = model.buffers[0].data;
  while (buffer.size() % 4) buffer.push_back(0);
  const std::size_t offset = buffer.size();
  buffer.resize(offset + bytes);
  if (bytes) std::memcpy(buffer.data() + offset, data, bytes);  // data may be null when empty
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = offset;
  view.byteLength = bytes;
  if (target) view.target = target;
  model.bufferViews.push_back(view);
  return static_cast<int>(model.bufferViews.size()) - 1;
}

int add_accessor(tinygltf::Model& model, int view, int component, std::size_t count, int type,
                 std::vector<double> min = {}, std::vector<double> max = {}) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.componentType = component;
  a.count = count;
  a.type = type;
  a.minValues = std::move(min);
  a.maxValues = std::move(max);
  model.accessors.push_back(a);
  return static_cast<int>(model.accessors.size()) - 1;
}

int gltf_wrap(Wrap wrap) {
  switch (wrap) {
    case Wrap::clamp: return TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;
    case Wrap::mirror: return TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT;
    case Wrap::repeat: break;
  }
  return TINYGLTF_TEXTURE_WRAP_REPEAT;
}

void add_texture(tinygltf::Model& model, const GlbTexture& t, tinygltf::Material& material) {
  const std::vector<unsigned char> png = encode_png(*t.image);
  tinygltf::Image img;
  img.bufferView = add_view(model, png.data(), png.size(), 0);
  img.mimeType = "image/png";
  model.images.push_back(img);
  tinygltf::Sampler sampler;
  sampler.magFilter = TINYGLTF_TEXTURE_FILTER_LINEAR;
  sampler.minFilter = t.mipmaps ? TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_LINEAR : TINYGLTF_TEXTURE_FILTER_LINEAR;
  sampler.wrapS = sampler.wrapT = gltf_wrap(t.wrap);
  model.samplers.push_back(sampler);
  tinygltf::Texture texture;
  texture.sampler = 0;
  texture.source = 0;
  model.textures.push_back(texture);
  material.pbrMetallicRoughness.baseColorTexture.index = 0;
}

}  // namespace

void write_glb(const TriangleMesh& mesh, const GlbTexture& texture, const Vec3& up, const std::filesystem::path& path) {
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "blobtex";
  const auto write = [&] {
    write_atomically(path, [&](std::ostream& out) {
      tinygltf::TinyGLTF writer;
      if (!writer.WriteGltfSceneToStream(&model, out, false, true)) throw RunError(path.string() + ": cannot write glTF");
    });
  };
  // An empty surface (e.g. an iso-value above the field's maximum) gives a file with no mesh
  // or scene: glTF forbids empty accessors and buffer views (and tinygltf drops an empty scene).
  if (mesh.triangles.empty()) return write();
  model.buffers.resize(1);

  std::vector<float> positions, normals, uvs;
  std::vector<double> lo(3, std::numeric_limits<double>::infinity()), hi(3, -std::numeric_limits<double>::infinity());
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
    for (int k = 0; k < 3; ++k) {
      const float p = static_cast<float>(mesh.positions[v][k]);
      positions.push_back(p);
      lo[k] = std::min<double>(lo[k], p);
      hi[k] = std::max<double>(hi[k], p);
      normals.push_back(mesh.normals.empty() ? 0.0f : static_cast<float>(mesh.normals[v][k]));
    }
    if (!mesh.uvs.empty()) {
      uvs.push_back(static_cast<float>(mesh.uvs[v].x()));
      uvs.push_back(static_cast<float>(1.0 - mesh.uvs[v].y()));  // glTF's t runs down the image
    }
  }
  std::vector<std::uint32_t> indices;
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) indices.push_back(static_cast<std::uint32_t>(t[k]));

  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  const std::size_t n = mesh.positions.size();
  prim.attributes["POSITION"] = add_accessor(model, add_view(model, positions.data(), positions.size() * 4, TINYGLTF_TARGET_ARRAY_BUFFER),
                                             TINYGLTF_COMPONENT_TYPE_FLOAT, n, TINYGLTF_TYPE_VEC3, lo, hi);
  prim.attributes["NORMAL"] = add_accessor(model, add_view(model, normals.data(), normals.size() * 4, TINYGLTF_TARGET_ARRAY_BUFFER),
                                           TINYGLTF_COMPONENT_TYPE_FLOAT, n, TINYGLTF_TYPE_VEC3);
  if (!uvs.empty())
    prim.attributes["TEXCOORD_0"] = add_accessor(model, add_view(model, uvs.data(), uvs.size() * 4, TINYGLTF_TARGET_ARRAY_BUFFER),
                                                 TINYGLTF_COMPONENT_TYPE_FLOAT, n, TINYGLTF_TYPE_VEC2);
  prim.indices = add_accessor(model, add_view(model, indices.data(), indices.size() * 4, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                              TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, indices.size(), TINYGLTF_TYPE_SCALAR);

  tinygltf::Material material;
  material.name = "blobtex";
  material.pbrMetallicRoughness.metallicFactor = 0;
  material.pbrMetallicRoughness.roughnessFactor = 0.8;
  if (texture.image && !uvs.empty()) add_texture(model, texture, material);
  model.materials.push_back(material);
  prim.material = 0;

  tinygltf::Mesh m;
  m.name = "surface";
  m.primitives.push_back(prim);
  model.meshes.push_back(m);
  tinygltf::Node node;
  node.mesh = 0;
  const Eigen::Quaterniond turn = Eigen::Quaterniond::FromTwoVectors(up, Vec3::UnitY());
  if (!turn.isApprox(Eigen::Quaterniond::Identity(), 1e-15)) node.rotation = {turn.x(), turn.y(), turn.z(), turn.w()};
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;
  write();
}

}  // namespace blobtex

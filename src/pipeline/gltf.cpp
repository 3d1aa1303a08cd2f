// Binary glTF 2.0 (.glb) export through tinygltf: one mesh, or a flipbook of frame meshes.
// Eigen's FromTwoVectors instantiates JacobiSVD, whose AVX-512 intrinsics draw GCC 12's false
// -Wmaybe-uninitialized warnings (as in seams.cpp): silenced before any header is read.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include "gltf.hpp"

#include "blobtex/output.hpp"

#include <stb_image_write.h>
#include <nlohmann/json.hpp>
#include <tiny_gltf.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <tuple>
#include <type_traits>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <sstream>

namespace blobtex {

namespace {

// Appends raw bytes to the single buffer, 4-byte aligned, and returns a buffer view on them
// (`stride`: byteStride, for vertex attributes padded to 4 bytes; 0: none).
int add_view(tinygltf::Model& model, const void* data, std::size_t bytes, int target, int stride = 0) {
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
  if (stride) view.byteStride = stride;
  model.bufferViews.push_back(view);
  return static_cast<int>(model.bufferViews.size()) - 1;
}

int add_accessor(tinygltf::Model& model, int view, int component, std::size_t count, int type,
                 std::vector<double> min = {}, std::vector<double> max = {}, bool normalized = false) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.componentType = component;
  a.normalized = normalized;
  a.count = count;
  a.type = type;
  a.minValues = std::move(min);
  a.maxValues = std::move(max);
  model.accessors.push_back(a);
  return static_cast<int>(model.accessors.size()) - 1;
}

// A float accessor over `values` (count = values / components).
int add_floats(tinygltf::Model& model, const std::vector<float>& values, int type, int components, int target,
               std::vector<double> min = {}, std::vector<double> max = {}) {
  const int view = add_view(model, values.data(), values.size() * 4, target);
  return add_accessor(model, view, TINYGLTF_COMPONENT_TYPE_FLOAT, values.size() / components, type, std::move(min),
                      std::move(max));
}

// KHR_mesh_quantization: vertex attributes as normalized integers, each vertex's padded to 4 bytes.
// `values` (`components` a vertex) map to integers by q = round(v · top), clamped to ±top (or
// [0, top] when unsigned); min and max, as glTF asks of POSITION, are the integers'.
template <class Int>
int add_normalized(tinygltf::Model& model, const std::vector<float>& values, int components, int type, int component,
                   double top, bool bounds, const std::function<double(std::size_t, int)>& value) {
  const std::size_t count = values.size() / std::size_t(components);
  const int stride = (components * int(sizeof(Int)) + 3) / 4 * 4;
  const std::size_t per = std::size_t(stride) / sizeof(Int);
  std::vector<Int> out(count * per, Int(0));
  std::vector<double> lo(components, top), hi(components, -top);
  const double bottom = std::is_signed_v<Int> ? -top : 0.0;
  for (std::size_t v = 0; v < count; ++v)
    for (int c = 0; c < components; ++c) {
      const double q = std::clamp(std::round(value(v, c) * top), bottom, top);
      out[v * per + std::size_t(c)] = static_cast<Int>(q);
      lo[c] = std::min(lo[c], q), hi[c] = std::max(hi[c], q);
    }
  const int view = add_view(model, out.data(), out.size() * sizeof(Int), TINYGLTF_TARGET_ARRAY_BUFFER, stride);
  return add_accessor(model, view, component, count, type, bounds ? lo : std::vector<double>{},
                      bounds ? hi : std::vector<double>{}, true);
}

// One number for a pair of wraps, for the keys of shared materials and textures.
int wrap_key(const WrapModes& w) { return 8 * int(w.u) + int(w.v); }

int gltf_wrap(Wrap wrap) {
  switch (wrap) {
    case Wrap::clamp:
    case Wrap::border: return TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE;  // a border comes as a ring of it
    case Wrap::mirror: return TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT;
    case Wrap::repeat: break;
  }
  return TINYGLTF_TEXTURE_WRAP_REPEAT;
}

constexpr const char* kTextureTransform = "KHR_texture_transform";

// A quantized mesh's uv box: its uvs are stored as (uv − offset) / scale, in [0, 1], and its
// material's KHR_texture_transform maps them back. Identity for uvs already in [0, 1].
struct UvBox {
  std::array<double, 2> offset{0, 0}, scale{1, 1};
  bool identity() const { return offset == std::array<double, 2>{0, 0} && scale == std::array<double, 2>{1, 1}; }
};

// Builds a model's materials: one per distinct (image, sampling, uv box), each image embedded once, and
// one plain material for untextured meshes.
class Materials {
 public:
  explicit Materials(tinygltf::Model& model) : model_(model) {}

  // A borrowed image (no owner: a scene texture's level) outlives the writer and is looked up by
  // its address. An owned one (a frame's atlas) may be freed once its frame is in the model and
  // its address reused by the next frame's, so it is never looked up: it has no other user.
  // `uv_box`: the KHR_texture_transform that maps the mesh's stored uvs back (none: identity).
  int of(const GlbMesh& mesh, const UvBox* uv_box = nullptr) {
    const GlbTexture& t = mesh.texture;
    const bool textured = t.image && !mesh.uvs.empty();
    const bool lasting = !textured || t.image.use_count() == 0;
    const UvBox box = textured && uv_box ? *uv_box : UvBox{};
    const Key key{textured ? t.image.get() : nullptr, textured ? wrap_key(t.wrap) : 0, textured && t.mipmaps,
                  {box.offset[0], box.offset[1], box.scale[0], box.scale[1]}};
    if (!lasting) return add_material(&t, box);
    if (const auto it = materials_.find(key); it != materials_.end()) return it->second;
    return materials_[key] = add_material(textured ? &t : nullptr, box);
  }

  int images() const { return static_cast<int>(model_.images.size()); }

 private:
  using Key = std::tuple<const Image*, int, bool, std::array<double, 4>>;

  int add_material(const GlbTexture* t, const UvBox& box) {
    tinygltf::Material material;
    material.name = "blobtex";
    material.pbrMetallicRoughness.metallicFactor = 0;
    material.pbrMetallicRoughness.roughnessFactor = 0.8;
    if (t) {
      tinygltf::TextureInfo& info = material.pbrMetallicRoughness.baseColorTexture;
      info.index = texture(*t);
      if (!box.identity()) info.extensions[kTextureTransform] = texture_transform(box);
    }
    model_.materials.push_back(material);
    return static_cast<int>(model_.materials.size()) - 1;
  }

  // uv' = offset + scale · uv (no rotation); the extension is then required, as without it a
  // viewer would sample the stored [0, 1] uvs.
  tinygltf::Value texture_transform(const UvBox& box) {
    for (auto* list : {&model_.extensionsUsed, &model_.extensionsRequired})
      if (std::find(list->begin(), list->end(), kTextureTransform) == list->end()) list->push_back(kTextureTransform);
    const auto pair = [](const std::array<double, 2>& a) {
      return tinygltf::Value(tinygltf::Value::Array{tinygltf::Value(a[0]), tinygltf::Value(a[1])});
    };
    tinygltf::Value::Object transform;
    transform["offset"] = pair(box.offset);
    transform["scale"] = pair(box.scale);
    return tinygltf::Value(std::move(transform));
  }

  // One texture (image and sampler) per distinct lasting (image, sampling): the materials of a
  // quantized flipbook's frames differ only in their uv transforms, and share it.
  int texture(const GlbTexture& t) {
    const bool lasting = t.image.use_count() == 0;
    const TextureKey key{t.image.get(), wrap_key(t.wrap), t.mipmaps};
    if (const auto it = textures_.find(key); lasting && it != textures_.end()) return it->second;
    const int index = add_texture(t, lasting);
    if (lasting) textures_[key] = index;
    return index;
  }

  int add_texture(const GlbTexture& t, bool lasting) {
    int source = 0;
    if (const auto it = images_.find(t.image.get()); lasting && it != images_.end()) source = it->second;
    else {
      const std::vector<unsigned char> png = encode_png(*t.image);
      tinygltf::Image img;
      img.bufferView = add_view(model_, png.data(), png.size(), 0);
      img.mimeType = "image/png";
      model_.images.push_back(img);
      source = static_cast<int>(model_.images.size()) - 1;
      if (lasting) images_[t.image.get()] = source;
    }
    tinygltf::Sampler sampler;
    sampler.magFilter = TINYGLTF_TEXTURE_FILTER_LINEAR;
    sampler.minFilter = t.mipmaps ? TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_LINEAR : TINYGLTF_TEXTURE_FILTER_LINEAR;
    sampler.wrapS = gltf_wrap(t.wrap.u);
    sampler.wrapT = gltf_wrap(t.wrap.v);
    model_.samplers.push_back(sampler);
    tinygltf::Texture texture;
    texture.sampler = static_cast<int>(model_.samplers.size()) - 1;
    texture.source = source;
    model_.textures.push_back(texture);
    return static_cast<int>(model_.textures.size()) - 1;
  }

  using TextureKey = std::tuple<const Image*, int, bool>;
  tinygltf::Model& model_;
  std::map<Key, int> materials_;
  std::map<TextureKey, int> textures_;
  std::map<const Image*, int> images_;
};

// A quantized mesh's position grid: positions are stored as (p − centre) / half in [−1, 1], and its
// node scales them back by `half` (one factor on all axes, so that the normals keep their
// directions) and moves them by `centre`.
struct Grid {
  Vec3 centre = Vec3::Zero();
  double half = 1;
};
Grid grid_of(const GlbMesh& mesh) {
  Grid g;
  double half = 0;
  for (int k = 0; k < 3; ++k) {
    g.centre[k] = 0.5 * (double(mesh.lo[k]) + double(mesh.hi[k]));
    half = std::max(half, 0.5 * (double(mesh.hi[k]) - double(mesh.lo[k])));
  }
  if (half > 0 && std::isfinite(half)) g.half = half;
  return g;
}

constexpr const char* kQuantization = "KHR_mesh_quantization";

// The largest image side times the uv span that 16-bit uvs may cover: a step of at most a quarter
// texel, which is what [0, 1] uvs on the largest image a scene may hold (16384²) get.
constexpr double kUvTexels = 16384;

// How a quantized mesh stores its uvs: on their own box (KHR_texture_transform maps them back;
// ours run past [0, 1] where the texture repeats), as they are when they lie in [0, 1], or none
// (floats) when 16 bits over the box would step more than a quarter texel of the mesh's image.
std::optional<UvBox> quantized_uvs(const GlbMesh& mesh) {
  const auto& t = mesh.uvs;
  if (t.empty()) return std::nullopt;
  // Within half a step of [0, 1] (e.g. −1e-17 from a rounding): the step's own clamp covers it.
  constexpr double slack = 0.5 / 65535;
  if (std::all_of(t.begin(), t.end(), [](float x) { return x >= -slack && x <= 1 + slack; })) return UvBox{};
  if (!mesh.texture.image) return std::nullopt;  // nothing samples them: left as they are
  const int sides[2] = {mesh.texture.image->width, mesh.texture.image->height};
  UvBox box;
  for (int c = 0; c < 2; ++c) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (std::size_t k = std::size_t(c); k < t.size(); k += 2) {
      lo = std::min(lo, double(t[k]));
      hi = std::max(hi, double(t[k]));
    }
    if (!std::isfinite(lo) || !std::isfinite(hi)) return std::nullopt;
    box.offset[c] = lo;
    box.scale[c] = hi > lo ? hi - lo : 1;
    if (box.scale[c] * sides[c] > kUvTexels) return std::nullopt;
  }
  return box;
}

// Adds `mesh` to the model and returns its index (-1 for an empty mesh, which glTF cannot hold).
// With `grid`, quantized (KHR_mesh_quantization): positions as 16-bit integers on the grid,
// normals as bytes, uvs as 16-bit integers on their box (quantized_uvs).
int add_mesh(tinygltf::Model& model, Materials& materials, const GlbMesh& mesh, const Grid* grid = nullptr) {
  if (mesh.indices.empty()) return -1;
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  if (!grid) {
    prim.attributes["POSITION"] = add_floats(model, mesh.positions, TINYGLTF_TYPE_VEC3, 3, TINYGLTF_TARGET_ARRAY_BUFFER,
                                             {mesh.lo.begin(), mesh.lo.end()}, {mesh.hi.begin(), mesh.hi.end()});
    prim.attributes["NORMAL"] = add_floats(model, mesh.normals, TINYGLTF_TYPE_VEC3, 3, TINYGLTF_TARGET_ARRAY_BUFFER);
  } else {
    const auto& p = mesh.positions;
    const auto& n = mesh.normals;
    prim.attributes["POSITION"] = add_normalized<std::int16_t>(
        model, p, 3, TINYGLTF_TYPE_VEC3, TINYGLTF_COMPONENT_TYPE_SHORT, 32767, true,
        [&](std::size_t v, int c) { return (double(p[3 * v + std::size_t(c)]) - grid->centre[c]) / grid->half; });
    prim.attributes["NORMAL"] = add_normalized<std::int8_t>(model, n, 3, TINYGLTF_TYPE_VEC3, TINYGLTF_COMPONENT_TYPE_BYTE, 127,
                                                            false, [&](std::size_t v, int c) { return double(n[3 * v + std::size_t(c)]); });
  }
  const std::optional<UvBox> uv_box = grid ? quantized_uvs(mesh) : std::nullopt;
  if (uv_box) {
    const auto& t = mesh.uvs;
    const UvBox& b = *uv_box;
    prim.attributes["TEXCOORD_0"] = add_normalized<std::uint16_t>(
        model, t, 2, TINYGLTF_TYPE_VEC2, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, 65535, false,
        [&](std::size_t v, int c) { return (double(t[2 * v + std::size_t(c)]) - b.offset[c]) / b.scale[c]; });
  } else if (!mesh.uvs.empty()) {
    prim.attributes["TEXCOORD_0"] = add_floats(model, mesh.uvs, TINYGLTF_TYPE_VEC2, 2, TINYGLTF_TARGET_ARRAY_BUFFER);
  }
  // 16-bit indices when the vertices allow (at most 65 535 of them): half the index bytes.
  const std::uint32_t top = *std::max_element(mesh.indices.begin(), mesh.indices.end());
  if (top < 65535) {
    const std::vector<std::uint16_t> shorts(mesh.indices.begin(), mesh.indices.end());
    const int view = add_view(model, shorts.data(), shorts.size() * 2, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    prim.indices = add_accessor(model, view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, shorts.size(), TINYGLTF_TYPE_SCALAR);
  } else {
    const int view = add_view(model, mesh.indices.data(), mesh.indices.size() * 4, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    prim.indices = add_accessor(model, view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, mesh.indices.size(),
                                TINYGLTF_TYPE_SCALAR);
  }
  prim.material = materials.of(mesh, uv_box ? &*uv_box : nullptr);
  tinygltf::Mesh m;
  m.name = mesh.name;
  m.primitives.push_back(prim);
  model.meshes.push_back(m);
  return static_cast<int>(model.meshes.size()) - 1;
}

// The rotation that turns the scene's up to glTF's +Y (none when it already is +Y).
std::vector<double> up_turn(const Vec3& up) {
  const Eigen::Quaterniond turn = turn_to_y(up);
  if (turn.isApprox(Eigen::Quaterniond::Identity(), 1e-15)) return {};
  return {turn.x(), turn.y(), turn.z(), turn.w()};
}

tinygltf::Model new_model(bool quantize = false) {
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "blobtex";
  model.buffers.resize(1);
  if (quantize) {  // a viewer without it cannot read the integer attributes: required
    model.extensionsUsed.push_back(kQuantization);
    model.extensionsRequired.push_back(kQuantization);
  }
  return model;
}

// Writes a GLB chunk: its length, its type, the bytes, padded to 4 bytes with `pad`.
void write_chunk(std::ostream& out, std::uint32_t type, const void* data, std::size_t bytes, char pad) {
  const std::size_t padding = (4 - bytes % 4) % 4;
  const std::uint32_t head[2] = {static_cast<std::uint32_t>(bytes + padding), type};
  out.write(reinterpret_cast<const char*>(head), sizeof head);
  out.write(static_cast<const char*>(data), static_cast<std::streamsize>(bytes));
  for (std::size_t k = 0; k < padding; ++k) out.put(pad);
}

// tinygltf's GLB writer copies the whole buffer into its binary chunk, a second copy of a
// flipbook's hundreds of MB at the peak. So tinygltf serializes the JSON, with the buffer
// moved out, and the container (glTF 2.0 §4.4: a 12-byte header, the JSON chunk padded with
// spaces, the BIN chunk with zeros) is written here around the model's own bytes: the same file.
void write_model(tinygltf::Model& model, const std::filesystem::path& path) {
  if (model.buffers[0].data.empty()) model.buffers.clear();  // glTF forbids an empty buffer
  std::vector<unsigned char> data;  // the BIN chunk, out of tinygltf's sight while it writes
  if (!model.buffers.empty()) data.swap(model.buffers[0].data);
  std::ostringstream glb;
  tinygltf::TinyGLTF writer;
  const bool written = writer.WriteGltfSceneToStream(&model, glb, false, true);
  const std::string head = glb.str();
  std::uint32_t json_bytes = 0;
  if (written && head.size() >= 20) std::memcpy(&json_bytes, head.data() + 12, 4);
  if (!written || head.size() < 20 + std::size_t(json_bytes)) throw RunError(path.string() + ": cannot write glTF");
  nlohmann::json json = nlohmann::json::parse(head.begin() + 20, head.begin() + 20 + json_bytes);
  if (!data.empty()) json["buffers"][0]["byteLength"] = data.size();
  const std::string text = json.dump();
  const auto padded = [](std::size_t n) { return n + (4 - n % 4) % 4; };
  const std::size_t total = 12 + 8 + padded(text.size()) + (data.empty() ? 0 : 8 + padded(data.size()));
  if (total > std::numeric_limits<std::uint32_t>::max())
    throw RunError(path.string() + ": more than 4 GiB, which GLB cannot hold");
  write_atomically(path, [&](std::ostream& out) {
    const std::uint32_t header[3] = {0x46546C67, 2, static_cast<std::uint32_t>(total)};  // "glTF", version 2
    out.write(reinterpret_cast<const char*>(header), sizeof header);
    write_chunk(out, 0x4E4F534A, text.data(), text.size(), ' ');  // "JSON"
    if (!data.empty()) write_chunk(out, 0x004E4942, data.data(), data.size(), '\0');  // "BIN"
  });
  if (!model.buffers.empty()) data.swap(model.buffers[0].data);  // the caller's model as it was
}

// The STEP scale keys that show frame k of n from k/fps to (k+1)/fps: scale 0 before (from time
// 0) and after, 1 while shown. Every channel ends with a key at n/fps, so that the clip lasts n
// frames whichever frames have a mesh, and a looping viewer shows the last as long as the others.
void add_frame_keys(tinygltf::Model& model, tinygltf::Animation& animation, int node, int k, int n, double fps,
                    float shown = 1) {
  std::vector<float> times, scales;
  const auto key = [&](int frame, float scale) {
    times.push_back(static_cast<float>(frame / fps));
    scales.insert(scales.end(), {scale, scale, scale});
  };
  if (k > 0) key(0, 0);
  key(k, shown);
  if (k + 1 < n) key(k + 1, 0);
  key(n, k + 1 < n ? 0 : shown);
  tinygltf::AnimationSampler sampler;
  sampler.input = add_floats(model, times, TINYGLTF_TYPE_SCALAR, 1, 0, {times.front()}, {times.back()});
  sampler.output = add_floats(model, scales, TINYGLTF_TYPE_VEC3, 3, 0);
  sampler.interpolation = "STEP";
  animation.samplers.push_back(sampler);
  tinygltf::AnimationChannel channel;
  channel.sampler = static_cast<int>(animation.samplers.size()) - 1;
  channel.target_node = node;
  channel.target_path = "scale";
  animation.channels.push_back(channel);
}

}  // namespace

Eigen::Quaterniond turn_to_y(const Vec3& up) { return Eigen::Quaterniond::FromTwoVectors(up, Vec3::UnitY()); }

// Here, where FromTwoVectors' false warnings are silenced (see the top of this file).
Eigen::Quaterniond turn_up_to_y(const Scene& scene) { return turn_to_y(scene_up(scene)); }

GlbMesh encode_glb_mesh(const TriangleMesh& mesh, GlbTexture texture) {
  GlbMesh g;
  g.texture = std::move(texture);
  const std::size_t n = mesh.positions.size();
  g.positions.reserve(3 * n);
  g.normals.reserve(3 * n);
  g.lo.fill(std::numeric_limits<float>::infinity());
  g.hi.fill(-std::numeric_limits<float>::infinity());
  for (std::size_t v = 0; v < n; ++v)
    for (int k = 0; k < 3; ++k) {
      const float p = static_cast<float>(mesh.positions[v][k]);
      g.positions.push_back(p);
      g.lo[k] = std::min(g.lo[k], p);
      g.hi[k] = std::max(g.hi[k], p);
      g.normals.push_back(mesh.normals.empty() ? 0.0f : static_cast<float>(mesh.normals[v][k]));
    }
  if (!mesh.uvs.empty()) {
    g.uvs.reserve(2 * n);
    for (const Vec2& uv : mesh.uvs) {
      g.uvs.push_back(static_cast<float>(uv.x()));
      g.uvs.push_back(static_cast<float>(1.0 - uv.y()));  // glTF's t runs down the image
    }
  }
  g.indices.reserve(3 * mesh.triangles.size());
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) g.indices.push_back(static_cast<std::uint32_t>(t[k]));
  return g;
}

void write_glb(const GlbMesh& mesh, const Vec3& up, const std::filesystem::path& path, bool quantize) {
  tinygltf::Model model = new_model(quantize);
  // An empty surface (e.g. an iso-value above the field's maximum) gives a file with no mesh
  // or scene: glTF forbids empty accessors and buffer views (and tinygltf drops an empty scene).
  if (!mesh.indices.empty()) {
    Materials materials(model);
    tinygltf::Node node;
    const Grid grid = grid_of(mesh);
    node.mesh = add_mesh(model, materials, mesh, quantize ? &grid : nullptr);
    node.rotation = up_turn(up);
    if (quantize) {  // world = R (centre + half · q): T = R centre, S = half
      const Vec3 t = turn_to_y(up) * grid.centre;
      node.translation = {t.x(), t.y(), t.z()};
      node.scale = {grid.half, grid.half, grid.half};
    }
    model.nodes.push_back(node);
    tinygltf::Scene scene;
    scene.nodes.push_back(0);
    model.scenes.push_back(scene);
    model.defaultScene = 0;
  }
  write_model(model, path);
}

struct GlbFlipbook::State {
  explicit State(bool quantize) : model(new_model(quantize)), quantize(quantize) {}
  tinygltf::Model model;
  Materials materials{model};
  tinygltf::Animation animation;
  int frames = 0, added = 0;
  double fps = 24;
  Vec3 up = Vec3::UnitZ();
  bool quantize = false;
  bool first = true;  // no frame with a mesh yet
};

GlbFlipbook::GlbFlipbook(int frames, double fps, const Vec3& up, bool quantize)
    : state_(std::make_unique<State>(quantize)) {
  if (frames < 0) throw std::invalid_argument("GlbFlipbook: a negative frame count");
  if (!(fps > 0)) throw std::invalid_argument("GlbFlipbook: fps must be positive");
  state_->frames = frames;
  state_->fps = fps;
  state_->up = up;
  state_->animation.name = "frames";
}

GlbFlipbook::~GlbFlipbook() = default;

void GlbFlipbook::add(const GlbMesh& frame, const std::string& name) {
  State& s = *state_;
  if (s.added >= s.frames) throw std::invalid_argument("GlbFlipbook: more frames than announced");
  const int k = s.added++;
  if (frame.indices.empty()) return;  // an empty surface: nothing to show in its time
  tinygltf::Model& model = s.model;
  if (s.first) {  // the root, before the first frame's node
    tinygltf::Node root;
    root.name = "blobtex";
    root.rotation = up_turn(s.up);
    model.nodes.push_back(root);
  }
  // The buffer grows to about the frames so far, scaled to all of them, not to twice its size.
  auto& buffer = model.buffers[0].data;
  const std::size_t estimate = buffer.size() + (frame.positions.size() + frame.normals.size() + frame.uvs.size()) * 4 +
                               frame.indices.size() * 4 + 4096;
  if (estimate > buffer.capacity())
    buffer.reserve(std::max(estimate, estimate / std::size_t(k + 1) * std::size_t(s.frames) + estimate / 16));
  tinygltf::Node node;
  node.name = name;
  const Grid grid = grid_of(frame);
  node.mesh = add_mesh(model, s.materials, frame, s.quantize ? &grid : nullptr);
  // Shown at scale 1, or a quantized frame at its grid's scale (and moved to its centre).
  const float shown = s.quantize ? static_cast<float>(grid.half) : 1.0f;
  if (s.quantize) {
    node.translation = {grid.centre.x(), grid.centre.y(), grid.centre.z()};
    node.scale = {shown, shown, shown};
  }
  if (!s.first) node.scale = {0, 0, 0};  // without playback, the first frame with a mesh shows alone
  s.first = false;
  model.nodes.push_back(node);
  const int index = static_cast<int>(model.nodes.size()) - 1;
  model.nodes[0].children.push_back(index);
  if (s.frames > 1) add_frame_keys(model, s.animation, index, k, s.frames, s.fps, shown);
}

int GlbFlipbook::images() const { return state_->materials.images(); }

void GlbFlipbook::write(const std::filesystem::path& path) {
  State& s = *state_;
  if (s.added != s.frames) throw std::invalid_argument("GlbFlipbook: fewer frames than announced");
  if (!s.first) {
    if (s.frames > 1) s.model.animations.push_back(s.animation);
    tinygltf::Scene scene;
    scene.nodes.push_back(0);
    s.model.scenes.push_back(scene);
    s.model.defaultScene = 0;
  }
  write_model(s.model, path);
}

void write_glb_frames(std::span<const GlbMesh> frames, std::span<const std::string> names, double fps,
                      const Vec3& up, const std::filesystem::path& path) {
  if (frames.size() != names.size()) throw std::invalid_argument("write_glb_frames: a name for every frame");
  GlbFlipbook book(static_cast<int>(frames.size()), fps, up, false);
  for (std::size_t k = 0; k < frames.size(); ++k) book.add(frames[k], names[k]);
  book.write(path);
}

}  // namespace blobtex

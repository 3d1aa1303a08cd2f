// Mesh and trajectory files.
#include "gltf.hpp"
#include "mesh/ply_records.hpp"

#include "blobtex/output.hpp"
#include "blobtex/pipeline.hpp"
#include "common/text.hpp"

#include <charconv>
#include <cstdio>
#include <optional>
#include <stdexcept>
#include <string>

namespace blobtex {
namespace fs = std::filesystem;

namespace {

using detail::lower_extension;

void append_number(std::string& s, double v) {
  char buf[32];
  auto r = std::to_chars(buf, buf + sizeof buf, v);
  s.append(buf, r.ptr);
}

// The MTL beside an OBJ: one material whose diffuse map is the texture PNG (clamped to its
// edges for a texture that ends; MTL has no mirrored repeat or border, see with_image).
void write_material(const fs::path& mtl, const fs::path& png, bool clamp) {
  write_atomically(mtl, [&](std::ostream& out) {
    out << "# blobtex material\nnewmtl blobtex\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\nmap_Kd "
        << (clamp ? "-clamp on " : "") << png.filename().string() << "\n";
  });
}

// `n` copies of the image side by side along texture axis `axis` (0: u, the columns; 1: v, the
// rows, tile 0 at the bottom), copy k being tile `first + k` of the texture's coordinate along
// that axis: under `mirror`, odd tiles are the image mirrored, as the mirror wrap reads them
// (mirror(x) = x − ⌊x⌋ on even tiles, 1 − that on odd ones). Over st' = (st − first) / n a
// repeating (or clamping) sampler then reads what the wrap reads over st, neighbouring texels
// included.
Image tiles_along(const Image& im, int axis, int n, bool mirror, long long first) {
  const int w = im.width, h = im.height;
  Image out;
  out.width = axis == 0 ? n * w : w;
  out.height = axis == 1 ? n * h : h;
  out.rgb.resize(static_cast<std::size_t>(out.width) * out.height * 3);
  for (int r = 0; r < out.height; ++r)
    for (int j = 0; j < out.width; ++j) {
      int x = j, y = r;
      if (axis == 0) {
        const int k = j / w;
        x = j % w;
        if (mirror && ((first + k) & 1)) x = w - 1 - x;
      } else {
        const int k = n - 1 - r / h;  // row 0 is the top: the last tile
        y = r % h;
        if (mirror && ((first + k) & 1)) y = h - 1 - y;
      }
      const unsigned char* from = &im.rgb[(static_cast<std::size_t>(y) * w + x) * 3];
      std::copy_n(from, 3, &out.rgb[(static_cast<std::size_t>(r) * out.width + j) * 3]);
    }
  return out;
}

// The finest pyramid level whose width times `nu` and height times `nv` stay within an image
// file's largest side (a 16384² texture would tile to GiBs).
const Image& tile_source(const Texture& texture, long long nu, long long nv) {
  int level = 0;
  const auto fits = [&](int l) {
    return nu * texture.level(l).width <= SceneLimits::max_texture_side &&
           nv * texture.level(l).height <= SceneLimits::max_texture_side;
  };
  while (level + 1 < texture.level_count() && !fits(level)) ++level;
  return texture.level(level);
}

const char* wrap_name(Wrap wrap) {
  switch (wrap) {
    case Wrap::clamp: return "clamp";
    case Wrap::mirror: return "mirror";
    case Wrap::border: return "border";
    case Wrap::repeat: break;
  }
  return "repeat";
}

// "#rrggbb", as the scene writes colors.
std::string hex_color(const Color& c) {
  Image one = Image::filled(1, 1, c);
  char buf[8];
  std::snprintf(buf, sizeof buf, "#%02x%02x%02x", one.rgb[0], one.rgb[1], one.rgb[2]);
  return buf;
}

// The placement of the scene's texture `name` at `time` (identity when there is none).
UvPlacement placement_of(const Scene& scene, const std::string* name, double time) {
  if (!name) return {};
  const auto it = scene.textures.find(*name);
  return it == scene.textures.end() ? UvPlacement{} : UvPlacement(it->second.at(time));
}

// PLY with u<i> v<i> w<i> vertex properties for every primitive layer (color-blend). Seams are
// not split (each layer has its own); readers unwrap per triangle as our renderer does, so the
// layers keep their support's (u,v), whose u has period 1, and each layer's comment line gives
// its texture's placement (UvPlacement) and wrap, to apply after unwrapping.
void write_layered_ply(const Scene& scene, const TexturedMesh& t, const fs::path& path,
                       const Eigen::Quaterniond* turn) {
  const Eigen::Matrix3d r = turn ? turn->toRotationMatrix() : Eigen::Matrix3d::Identity();
  const TriangleMesh& m = t.mesh;
  const auto& layers = t.texturing.layers;
  write_atomically(path, [&](std::ostream& out) {
    out << "ply\nformat binary_little_endian 1.0\ncomment blobtex color-blend: per primitive i, u<i> v<i> "
           "are its support's (u,v) and w<i> its weight alpha_i; its texture maps (u,v) as "
           "Rot(rotation)(uv * scale) + offset, then wraps (clamp and border: at the copy of (u,v) nearest the "
           "texture's centre, the (u,v) it maps to (1/2, 1/2)); border: the color beyond the image and under its alpha\n";
    for (const auto& l : layers) {
      out << "comment layer " << l.primitive << " texture " << l.texture;
      if (const auto it = scene.textures.find(l.texture); it != scene.textures.end()) {
        const TextureSpec spec = it->second.at(t.time);
        out << " scale " << spec.scale.x() << " " << spec.scale.y() << " rotation " << spec.rotation_degrees
            << " offset " << spec.offset.x() << " " << spec.offset.y() << " wrap " << wrap_name(spec.wrap.u);
        if (spec.wrap.v != spec.wrap.u) out << " " << wrap_name(spec.wrap.v);
        if (const std::optional<Color> matte = spec.matte()) out << " border " << hex_color(*matte);
      }
      out << "\n";
    }
    out << "element vertex " << m.positions.size() << "\nproperty float x\nproperty float y\nproperty float z\n"
        << "property float nx\nproperty float ny\nproperty float nz\n";
    for (std::size_t l = 0; l < layers.size(); ++l)
      out << "property float u" << l << "\nproperty float v" << l << "\nproperty float w" << l << "\n";
    out << "element face " << m.triangles.size() << "\nproperty list uchar int vertex_indices\nend_header\n";
    using mesh_detail::put_le;
    mesh_detail::PlyRecords records(out);
    const PointLayers held = point_layers(t.texturing, m.positions.size());
    records.write(m.positions.size(), 4 * (6 + 3 * layers.size()), [&](std::size_t v, char* p) {
      const auto put = [&p](float x) {
        put_le(p, x);
        p += 4;
      };
      const Vec3 x = turn ? Vec3(r * m.positions[v]) : m.positions[v];
      for (int k = 0; k < 3; ++k) put(float(x[k]));
      const Vec3 n = m.normals.empty() ? Vec3::Zero() : turn ? Vec3(r * m.normals[v]) : m.normals[v];
      for (int k = 0; k < 3; ++k) put(float(n[k]));
      // A layer that does not hold v: uv (0, 0), weight 0 (all bits zero).
      std::fill(p, p + 12 * layers.size(), char(0));
      for (std::size_t j = held.offsets[v]; j < held.offsets[v + 1]; ++j) {
        const UvLayer& l = layers[std::size_t(held.layer[j])];
        const std::size_t e = held.entry[j];
        char* q = p + 12 * std::size_t(held.layer[j]);
        put_le(q, float(l.uvs[e].x()));
        put_le(q + 4, float(l.uvs[e].y()));
        put_le(q + 8, l.weights.empty() ? 1.0f : l.weights[e]);
      }
    });
    records.write(m.triangles.size(), 13, [&](std::size_t t, char* p) {
      p[0] = 3;
      for (int c = 0; c < 3; ++c) put_le(p + 1 + 4 * c, static_cast<std::uint32_t>(m.triangles[t][c]));
    });
  });
}

// The name of a one-layer mesh's texture: its layer's (a color-blend of one primitive has that
// primitive's, not `texturing`'s), else none.
const std::string* texture_name(const TexturedMesh& t) {
  if (!t.textured || t.texturing.layers.size() != 1 || t.texturing.layers[0].texture.empty()) return nullptr;
  return &t.texturing.layers[0].texture;
}

const Texture* mesh_texture(const TexturedMesh& t, const TextureSet& textures) {
  const std::string* name = texture_name(t);
  if (!name) return nullptr;
  const auto it = textures.find(*name);
  return it == textures.end() ? nullptr : &it->second;
}

// The OBJ with its material and texture image `png` (written here unless `write_image` is false:
// another call writes it). The three land together, or none does; the OBJ is renamed last, so a
// complete OBJ never points at a missing material.
void write_textured_obj(const TriangleMesh& mesh, const Image& image, bool clamp, const fs::path& path,
                        const fs::path& png, bool write_image = true) {
  fs::path mtl = path;
  mtl.replace_extension(".mtl");
  write_together([&] {
    if (write_image) write_png(image, png);
    write_material(mtl, png, clamp);
    write_obj(mesh, path, mtl);
  });
}

// Where a one-uv-set mesh's texture image goes (MeshExportSettings::texture_file, else beside it).
fs::path image_path(const fs::path& mesh, const MeshExportSettings& settings) {
  return settings.texture_file ? *settings.texture_file : texture_image_path(mesh);
}

// What a file of `mesh` and `image` holds (an empty surface's .glb holds no image); `file`: where
// the image was written, when not embedded.
MeshFile written(const TriangleMesh& mesh, const Image* image = nullptr, bool atlas = false,
                 const fs::path* file = nullptr) {
  MeshFile f;
  f.vertices = mesh.positions.size();
  f.triangles = mesh.triangles.size();
  f.uv_sets = mesh.uvs.empty() ? 0 : 1;
  if (image && f.triangles > 0) f.image_width = image->width, f.image_height = image->height, f.atlas = atlas;
  if (image && file) f.image_file = *file;
  return f;
}

// A color-blend mesh's layers baked into an atlas (bake_atlas), for a format with one uv set.
BakedAtlas baked(const Scene& scene, const TexturedMesh& t, const TextureSet& textures, const fs::path& path,
                 const AtlasSettings& settings) {
  try {
    const TextureSet placed = textures_at(textures, t.time);
    return bake_atlas(raster_input(scene, t, placed), settings);
  } catch (const std::invalid_argument& e) {  // more triangles than the largest atlas holds
    throw RunError(path.string() + ": " + e.what() + "; .ply keeps the layers without baking");
  }
}

bool layered(const TexturedMesh& t) { return t.textured && t.texturing.layers.size() > 1; }

// The mesh as a file holds it: rotated by `turn` (MeshExportSettings::y_up; none: unchanged),
// its crease vertices split per sheet so that other tools shade the creases sharp (split_creases).
void finish_for_file(TriangleMesh& m, const Eigen::Quaterniond* turn) {
  split_creases(m);
  if (!turn) return;
  const Eigen::Matrix3d r = turn->toRotationMatrix();
  for (Vec3& p : m.positions) p = r * p;
  for (Vec3& n : m.normals) n = r * n;
}

// `mesh` itself, or its copy finished for a file (finish_for_file), kept in `copy`.
const TriangleMesh& for_file(const TriangleMesh& mesh, const Eigen::Quaterniond* turn, std::optional<TriangleMesh>& copy) {
  if (!turn && mesh.sheet_normals.empty()) return mesh;
  copy = mesh;
  finish_for_file(*copy, turn);
  return *copy;
}

// How a file's uvs and image stand for the texture's wrap: st = scale ⊙ uv' + offset over the
// placed uv'. Identity, but for OBJ's mirrored tiles (halved, tiles_along) and a border's ring
// (Texture::bordered).
struct FileUv {
  Vec2 scale = Vec2::Ones(), offset = Vec2::Zero();
};

// A one-layer textured mesh with its seams split and its uvs in the texture's placement (scale,
// rotation, offset; not its wrap, which is the sampler's), then through `file`: after the split,
// so that each triangle's uvs stay continuous.
TriangleMesh placed(const Scene& scene, const TexturedMesh& textured, const FileUv& file, const Eigen::Quaterniond* turn) {
  // Creases first: their per-side copies carry each side's uv (sheet_uvs), which the seams then split by.
  std::optional<TriangleMesh> creased;
  if (!textured.mesh.sheet_normals.empty()) split_creases(creased.emplace(textured.mesh));
  const std::string* name = texture_name(textured);
  const UvPlacement placement = placement_of(scene, name, textured.time);
  const auto spec = name ? scene.textures.find(*name) : scene.textures.end();
  const WrapModes wrap = spec != scene.textures.end() ? spec->second.wrap : WrapModes{};
  // Along a support axis where the texture ends (clamp, border), each (u,v) is read at its copy
  // nearest the texture's centre, as the renderers read it (Texture::nearest_copy): the seam is
  // then split opposite the texture.
  const bool ends_u = textured.periodic && ends_along(placement, wrap, 0);
  const bool ends_v = textured.periodic && textured.periodic_v && ends_along(placement, wrap, 1);
  if (spec != scene.textures.end() && (ends_u || ends_v) && !textured.mesh.uvs.empty()) {
    if (!creased) creased.emplace(textured.mesh);
    const Vec2 centre = placement_centre(placement);
    for (Vec2& uv : creased->uvs) uv = nearest_copy(uv, centre, ends_u, ends_v);
  }
  TriangleMesh split = split_seams(creased ? *creased : textured.mesh, textured.periodic, textured.poles, textured.periodic_v);
  for (Vec2& uv : split.uvs) uv = placement(uv);
  // The file's uvs are floats: a large offset (1e9) would leave them all equal. A repeating
  // sampler (repeat: period 1; mirror: 2) samples the same under a whole number of periods, so
  // along an axis where the texture repeats, uvs whose mean lies beyond ±64 (where a float's step
  // passes 7.6e-6, an eighth of a texel of a 16384-texel image) are moved by whole periods to
  // about their mean's cell. Nearer 0 they stay as placed.
  if (spec != scene.textures.end() && !split.uvs.empty()) {
    Vec2 mean = Vec2::Zero();
    for (const Vec2& uv : split.uvs) mean += uv / double(split.uvs.size());
    Vec2 shift = Vec2::Zero();
    for (int c = 0; c < 2; ++c) {
      const double period = wrap[c] == Wrap::mirror ? 2 : 1;
      if (repeats(wrap[c]) && std::abs(mean[c]) > 64) shift[c] = std::floor(mean[c] / period) * period;
    }
    if (shift.allFinite() && !shift.isZero())
      for (Vec2& uv : split.uvs) uv -= shift;
  }
  for (Vec2& uv : split.uvs) uv = file.scale.cwiseProduct(uv) + file.offset;
  finish_for_file(split, turn);
  return split;
}

MeshFile written(const GlbMesh& g, bool atlas) {
  MeshFile f;
  f.vertices = g.positions.size() / 3;
  f.triangles = g.indices.size() / 3;
  f.uv_sets = g.uvs.empty() ? 0 : 1;
  if (g.texture.image && !g.uvs.empty() && f.triangles > 0)
    f.image_width = g.texture.image->width, f.image_height = g.texture.image->height, f.atlas = atlas;
  return f;
}

// A one-layer textured mesh as the formats that keep the texture image beside them (OBJ, PLY)
// take it: placed (see `placed`), with an image that a sampler set for one wrap on both axes (MTL's
// `-clamp on` or not) reads as the texture's wrap along each axis reads it. Neither format can say
// "mirrored repeat", "border" or a wrap per axis:
// - a border is a ring of the border color (Texture::bordered);
// - repeating along both axes, a mirrored axis is the image beside its mirror image, at half
//   the coordinates (tiles_along);
// - repeating along one axis only, the other clamped: the image is tiled along the repeating
//   axis over the mesh's whole range of it, so that the sampler can clamp.
struct ImageBeside {
  TriangleMesh mesh;
  Image tiles;                  // when tiled
  const Image* image = nullptr;
  bool clamp = false;           // the texture clamps to its edges
};

// The tiling of the mixed case along axis `r`: tiles over the mesh's range of st[r], st[r]
// remapped onto them. A range too wide for an image file even at the coarsest level is cut to
// what fits (st clamped to it: exact only inside).
void tile_over_range(ImageBeside& b, const Texture& texture, const Image& base, int r) {
  double lo = HUGE_VAL, hi = -HUGE_VAL;
  for (const Vec2& uv : b.mesh.uvs) lo = std::min(lo, uv[r]), hi = std::max(hi, uv[r]);
  if (!(lo <= hi)) lo = 0, hi = 1;
  const bool mirror = texture.wrap()[r] == Wrap::mirror;
  long long first = static_cast<long long>(std::floor(lo));
  long long n = std::max(1LL, static_cast<long long>(std::ceil(hi)) - first);
  const long long most = SceneLimits::max_texture_side;
  if (n > most) n = most;
  const Image* source = &base;
  if (&base == &texture.level(0)) source = &tile_source(texture, r == 0 ? n : 1, r == 1 ? n : 1);
  else if (n * (r == 0 ? base.width : base.height) > most)  // a ringed image: as many tiles as fit
    n = std::max(1LL, most / (r == 0 ? base.width : base.height));
  b.tiles = tiles_along(*source, r, int(n), mirror, first);
  b.image = &b.tiles;
  for (Vec2& uv : b.mesh.uvs) uv[r] = (std::clamp(uv[r], double(first), double(first + n)) - double(first)) / double(n);
}

ImageBeside with_image(const Scene& scene, const TexturedMesh& textured, const Texture& texture,
                       const Eigen::Quaterniond* turn) {
  ImageBeside b;
  const WrapModes wrap = texture.wrap();
  const bool bordered = wrap.any(Wrap::border);
  const BorderedImage* ring = bordered ? &texture.bordered() : nullptr;
  const Image& base = ring ? ring->image : texture.level(0);
  const FileUv to_ring = ring ? FileUv{ring->scale, ring->offset} : FileUv{};
  if (wrap.repeats()) {  // repeat or mirror along both: the sampler repeats
    FileUv halved;
    for (int c = 0; c < 2; ++c)
      if (wrap[c] == Wrap::mirror) halved.scale[c] = 0.5;
    b.mesh = placed(scene, textured, halved, turn);
    if (!wrap.any(Wrap::mirror)) {
      b.image = &texture.level(0);
      return b;
    }
    const Image& source = tile_source(texture, wrap.u == Wrap::mirror ? 2 : 1, wrap.v == Wrap::mirror ? 2 : 1);
    b.tiles = source;
    for (int c = 0; c < 2; ++c)
      if (wrap[c] == Wrap::mirror) b.tiles = tiles_along(b.tiles, c, 2, true, 0);
    b.image = &b.tiles;
    return b;
  }
  b.clamp = true;
  b.mesh = placed(scene, textured, to_ring, turn);
  b.image = &base;
  for (int r = 0; r < 2; ++r)
    if (repeats(wrap[r])) tile_over_range(b, texture, base, r);  // the other axis ends
  return b;
}

// A mesh file without an image: the placed uvs when textured (seams are split into a copy only
// when there are uvs to split by), else the surface as it is.
template <class Write>
MeshFile without_image(const Scene& scene, const TexturedMesh& textured, const Eigen::Quaterniond* turn,
                       const Write& write) {
  std::optional<TriangleMesh> copy;
  if (textured.textured) copy = placed(scene, textured, {}, turn);
  const TriangleMesh& mesh = copy ? *copy : for_file(textured.mesh, turn, copy);
  write(mesh);
  return written(mesh);
}

MeshFile write_obj_file(const Scene& scene, const TexturedMesh& textured, const TextureSet& textures,
                        const fs::path& path, const MeshExportSettings& settings, const Eigen::Quaterniond* turn) {
  if (layered(textured)) {  // a frame's own atlas: always beside it
    BakedAtlas atlas = baked(scene, textured, textures, path, settings.atlas);
    finish_for_file(atlas.mesh, turn);
    const fs::path png = texture_image_path(path);
    // No -clamp: the atlas's uvs stay inside its charts' gutters, and three.js's MTLLoader takes
    // an option it does not know for part of the file name (it reads only -bm, -s and -o).
    write_textured_obj(atlas.mesh, atlas.image, false, path, png);
    return written(atlas.mesh, &atlas.image, true, &png);
  }
  const Texture* texture = mesh_texture(textured, textures);
  if (!texture)
    return without_image(scene, textured, turn, [&](const TriangleMesh& m) { write_obj(m, path); });
  const ImageBeside b = with_image(scene, textured, *texture, turn);
  const fs::path png = image_path(path, settings);
  write_textured_obj(b.mesh, *b.image, b.clamp, path, png, settings.write_texture);
  return written(b.mesh, b.image, false, &png);
}

// A one-layer PLY (u v s t), with its texture image beside it named by a TextureFile comment.
MeshFile write_ply_file(const Scene& scene, const TexturedMesh& textured, const TextureSet& textures,
                        const fs::path& path, const MeshExportSettings& settings, const Eigen::Quaterniond* turn) {
  const Texture* texture = mesh_texture(textured, textures);
  if (!texture)
    return without_image(scene, textured, turn, [&](const TriangleMesh& m) { write_ply(m, path); });
  const ImageBeside b = with_image(scene, textured, *texture, turn);
  const fs::path png = image_path(path, settings);
  write_together([&] {  // both or neither; the image first, so a complete PLY never names a missing one
    if (settings.write_texture) write_png(*b.image, png);
    write_ply(b.mesh, path, png, b.clamp);
  });
  return written(b.mesh, b.image, false, &png);
}

void check_extension(const fs::path& path, const std::string& ext) {
  if (ext != ".obj" && ext != ".ply" && ext != ".glb")
    throw InputError(path.string() + ": unknown mesh format '" + ext + "' (use .obj, .ply or .glb)");
}

}  // namespace

GlbMesh glb_mesh(const Scene& scene, const TexturedMesh& textured, const TextureSet& textures,
                 const AtlasSettings& atlas, const fs::path& path, bool* is_atlas, const Eigen::Quaterniond* turn) {
  if (is_atlas) *is_atlas = layered(textured);
  if (layered(textured)) {
    BakedAtlas a = baked(scene, textured, textures, path, atlas);
    finish_for_file(a.mesh, turn);
    GlbMesh g = encode_glb_mesh(a.mesh, {});
    g.texture = {std::make_shared<const Image>(std::move(a.image)), Wrap::clamp, true};
    return g;
  }
  if (!textured.textured) {
    std::optional<TriangleMesh> copy;
    return encode_glb_mesh(for_file(textured.mesh, turn, copy), {});
  }
  const Texture* texture = mesh_texture(textured, textures);
  if (texture && texture->wrap().any(Wrap::border)) {  // glTF has no border wrap: the image in a ring of it, clamped
    const BorderedImage& b = texture->bordered();
    const auto sampled = [](Wrap w) { return w == Wrap::border ? Wrap::clamp : w; };
    const WrapModes wrap(sampled(texture->wrap().u), sampled(texture->wrap().v));
    return encode_glb_mesh(placed(scene, textured, {b.scale, b.offset}, turn), {borrowed(b.image), wrap, true});
  }
  const GlbTexture t = texture ? GlbTexture{borrowed(texture->level(0)), texture->wrap(), true} : GlbTexture{};
  return encode_glb_mesh(placed(scene, textured, {}, turn), t);
}

fs::path texture_image_path(const fs::path& mesh) {
  return mesh.parent_path() / (mesh.stem().string() + "_texture.png");
}

Vec3 scene_up(const Scene& scene) { return scene.camera ? scene.camera->up : Camera{}.up; }

void check_mesh_format(const fs::path& path) { check_extension(path, lower_extension(path)); }

void check_image_format(const fs::path& path) {
  if (lower_extension(path) != ".png")
    throw InputError(path.string() + ": renders are written as PNG images: name the output .png");
}

MeshFile export_textured_mesh(const Scene& scene, const TexturedMesh& textured, const fs::path& path,
                              const MeshExportSettings& settings) {
  const std::string ext = lower_extension(path);
  check_extension(path, ext);
  // A layered PLY carries no image; the other textured files carry one (or an atlas).
  const bool images = textured.textured && !(ext == ".ply" && layered(textured));
  return export_textured_mesh(scene, textured, images ? load_textures(scene) : TextureSet{}, path, settings);
}

MeshFile export_textured_mesh(const Scene& scene, const TexturedMesh& textured, const TextureSet& textures,
                              const fs::path& path, const MeshExportSettings& settings) {
  const std::string ext = lower_extension(path);
  check_extension(path, ext);
  const std::optional<Eigen::Quaterniond> turn_value =
      settings.y_up ? std::optional(turn_up_to_y(scene)) : std::nullopt;
  const Eigen::Quaterniond* turn = turn_value ? &*turn_value : nullptr;
  if (ext == ".glb") {
    bool is_atlas = false;
    const GlbMesh g = glb_mesh(scene, textured, textures, settings.atlas, path, &is_atlas, turn);
    write_glb(g, turn ? Vec3::UnitY() : scene_up(scene), path, settings.quantize);  // turned data need no turning node
    return written(g, is_atlas);
  }
  if (ext == ".obj") return write_obj_file(scene, textured, textures, path, settings, turn);
  if (layered(textured)) {
    write_layered_ply(scene, textured, path, turn);
    MeshFile f = written(textured.mesh);
    f.uv_sets = int(textured.texturing.layers.size());
    return f;
  }
  return write_ply_file(scene, textured, textures, path, settings, turn);
}

void check_trajectory_format(const fs::path& path) {
  const std::string ext = lower_extension(path);
  if (ext != ".obj" && ext != ".ply")
    throw InputError(path.string() + ": unknown trajectory format '" + ext + "' (use .obj or .ply)");
}

void export_trajectories(const std::vector<Trajectory>& trajectories, const fs::path& path,
                         const Eigen::Quaterniond* turn) {
  check_trajectory_format(path);
  const std::string ext = lower_extension(path);
  std::vector<std::vector<Vec3>> paths;
  const Eigen::Matrix3d r = turn ? turn->toRotationMatrix() : Eigen::Matrix3d::Identity();
  for (const auto& t : trajectories) {
    paths.push_back(t.path);
    if (turn)
      for (Vec3& x : paths.back()) x = r * x;
  }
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

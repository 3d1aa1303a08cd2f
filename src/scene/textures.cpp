// The `textures` map: patterns, (u,v) transforms, wrap modes, and the checks of image files.
#include "scene/readers.hpp"

#include <stb_image.h>

#include <cctype>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <system_error>
#include <vector>

namespace blobtex::scene_detail {

namespace {

constexpr int kMaxCells = 4096;

// Exported meshes carry (u,v) placed by scale and offset, as floats: both are bounded like
// coordinates (SceneLimits::max_extent) so that the placed (u,v) stay finite.
void within_extent(const Value& value, const Vec2& v) {
  if (!(v.cwiseAbs().maxCoeff() <= SceneLimits::max_extent))
    value.fail("must be at most 1e+12 in magnitude, got " + describe(value.raw()));
}

// `cells`: one integer for both directions, or [u, v].
std::pair<int, int> read_cells(const Value& value) {
  if (value.is_array()) {
    if (value.raw().size() != 2) value.fail("must be an integer or an array of 2 integers, got " + describe(value.raw()));
    return {static_cast<int>(value.element(0).integer(1, kMaxCells)),
            static_cast<int>(value.element(1).integer(1, kMaxCells))};
  }
  const int n = static_cast<int>(value.integer(1, kMaxCells));
  return {n, n};
}

// `colors`: [first, second].
std::pair<Color, Color> read_colors(const Value& value) {
  if (!value.is_array() || value.raw().size() != 2) value.fail("must be an array of 2 colors, got " + describe(value.raw()));
  return {value.element(0).color(), value.element(1).color()};
}

CheckerPattern read_checker(const Value& value) {
  const Object o = value.object({"cells", "colors"});
  CheckerPattern p;
  if (auto v = o.find("cells")) std::tie(p.cells_u, p.cells_v) = read_cells(*v);
  if (auto v = o.find("colors")) std::tie(p.a, p.b) = read_colors(*v);
  return p;
}

UvGridPattern read_uvgrid(const Value& value) {
  const Object o = value.object({"cells"});
  UvGridPattern p;
  if (auto v = o.find("cells")) std::tie(p.cells_u, p.cells_v) = read_cells(*v);
  return p;
}

// A number from 0 to `max`, both included.
double read_fraction(const Value& value, double max) {
  const double d = value.number();
  if (!(d >= 0 && d <= max)) value.fail("must be a number from 0 to " + format_number(max) + ", got " + describe(value.raw()));
  return d;
}

SkinPattern read_skin(const Value& value) {
  const Object o = value.object({"cells", "colors", "gap", "jitter", "variation", "seed"});
  SkinPattern p;
  if (auto v = o.find("cells")) std::tie(p.cells_u, p.cells_v) = read_cells(*v);
  if (auto v = o.find("colors")) std::tie(p.ground, p.patch) = read_colors(*v);
  if (auto v = o.find("gap")) p.gap = read_fraction(*v, 0.5);
  if (auto v = o.find("jitter")) p.jitter = read_fraction(*v, 1);
  if (auto v = o.find("variation")) p.variation = read_fraction(*v, 1);
  if (auto v = o.find("seed")) p.seed = static_cast<std::uint32_t>(v->integer(0, 0xffffffffLL));
  return p;
}

// Bytes a sample of a binary PNM whose header starts `head` (`got` bytes): 2 when its maxval (the
// third number after the magic; '#' starts a comment) is above 255, else 1.
std::uintmax_t pnm_sample_bytes(const unsigned char* head, std::size_t got) {
  std::vector<long> numbers;
  for (std::size_t i = 2; i < got && numbers.size() < 3;) {
    if (head[i] == '#') {
      while (i < got && head[i] != '\n') ++i;
    } else if (std::isdigit(head[i])) {
      long n = 0;
      for (; i < got && std::isdigit(head[i]) && n < 1000000; ++i) n = 10 * n + (head[i] - '0');
      numbers.push_back(n);
    } else {
      ++i;
    }
  }
  return numbers.size() == 3 && numbers[2] > 255 ? 2 : 1;
}

// The least a file must hold for the w × h pixels its header claims, for the formats that stb
// fills with zeros when the file is short: binary PNM (2 bytes a sample when its maxval is above
// 255), BMP without compression, TGA (uncompressed, or RLE: at least a packet header and one
// pixel per 128 pixels) and PSD (raw, or RLE: at least its row-length table); 0 for others.
// A 19-byte PNM header claiming 16384² pixels took 22 s and 2 GB to be accepted; so did a
// 28-byte TGA and a 26-byte PSD.
std::uintmax_t uncompressed_bytes(const std::filesystem::path& path, int w, int h) {
  unsigned char head[64] = {};
  std::ifstream in(path, std::ios::binary);
  in.read(reinterpret_cast<char*>(head), sizeof head);
  const std::size_t got = static_cast<std::size_t>(in.gcount());
  const std::uintmax_t uw = std::uintmax_t(w < 0 ? -std::intmax_t(w) : w), uh = std::uintmax_t(h < 0 ? -std::intmax_t(h) : h);
  const std::uintmax_t pixels = uw * uh;
  if (head[0] == 'P' && (head[1] == '5' || head[1] == '6'))
    return pixels * (head[1] == '6' ? 3 : 1) * pnm_sample_bytes(head, got);
  if (got >= 34 && head[0] == 'B' && head[1] == 'M') {
    const unsigned bits = head[28] | head[29] << 8;
    const unsigned compression = head[30] | head[31] << 8 | head[32] << 16 | unsigned(head[33]) << 24;
    if (compression != 0 && compression != 3) return 0;  // RLE: no fixed size
    return (uw * bits + 31) / 32 * 4 * uh;  // a top-down BMP has a negative height
  }
  if (got >= 26 && std::memcmp(head, "8BPS", 4) == 0) {  // PSD: channels, depth; raw ≥ all samples
    const std::uintmax_t channels = std::uintmax_t(head[12]) << 8 | head[13];
    return 2 * uh * channels;  // RLE's row-length table (raw needs more; the table is the least of both)
  }
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (got >= 18 && ext == ".tga") {  // TGA has no magic number; stb guesses it from the header
    const unsigned type = head[2], bpp = head[16];
    const std::uintmax_t per = (bpp + 7) / 8;
    if (type == 1 || type == 2 || type == 3) return 18 + head[0] + pixels * per;
    if (type == 9 || type == 10 || type == 11) return 18 + head[0] + (pixels + 127) / 128 * (1 + per);
  }
  return 0;
}

// A binary PNM (P5, P6) with 2 bytes a sample.
bool sixteen_bit_pnm(const std::filesystem::path& path) {
  unsigned char head[64] = {};
  std::ifstream in(path, std::ios::binary);
  in.read(reinterpret_cast<char*>(head), sizeof head);
  return head[0] == 'P' && (head[1] == '5' || head[1] == '6') &&
         pnm_sample_bytes(head, static_cast<std::size_t>(in.gcount())) == 2;
}

// Resolves the path against the scene's folder and makes sure stb can decode it, so that a bad
// file is reported here, with its pointer, rather than in the middle of a render. The pixels are
// kept for the texture (ImagePattern::decoded), their alpha composited over `matte` if given.
// `alpha` says whether the file has an alpha channel.
ImagePattern read_image_file(const Value& value, const std::optional<Color>& matte, bool& alpha) {
  const std::string& name = value.string();
  if (name.empty()) value.fail("must name an image file, got \"\"");
  std::filesystem::path path(name);
  if (path.is_relative()) path = value.source().folder / path;
  path = path.lexically_normal();
  const std::string shown = path.string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) value.fail("image file not found: " + shown);
  if (!std::filesystem::is_regular_file(path, ec)) value.fail("not a regular file: " + shown);
  int w = 0, h = 0, channels = 0;
  if (!stbi_info(shown.c_str(), &w, &h, &channels))
    value.fail("cannot decode image file " + shown + ": " + image_failure_reason("unknown format"));
  if (w < 0) w = -w;  // stbi_info reports a top-down BMP's height as negative
  if (h < 0) h = -h;
  if (w > SceneLimits::max_texture_side || h > SceneLimits::max_texture_side)
    value.fail("image " + shown + " is " + std::to_string(w) + "×" + std::to_string(h) + " pixels; at most " +
               std::to_string(SceneLimits::max_texture_side) + " per side are allowed");
  if (const std::uintmax_t least = uncompressed_bytes(path, w, h); least > 0) {
    const std::uintmax_t size = std::filesystem::file_size(path, ec);
    if (!ec && size < least)
      value.fail("image file " + shown + " is truncated: its header claims " + std::to_string(w) + "×" +
                 std::to_string(h) + " pixels, at least " + std::to_string(least) + " bytes, and the file has " +
                 std::to_string(size));
  }
  if (sixteen_bit_pnm(path))
    value.fail("image file " + shown + " is a 16-bit PNM (maxval above 255), whose samples this build's image "
               "decoder (stb 2.27) reads byte-swapped: save it as PNG, which is read right at 16 bits");
  // The header is fine; a truncated or corrupt body only shows when decoding.
  std::unique_ptr<unsigned char, void (*)(void*)> pixels(stbi_load(shown.c_str(), &w, &h, &channels, 0), stbi_image_free);
  if (!pixels || channels < 1 || channels > 4)
    value.fail("cannot decode image file " + shown + ": " + image_failure_reason("corrupt data"));
  alpha = channels == 2 || channels == 4;
  return {path, std::make_shared<DecodedImage>(image_from_pixels(pixels.get(), w, h, channels, matte)), alpha};
}

// `wrap`: one mode for both axes, or [along u, along v].
WrapModes read_wrap(const Value& v) {
  const auto mode = [](const Value& m) {
    return m.choice<Wrap>({{"repeat", Wrap::repeat}, {"clamp", Wrap::clamp}, {"mirror", Wrap::mirror}, {"border", Wrap::border}});
  };
  if (v.is_array()) {
    if (v.raw().size() != 2) v.fail("must be a wrap mode or an array of 2 (along u, along v), got " + describe(v.raw()));
    return {mode(v.element(0)), mode(v.element(1))};
  }
  return mode(v);
}

// `scale`: a number or [su, sv], with non-zero components, bounded like coordinates.
Vec2 read_scale(const Value& v) {
  Vec2 scale;
  if (v.is_number()) scale = Vec2::Constant(v.nonzero());
  else if (v.is_array() && v.raw().size() == 2) scale = {v.element(0).nonzero(), v.element(1).nonzero()};
  else v.fail("must be a number or an array of 2 numbers, got " + describe(v.raw()));
  within_extent(v, scale);
  return scale;
}

// The placement keys of `spec` (times strictly increasing); a key's missing scale, offset or
// rotation is the texture's own.
std::vector<TexturePlacementKey> read_placement_keys(const Value& value, const TextureSpec& spec) {
  std::vector<TexturePlacementKey> keys;
  for (const Value& item : value.elements(1)) {
    const Object k = item.object({"time", "scale", "offset", "rotation"});
    const auto time = k.find("time");
    if (!time) k.fail("a texture key needs a \"time\"");
    TexturePlacementKey key{time->number(), spec.scale, spec.offset, spec.rotation_degrees};
    if (!keys.empty() && !(key.time > keys.back().time))
      time->fail("key times must be strictly increasing, got " + format_number(key.time) + " after " +
                 format_number(keys.back().time));
    if (auto v = k.find("scale")) key.scale = read_scale(*v);
    // Interpolated linearly, a component that changes sign passes through 0 between the keys:
    // (u,v) placed on a single texel, and the sliding measure's unscaling divides by it.
    if (!keys.empty())
      for (int c = 0; c < 2; ++c)
        if (keys.back().scale[c] * key.scale[c] < 0)
          (k.find("scale") ? *k.find("scale") : item)
              .fail("a scale component changes sign from the previous key (" + format_number(keys.back().scale[c]) +
                    " to " + format_number(key.scale[c]) + "), so it would pass through 0 in between");
    if (auto v = k.find("offset")) within_extent(*v, key.offset = v->vec2());
    if (auto v = k.find("rotation")) key.rotation_degrees = v->number();
    keys.push_back(key);
  }
  return keys;
}

TextureSpec read_texture(const Value& value) {
  const Object o =
      value.object({"checker", "image", "uvgrid", "skin", "wrap", "border", "scale", "offset", "rotation", "keys"});
  const auto patterns = o.present({"checker", "image", "uvgrid", "skin"});
  if (patterns.empty()) o.fail("a texture needs one of \"checker\", \"image\", \"uvgrid\", \"skin\"");
  if (patterns.size() > 1)
    o.find(patterns[1])->fail("a texture has one pattern; \"" + std::string(patterns[1]) +
                              "\" cannot be combined with \"" + std::string(patterns[0]) + "\"");
  TextureSpec spec;
  // The wrap and border first: an image's alpha is composited over the border as it is decoded.
  if (auto v = o.find("wrap")) spec.wrap = read_wrap(*v);
  if (auto v = o.find("border")) spec.border = v->color();
  const Value pattern = *o.find(patterns[0]);
  bool alpha = false;
  if (patterns[0] == "checker") spec.pattern = read_checker(pattern);
  else if (patterns[0] == "uvgrid") spec.pattern = read_uvgrid(pattern);
  else if (patterns[0] == "skin") spec.pattern = read_skin(pattern);
  else spec.pattern = read_image_file(pattern, spec.matte(), alpha);
  // A border that shows nowhere is a mistake (a wrap left at its default, a flattened image).
  if (auto v = o.find("border"); v && !spec.wrap.any(Wrap::border) && !alpha)
    v->fail(std::string("the border color shows around the texture under \"wrap\": \"border\", and under an image's "
                        "transparent texels; this texture has ") +
            (patterns[0] == "image" ? "an image without alpha" : "no image") + " and wraps by " +
            describe(o.find("wrap") ? o.find("wrap")->raw() : nlohmann::json("repeat")) +
            ": add \"wrap\": \"border\", or remove \"border\"");
  if (auto v = o.find("scale")) spec.scale = read_scale(*v);
  if (auto v = o.find("offset")) within_extent(*v, spec.offset = v->vec2());
  if (auto v = o.find("rotation")) spec.rotation_degrees = v->number();
  if (auto v = o.find("keys")) spec.keys = read_placement_keys(*v, spec);
  return spec;
}

}  // namespace

std::map<std::string, TextureSpec> read_textures(const Value& value) {
  if (!value.is_object()) value.fail("must be an object of named textures, got " + describe(value.raw()));
  std::map<std::string, TextureSpec> out;
  for (const auto& [name, item] : value.raw().items()) {
    const Value v(value.source(), item, value.pointer() + "/" + pointer_token(name));
    if (name.empty()) v.fail("a texture name must not be empty");
    out.emplace(name, read_texture(v));
  }
  return out;
}

std::string read_texture_name(const Value& value, const std::map<std::string, TextureSpec>& textures) {
  const std::string& name = value.string();
  if (textures.count(name)) return name;
  std::vector<std::string_view> names;
  for (const auto& [n, spec] : textures) names.push_back(n);
  std::string message = "undefined texture " + describe(value.raw());
  const std::string near = did_you_mean(name, names);
  if (names.empty()) message += " (the scene defines no \"textures\")";
  else if (!near.empty()) message += near;
  else if (names.size() <= 8) message += " (defined: " + quoted_list(names) + ")";
  value.fail(message);
}

}  // namespace blobtex::scene_detail

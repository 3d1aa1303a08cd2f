// Textures: image files and procedural patterns, (u,v) transforms, wrap modes, mipmapped lookup.
#pragma once

#include "blobtex/common.hpp"

#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace blobtex {

// What a texture shows beyond its unit square: itself again (repeat), its edge texels (clamp),
// itself mirrored (mirror), or the texture's border color (border: a label or decal on a plain
// surface).
enum class Wrap { repeat, clamp, mirror, border };

// Whether a wrap repeats the texture (repeat, mirror) rather than ends it (clamp, border).
inline bool repeats(Wrap w) { return w == Wrap::repeat || w == Wrap::mirror; }

// A texture's wrap along u and along v (one Wrap converts to both: `"wrap": "border"`).
struct WrapModes {
  Wrap u = Wrap::repeat, v = Wrap::repeat;
  WrapModes() = default;
  WrapModes(Wrap both) : u(both), v(both) {}  // NOLINT(google-explicit-constructor): "wrap": "x" is both
  WrapModes(Wrap u_, Wrap v_) : u(u_), v(v_) {}
  Wrap operator[](int axis) const { return axis == 0 ? u : v; }
  bool operator==(const WrapModes&) const = default;
  bool any(Wrap w) const { return u == w || v == w; }
  bool repeats() const { return blobtex::repeats(u) && blobtex::repeats(v); }  // along both axes
  bool ends() const { return !blobtex::repeats(u) && !blobtex::repeats(v); }   // along neither
};

// A checkerboard of cells_u × cells_v cells over the unit (u,v) square. The cell at (u,v) = (0,0)
// has color a. Rendered at min(64, 4096 / max(cells)) texels per cell (at least 1), square cells.
struct CheckerPattern {
  int cells_u = 8, cells_v = 8;
  Color a{0.94f, 0.94f, 0.94f}, b{0.75f, 0.19f, 0.16f};
};
class DecodedImage;

// An image file (PNG/JPEG …), path as resolved against the scene file's folder.
struct ImagePattern {
  std::filesystem::path path;
  // The pixels the scene loader decoded to check the file (none: read the file). The first
  // texture built from this pattern, or a copy of it, takes them; later ones read the file again.
  // (stb decodes an 8192² PNG in ~3 s: the check and the texture decoded it twice.)
  std::shared_ptr<DecodedImage> decoded = nullptr;
  bool alpha = false;  // the file has an alpha channel (as the loader found it)
};
// A test pattern: numbered cells with a gradient, so orientation and stretch are visible.
// Cell 0 is at (u,v) = (0,0), numbers grow along u, then v (k = j·cells_u + i). The hue grows
// smoothly with u (and slightly with v), brightness with v; thin dark lines frame each cell.
// Same texel density as the checker.
struct UvGridPattern {
  int cells_u = 8, cells_v = 8;
};

// An animal skin, for the paper's closing "skin textures applied to articulated animals": a
// cellular pattern of cells_u × cells_v patches, each the Voronoi cell of one point placed in its
// grid cell, with a band of `ground` color between neighbouring patches. It tiles in u and v, so
// it shows no join across the seams of the sphere, cylinder or torus maps. Patches are square
// in texels (the checker's density), so round on a map that keeps the cells' aspect.
struct SkinPattern {
  int cells_u = 16, cells_v = 8;
  Color ground{0xf2 / 255.0f, 0xe0 / 255.0f, 0xb8 / 255.0f}, patch{0x8c / 255.0f, 0x4f / 255.0f, 0x21 / 255.0f};  // "#f2e0b8", "#8c4f21"
  double gap = 0.12;        // the band between two patches, in cells, 0 … 0.5
  double jitter = 1;        // how far a patch's point strays from its cell's centre: 0 (square tiles) … 1
  double variation = 0.3;   // a patch's brightness is patch × (1 + variation·(r − 0.5)), r ∈ [0,1) its own
  std::uint32_t seed = 0;   // another seed, another arrangement of the points
};

using TexturePattern = std::variant<CheckerPattern, ImagePattern, UvGridPattern, SkinPattern>;

// The texture's placement at one time: a key of TextureSpec::keys.
struct TexturePlacementKey {
  double time = 0;
  Vec2 scale = Vec2::Ones();
  Vec2 offset = Vec2::Zero();
  double rotation_degrees = 0;
};

// A texture as written in the scene.
struct TextureSpec {
  TexturePattern pattern;
  WrapModes wrap{};  // along u and v
  Vec2 scale = Vec2::Ones();
  Vec2 offset = Vec2::Zero();
  double rotation_degrees = 0;  // uv' = Rot(rotation)·(uv ⊙ scale) + offset, then wrap
  // The placement over time instead (empty: fixed), times strictly increasing: scale, offset and
  // rotation interpolate linearly between keys and hold outside their range. The paper's
  // "variation of these parameters in time" that animates a texture on a moving surface.
  std::vector<TexturePlacementKey> keys{};
  // The color around the image under wrap `border`, and under an image's transparent texels (its
  // alpha is composited over it). None: white for `border`, and an image's alpha is dropped.
  std::optional<Color> border{};

  // This texture with its placement at `time` and no keys (itself when it has none).
  TextureSpec at(double time) const;
  // The color an image's alpha is composited over, if any (see `border`).
  std::optional<Color> matte() const;
  // The color shown beyond the unit square under wrap `border`.
  Color border_color() const { return border.value_or(Color::Ones()); }
};

// The texture's placement of (u,v), before its wrap: uv' = Rot(rotation)·(uv ⊙ scale) + offset.
// Exported meshes carry uv' (so that other tools, which know nothing of the scene's texture
// transform, show what blobtex renders) and leave the wrap to their sampler.
struct UvPlacement {
  UvPlacement() = default;
  explicit UvPlacement(const TextureSpec& spec);
  Vec2 operator()(const Vec2& uv) const {
    const double su = uv.x() * scale.x(), sv = uv.y() * scale.y();
    return {cos * su - sin * sv + offset.x(), sin * su + cos * sv + offset.y()};
  }
  Vec2 scale = Vec2::Ones(), offset = Vec2::Zero();
  double cos = 1, sin = 0;  // of the rotation
};

// The (u,v) that `placement` puts at (½, ½), the centre of the texture: S⁻¹ R⁻¹ ((½, ½) − offset).
Vec2 placement_centre(const UvPlacement& placement);
// The copy uv + (i, j) nearest `centre` along the periodic axes (period 1), the one in
// [centre − ½, centre + ½]: where a texture that does not repeat is read on a support whose u
// (and v) wraps, so that it shows whole and the support's seam moves opposite its centre.
Vec2 nearest_copy(const Vec2& uv, const Vec2& centre, bool periodic_u, bool periodic_v);
// Whether a step of one period along the support's axis `axis` (0: u, 1: v) moves the texture
// along a texture axis whose wrap ends (clamp, border): there the support's (u,v) is read at its
// copy nearest the texture's centre (nearest_copy), not as it comes.
bool ends_along(const UvPlacement& placement, const WrapModes& wrap, int axis);

// RGB8 image, rows top to bottom (row 0 is v = 1).
struct Image {
  int width = 0, height = 0;
  std::vector<unsigned char> rgb;  // width*height*3
  // Bytes / 255. Inline: a texture lookup reads four of these, and the call was 5% of a render.
  Color at(int x, int y) const {
    const unsigned char* p = &rgb[(static_cast<std::size_t>(y) * width + x) * 3];
    constexpr float k = 1.0f / 255.0f;
    return {p[0] * k, p[1] * k, p[2] * k};
  }
  void set(int x, int y, const Color& c);  // clamped to [0,1], rounded to the nearest byte
  static Image filled(int width, int height, const Color& c);  // a width × height image of one color
};

// An image decoded once and handed on once: take() gives it to its first caller, then nothing.
// Safe from several threads.
class DecodedImage {
 public:
  explicit DecodedImage(Image image) : image_(std::move(image)) {}
  std::optional<Image> take();

 private:
  std::mutex mutex_;
  std::optional<Image> image_;
};

// stb's reason for its last failed decode (else `fallback`), bytes outside printable ASCII as
// \xNN: a corrupt PNG chunk's name may hold any byte, and a message is one line of text.
std::string image_failure_reason(const char* fallback);
// Loads a PNG/JPEG/… through stb; throws InputError naming the file when it cannot. With a
// `matte`, an alpha channel is composited over it; without, alpha is dropped.
Image read_image(const std::filesystem::path& path, const std::optional<Color>& matte = std::nullopt);
// An image from stb's decoded 8-bit RGB pixels (w × h × 3 bytes).
Image image_from_rgb(const unsigned char* rgb, int width, int height);
// An image from stb's decoded 8-bit pixels with `channels` per pixel (1 grey, 2 grey + alpha,
// 3 RGB, 4 RGBA; alpha is composited over `matte`, or dropped without one). Decoding with req_comp = 0 and expanding here avoids
// stb 2.27's 16-bit PNM path, which converts 16-bit samples with its 8-bit routine when
// req_comp differs from the file's channels (a heap overflow: a 16-bit PGM crashed the loader).
Image image_from_pixels(const unsigned char* pixels, int width, int height, int channels,
                        const std::optional<Color>& matte = std::nullopt);
// The PNG file of an image, in memory (what write_png writes); throws RunError on failure.
std::vector<unsigned char> encode_png(const Image& image);
// Writes a PNG to a temporary name beside `path`, then renames it; throws RunError on failure.
void write_png(const Image& image, const std::filesystem::path& path);

// A border-wrapped texture as a file's clamping sampler takes it: the finest level whose ring
// fits within an image file's largest side, inside a ring of the border color along each axis
// that wraps by `border` (a sixteenth of the side wide on each side, at least 2 texels, so that a
// viewer's mip levels keep the border clean for the first few; none along an axis that does not).
// Texture-space st maps to scale ⊙ st + offset in it.
struct BorderedImage {
  Image image;
  Vec2 scale = Vec2::Ones(), offset = Vec2::Zero();
};

// A texture ready for lookup: the pattern as a mip pyramid plus the (u,v) transform and wrap.
class Texture {
 public:
  explicit Texture(const TextureSpec& spec);  // loads images; throws InputError
  // The same texture with the placement of `spec` (its pattern and wrap are this one's; e.g.
  // TextureSpec::at of this one's spec): shares the mip pyramid, so it costs no image work.
  Texture placed(const TextureSpec& spec) const;
  const TextureSpec& spec() const { return spec_; }

  // Applies the (u,v) transform and wrap mode: result in [0,1]² (texture space). repeat gives
  // [0,1) (fractional part), clamp [0,1], mirror a triangle wave (mirror(1.5) = 0.5); border
  // keeps the coordinate, limited to [-1, 2] (beyond a texel outside, all is border). A
  // non-finite coordinate maps to 0.
  Vec2 map_uv(const Vec2& uv) const;
  // Bilinear lookup, trilinear across mip levels. `footprint` is the width of the sample's
  // footprint in input (u,v) units (0: finest level): level = log2(footprint · max(|scale.u|·width,
  // |scale.v|·height)). Texel centres at (i + 0.5)/width; v = 0 is the bottom image row;
  // neighbour texels wrap with the texture's wrap mode (border: texels outside the image are
  // the border color, at every level).
  Color sample(const Vec2& uv, double footprint = 0) const;
  // The same on a support whose u (and, with `periodic_v`, v) has period 1: a texture that does
  // not repeat (clamp, border) is read at the copy of (u,v) nearest its centre (nearest_copy).
  Color sample(const Vec2& uv, double footprint, bool periodic_u, bool periodic_v) const {
    return sample(nearest_copy(uv, periodic_u, periodic_v), footprint);
  }
  // On a support whose u (and v) has period 1, the copy of uv nearest the texture's centre
  // (blobtex::nearest_copy) for a texture that does not repeat (clamp, border); uv otherwise.
  Vec2 nearest_copy(const Vec2& uv, bool periodic_u, bool periodic_v) const;
  // Whether the texture repeats (repeat, mirror) rather than ends (clamp, border).
  bool repeats() const { return spec_.wrap.repeats(); }
  // Bilinear lookup at a (fractional) mip level of texture-space st (already mapped).
  Color sample_level(const Vec2& st, double level) const;
  const UvPlacement& placement() const { return placement_; }
  WrapModes wrap() const { return spec_.wrap; }
  int width() const;   // texels along u at the finest level
  int height() const;  // texels along v
  const Image& level(int i) const { return (*levels_)[i]; }
  int level_count() const { return static_cast<int>(levels_->size()); }
  // The image inside its border ring (for a wrap with `border` along some axis), made on the
  // first call and shared by placed copies; safe from several threads.
  const BorderedImage& bordered() const;

 private:
  Color bilinear(const Image& im, const Vec2& st) const;
  struct Bordered;

  TextureSpec spec_;
  // (*levels_)[k] is ceil(width/2^k) × ceil(height/2^k), down to 1×1; shared by placed copies.
  std::shared_ptr<const std::vector<Image>> levels_;
  UvPlacement placement_;
  double texels_per_uv_ = 1;   // max(|scale.u|·width, |scale.v|·height), for the level choice
  Vec2 centre_ = Vec2::Constant(0.5);  // the (u,v) the placement puts at (½, ½)
  bool ends_[2] = {false, false};      // ends_along each support axis
  std::shared_ptr<Bordered> bordered_;  // shared by placed copies
};

}  // namespace blobtex

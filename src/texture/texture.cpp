// Texture: level-0 image, mip pyramid, (u,v) transform + wrap, bilinear/trilinear lookup.
#include "patterns.hpp"

#include "blobtex/scene.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <mutex>
#include <numbers>

namespace blobtex {

namespace {

// Wraps one texture-space coordinate into [0,1] (repeat: [0,1)).
double wrap_coordinate(double x, Wrap mode) {
  if (!std::isfinite(x)) return 0;
  switch (mode) {
    case Wrap::repeat: {
      const double f = x - std::floor(x);
      return f < 1 ? f : 0;  // x = −1e-20 rounds to exactly 1
    }
    case Wrap::clamp: return std::clamp(x, 0.0, 1.0);
    case Wrap::mirror: {
      const double f = x - 2 * std::floor(0.5 * x);  // in [0, 2]
      return f <= 1 ? f : std::max(0.0, 2 - f);
    }
    case Wrap::border: return std::clamp(x, -1.0, 2.0);  // keeps texel indices well inside int
  }
  return x;
}

// Wraps a texel index into [0, n); −1 for a texel of the border (wrap border).
int wrap_index(int i, int n, Wrap mode) {
  if (i >= 0 && i < n) return i;
  switch (mode) {
    case Wrap::repeat: {
      const int m = i % n;
      return m < 0 ? m + n : m;
    }
    case Wrap::clamp: return i < 0 ? 0 : n - 1;
    case Wrap::mirror: {
      int m = i % (2 * n);
      if (m < 0) m += 2 * n;
      return m < n ? m : 2 * n - 1 - m;
    }
    case Wrap::border: return -1;
  }
  return 0;
}

// f(y) for y in [0, rows), in parallel, 16 rows to a task (a small level stays on one thread).
template <class F>
void for_rows(int rows, const F& f) {
  tbb::parallel_for(tbb::blocked_range<int>(0, rows, 16), [&](const tbb::blocked_range<int>& r) {
    for (int y = r.begin(); y != r.end(); ++y) f(y);
  });
}

// One mip level in float during construction, with the number of level-0 columns / rows each
// texel covers: weighting by them keeps every texel the exact mean of the level-0 texels it
// covers, odd sizes included, so the 1×1 top is the image mean.
struct FloatLevel {
  int width = 0, height = 0;
  // Not zeroed: reduce() writes every value, and its rows, in parallel, are then the buffer's
  // first touch (a zeroing resize had been one serial pass and half the build's page faults).
  std::unique_ptr<float[]> rgb;
  std::vector<double> wx, wy;
};

template <class Get>
FloatLevel reduce(int w, int h, const std::vector<double>& wx, const std::vector<double>& wy, const Get& get) {
  FloatLevel out;
  out.width = (w + 1) / 2;
  out.height = (h + 1) / 2;
  out.wx.assign(out.width, 0);
  out.wy.assign(out.height, 0);
  for (int x = 0; x < w; ++x) out.wx[x / 2] += wx[x];
  for (int y = 0; y < h; ++y) out.wy[y / 2] += wy[y];
  out.rgb.reset(new float[static_cast<size_t>(out.width) * out.height * 3]);
  // Rows in parallel: each texel is its own sum, so the bits do not depend on the threads.
  for_rows(out.height, [&](int y) {
    for (int x = 0; x < out.width; ++x) {
      double sum[3] = {0, 0, 0};
      const int x0 = 2 * x, y0 = 2 * y;
      if (x0 + 1 < w && y0 + 1 < h) {  // all four texels, the general loop's sums in its order
        const double w00 = wx[x0] * wy[y0], w10 = wx[x0 + 1] * wy[y0];
        const double w01 = wx[x0] * wy[y0 + 1], w11 = wx[x0 + 1] * wy[y0 + 1];
        for (int c = 0; c < 3; ++c) {
          sum[c] += w00 * get(x0, y0, c);
          sum[c] += w10 * get(x0 + 1, y0, c);
          sum[c] += w01 * get(x0, y0 + 1, c);
          sum[c] += w11 * get(x0 + 1, y0 + 1, c);
        }
      } else {
        for (int sy = y0; sy < std::min(h, y0 + 2); ++sy)
          for (int sx = x0; sx < std::min(w, x0 + 2); ++sx) {
            const double weight = wx[sx] * wy[sy];
            for (int c = 0; c < 3; ++c) sum[c] += weight * get(sx, sy, c);
          }
      }
      const double norm = 1 / (out.wx[x] * out.wy[y]);
      float* p = &out.rgb[(static_cast<size_t>(y) * out.width + x) * 3];
      for (int c = 0; c < 3; ++c) p[c] = static_cast<float>(sum[c] * norm);
    }
  });
  return out;
}

Image quantize(const FloatLevel& level) {
  Image im = Image::filled(level.width, level.height, Color::Zero());
  for_rows(level.height, [&](int y) {
    for (int x = 0; x < level.width; ++x) {
      const float* p = &level.rgb[(static_cast<size_t>(y) * level.width + x) * 3];
      im.set(x, y, Color(p[0], p[1], p[2]));
    }
  });
  return im;
}

std::vector<Image> build_pyramid(Image base) {
  std::vector<Image> levels;
  levels.push_back(std::move(base));
  const Image& b = levels.front();
  if (b.width <= 1 && b.height <= 1) return levels;
  static const std::array<double, 256> unit = [] {  // byte / 255.0, looked up
    std::array<double, 256> t{};
    for (int v = 0; v < 256; ++v) t[v] = v / 255.0;
    return t;
  }();
  FloatLevel cur = reduce(b.width, b.height, std::vector<double>(b.width, 1.0), std::vector<double>(b.height, 1.0),
                          [&](int x, int y, int c) { return unit[b.rgb[(static_cast<size_t>(y) * b.width + x) * 3 + c]]; });
  for (;;) {
    levels.push_back(quantize(cur));
    if (cur.width <= 1 && cur.height <= 1) break;
    const FloatLevel& src = cur;
    FloatLevel next = reduce(src.width, src.height, src.wx, src.wy, [&](int x, int y, int c) {
      return static_cast<double>(src.rgb[(static_cast<size_t>(y) * src.width + x) * 3 + c]);
    });
    cur = std::move(next);
  }
  return levels;
}

Image load_level0(const TextureSpec& spec) {
  const TexturePattern& pattern = spec.pattern;
  if (const auto* c = std::get_if<CheckerPattern>(&pattern)) return detail::render_checker(*c);
  if (const auto* g = std::get_if<UvGridPattern>(&pattern)) return detail::render_uvgrid(*g);
  if (const auto* k = std::get_if<SkinPattern>(&pattern)) return detail::render_skin(*k);
  const ImagePattern& image = std::get<ImagePattern>(pattern);
  if (image.decoded)
    if (std::optional<Image> decoded = image.decoded->take()) return std::move(*decoded);
  return read_image(image.path, spec.matte());
}

}  // namespace

UvPlacement::UvPlacement(const TextureSpec& spec) : scale(spec.scale), offset(spec.offset) {
  const double a = spec.rotation_degrees * (std::numbers::pi / 180);
  cos = std::cos(a);
  sin = std::sin(a);
}

std::optional<Color> TextureSpec::matte() const {
  if (border || wrap.any(Wrap::border)) return border_color();
  return std::nullopt;
}

TextureSpec TextureSpec::at(double time) const {
  if (keys.empty()) return *this;
  TextureSpec out = *this;
  out.keys.clear();
  const auto set = [&out](const TexturePlacementKey& k) {
    out.scale = k.scale;
    out.offset = k.offset;
    out.rotation_degrees = k.rotation_degrees;
  };
  if (!(time > keys.front().time)) set(keys.front());  // also NaN
  else if (time >= keys.back().time) set(keys.back());
  else {
    const auto b = std::upper_bound(keys.begin(), keys.end(), time,
                                    [](double t, const TexturePlacementKey& k) { return t < k.time; });
    const TexturePlacementKey& k0 = *(b - 1);
    const TexturePlacementKey& k1 = *b;
    const double f = (time - k0.time) / (k1.time - k0.time);
    out.scale = k0.scale + f * (k1.scale - k0.scale);
    out.offset = k0.offset + f * (k1.offset - k0.offset);
    out.rotation_degrees = k0.rotation_degrees + f * (k1.rotation_degrees - k0.rotation_degrees);
  }
  return out;
}

struct Texture::Bordered {
  std::once_flag once;
  BorderedImage image;
};

Vec2 placement_centre(const UvPlacement& p) {
  const Vec2 d = Vec2::Constant(0.5) - p.offset;
  const Vec2 turned(p.cos * d.x() + p.sin * d.y(), -p.sin * d.x() + p.cos * d.y());
  return turned.cwiseQuotient(p.scale);
}

Texture::Texture(const TextureSpec& spec)
    : spec_(spec),
      levels_(std::make_shared<const std::vector<Image>>(build_pyramid(load_level0(spec)))),
      placement_(spec),
      bordered_(std::make_shared<Bordered>()) {
  texels_per_uv_ = std::max(std::abs(spec.scale.x()) * width(), std::abs(spec.scale.y()) * height());
  centre_ = placement_centre(placement_);
  for (int a = 0; a < 2; ++a) ends_[a] = ends_along(placement_, spec_.wrap, a);
}

Texture Texture::placed(const TextureSpec& spec) const {
  Texture t = *this;
  t.spec_.scale = spec.scale;
  t.spec_.offset = spec.offset;
  t.spec_.rotation_degrees = spec.rotation_degrees;
  t.spec_.keys = spec.keys;
  t.placement_ = UvPlacement(spec);
  t.texels_per_uv_ = std::max(std::abs(spec.scale.x()) * width(), std::abs(spec.scale.y()) * height());
  t.centre_ = placement_centre(t.placement_);
  for (int a = 0; a < 2; ++a) t.ends_[a] = ends_along(t.placement_, t.spec_.wrap, a);
  return t;
}

Vec2 nearest_copy(const Vec2& uv, const Vec2& centre, bool periodic_u, bool periodic_v) {
  Vec2 out = uv;
  for (int c = 0; c < 2; ++c) {
    const double off = out[c] - centre[c];
    // Only finite offsets are moved: NaN stays NaN (map_uv sends it to 0), and beyond 2⁵² no copy is nearer.
    if ((c == 0 ? periodic_u : periodic_v) && std::abs(off) > 0.5 && std::abs(off) < 0x1p52) out[c] -= std::round(off);
  }
  return out;
}

bool ends_along(const UvPlacement& p, const WrapModes& wrap, int axis) {
  const Vec2 step = p(axis == 0 ? Vec2(1, 0) : Vec2(0, 1)) - p(Vec2::Zero());
  const double size = step.cwiseAbs().maxCoeff();
  for (int c = 0; c < 2; ++c)
    if (!repeats(wrap[c]) && std::abs(step[c]) > 1e-9 * size) return true;
  return false;
}

Vec2 Texture::nearest_copy(const Vec2& uv, bool periodic_u, bool periodic_v) const {
  return blobtex::nearest_copy(uv, centre_, periodic_u && ends_[0], periodic_v && ends_[1]);
}

const BorderedImage& Texture::bordered() const {
  std::call_once(bordered_->once, [this] {
    const WrapModes w = spec_.wrap;
    const auto ring = [](int side, Wrap along) { return along == Wrap::border ? std::max(2, (side + 15) / 16) : 0; };
    int l = 0;
    while (l + 1 < level_count() && std::max(level(l).width + 2 * ring(level(l).width, w.u),
                                             level(l).height + 2 * ring(level(l).height, w.v)) > SceneLimits::max_texture_side)
      ++l;
    const Image& im = level(l);
    const int rx = ring(im.width, w.u), ry = ring(im.height, w.v);
    BorderedImage& b = bordered_->image;
    b.image = Image::filled(im.width + 2 * rx, im.height + 2 * ry, spec_.border_color());
    for (int y = 0; y < im.height; ++y)
      std::copy_n(&im.rgb[static_cast<std::size_t>(y) * im.width * 3], static_cast<std::size_t>(im.width) * 3,
                  &b.image.rgb[(static_cast<std::size_t>(y + ry) * b.image.width + rx) * 3]);
    b.scale = {double(im.width) / b.image.width, double(im.height) / b.image.height};
    b.offset = {double(rx) / b.image.width, double(ry) / b.image.height};
  });
  return bordered_->image;
}

int Texture::width() const { return levels_->front().width; }
int Texture::height() const { return levels_->front().height; }

Vec2 Texture::map_uv(const Vec2& uv) const {
  const Vec2 placed = placement_(uv);
  return {wrap_coordinate(placed.x(), spec_.wrap.u), wrap_coordinate(placed.y(), spec_.wrap.v)};
}

Color Texture::bilinear(const Image& im, const Vec2& st) const {
  // Continuous texel coordinates: column from the left, row from the top (v = 1 is row 0).
  const double cx = st.x() * im.width - 0.5, cy = (1 - st.y()) * im.height - 0.5;
  const double fx0 = std::floor(cx), fy0 = std::floor(cy);
  const auto fx = static_cast<float>(cx - fx0), fy = static_cast<float>(cy - fy0);
  const int x0 = static_cast<int>(fx0), y0 = static_cast<int>(fy0);
  const WrapModes m = spec_.wrap;
  const int xa = wrap_index(x0, im.width, m.u), xb = wrap_index(x0 + 1, im.width, m.u);
  const int ya = wrap_index(y0, im.height, m.v), yb = wrap_index(y0 + 1, im.height, m.v);
  if (xa < 0 || xb < 0 || ya < 0 || yb < 0) {  // a texel of the border
    const Color border = spec_.border_color();
    const auto at = [&](int x, int y) { return x < 0 || y < 0 ? border : im.at(x, y); };
    const Color top = (1 - fx) * at(xa, ya) + fx * at(xb, ya);
    const Color bottom = (1 - fx) * at(xa, yb) + fx * at(xb, yb);
    return (1 - fy) * top + fy * bottom;
  }
  const Color top = (1 - fx) * im.at(xa, ya) + fx * im.at(xb, ya);
  const Color bottom = (1 - fx) * im.at(xa, yb) + fx * im.at(xb, yb);
  return (1 - fy) * top + fy * bottom;
}

Color Texture::sample_level(const Vec2& st, double level) const {
  const int last = level_count() - 1;
  const std::vector<Image>& levels = *levels_;
  if (!(level > 0)) return bilinear(levels.front(), st);  // also NaN
  if (level >= last) return bilinear(levels.back(), st);
  const int l0 = static_cast<int>(level);
  const auto f = static_cast<float>(level - l0);
  const Color c0 = bilinear(levels[l0], st);
  if (f == 0) return c0;
  return (1 - f) * c0 + f * bilinear(levels[l0 + 1], st);
}

Color Texture::sample(const Vec2& uv, double footprint) const {
  const Vec2 st = map_uv(uv);
  const double texels = footprint * texels_per_uv_;
  // Up to one texel the finest level is used; log2 of +inf is +inf, clamped in sample_level.
  return sample_level(st, texels > 1 ? std::log2(texels) : 0.0);
}

}  // namespace blobtex

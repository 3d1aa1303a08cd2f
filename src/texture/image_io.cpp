// RGB8 images and their PNG/JPEG input and PNG output (through the system's stb; the encoder
// itself is in png_encode.cpp).
#include "blobtex/output.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/texture.hpp"

#include <stb_image.h>

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

namespace blobtex {
namespace fs = std::filesystem;

namespace {
unsigned char to_byte(float v) {
  // NaN → 0; the +0.5 rounds to the nearest byte.
  if (!(v > 0)) return 0;
  if (v >= 1) return 255;
  return static_cast<unsigned char>(v * 255.0f + 0.5f);
}

std::string stb_reason() { return image_failure_reason("unknown error"); }
}  // namespace

std::string image_failure_reason(const char* fallback) {
  const char* r = stbi_failure_reason();
  std::string out;
  for (const char* c = r ? r : fallback; *c; ++c) {
    const auto b = static_cast<unsigned char>(*c);
    if (b >= 0x20 && b < 0x7f) {
      out += *c;
    } else {
      static const char hex[] = "0123456789abcdef";
      out += "\\x";
      out += hex[b >> 4];
      out += hex[b & 15];
    }
  }
  return out;
}

void Image::set(int x, int y, const Color& c) {
  assert(x >= 0 && x < width && y >= 0 && y < height);
  unsigned char* p = &rgb[(static_cast<size_t>(y) * width + x) * 3];
  p[0] = to_byte(c.x());
  p[1] = to_byte(c.y());
  p[2] = to_byte(c.z());
}

Image Image::filled(int width, int height, const Color& c) {
  Image im;
  im.width = std::max(0, width);
  im.height = std::max(0, height);
  const unsigned char b[3] = {to_byte(c.x()), to_byte(c.y()), to_byte(c.z())};
  im.rgb.resize(static_cast<size_t>(im.width) * im.height * 3);
  if (im.rgb.empty()) return im;
  // One texel, then the filled part doubled into the rest (a byte loop with i % 3 was ~30% of
  // building a texture).
  std::memcpy(im.rgb.data(), b, 3);
  for (size_t done = 3; done < im.rgb.size(); done *= 2)
    std::memcpy(im.rgb.data() + done, im.rgb.data(), std::min(done, im.rgb.size() - done));
  return im;
}

Image read_image(const fs::path& path, const std::optional<Color>& matte) {
  const std::string name = path.string();
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    throw InputError(name + ": cannot read image: " + (fs::exists(path, ec) ? "not a regular file" : "no such file"));
  }
  // Check the size before decoding, so a huge (or hostile) header cannot exhaust memory.
  int w = 0, h = 0, n = 0;
  if (!stbi_info(name.c_str(), &w, &h, &n)) throw InputError(name + ": cannot read image: " + stb_reason());
  constexpr int limit = SceneLimits::max_texture_side;
  if (w > limit || h > limit) {
    throw InputError(name + ": image is " + std::to_string(w) + "x" + std::to_string(h) +
                     ", larger than the limit of " + std::to_string(limit) + " texels a side");
  }
  std::unique_ptr<unsigned char, void (*)(void*)> data(stbi_load(name.c_str(), &w, &h, &n, 0), stbi_image_free);
  if (!data) throw InputError(name + ": cannot read image: " + stb_reason());
  if (w <= 0 || h <= 0 || n < 1 || n > 4) throw InputError(name + ": cannot read image: empty image");
  return image_from_pixels(data.get(), w, h, n, matte);
}

Image image_from_pixels(const unsigned char* pixels, int width, int height, int channels,
                        const std::optional<Color>& matte) {
  if (channels == 3) return image_from_rgb(pixels, width, height);
  Image im;
  im.width = width;
  im.height = height;
  const std::size_t count = static_cast<std::size_t>(width) * height;
  im.rgb.resize(count * 3);
  for (std::size_t i = 0; i < count; ++i) {
    const unsigned char* p = pixels + i * std::size_t(channels);
    const bool grey = channels < 3;
    for (int c = 0; c < 3; ++c) im.rgb[i * 3 + std::size_t(c)] = grey ? p[0] : p[c];
  }
  if (matte && (channels == 2 || channels == 4)) {
    // Over the matte, in the stored (sRGB-encoded) values, as the renders blend: c·a + m·(1 − a).
    const float back[3] = {matte->x() * 255.0f, matte->y() * 255.0f, matte->z() * 255.0f};
    for (std::size_t i = 0; i < count; ++i) {
      const float a = pixels[i * std::size_t(channels) + std::size_t(channels - 1)] / 255.0f;
      for (int c = 0; c < 3; ++c) {
        unsigned char& v = im.rgb[i * 3 + std::size_t(c)];
        v = to_byte((v * a + back[c] * (1 - a)) / 255.0f);
      }
    }
  }
  return im;
}

Image image_from_rgb(const unsigned char* rgb, int width, int height) {
  Image im;
  im.width = width;
  im.height = height;
  im.rgb.assign(rgb, rgb + static_cast<size_t>(width) * height * 3);
  return im;
}

std::optional<Image> DecodedImage::take() {
  const std::lock_guard<std::mutex> lock(mutex_);
  std::optional<Image> out = std::move(image_);
  image_.reset();
  return out;
}

void write_png(const Image& image, const fs::path& path) {
  const std::string name = path.string();
  if (image.width <= 0 || image.height <= 0) throw RunError(name + ": cannot write an empty image");
  if (image.rgb.size() != static_cast<size_t>(image.width) * image.height * 3) {
    throw RunError(name + ": image buffer does not match its size");
  }
  const std::vector<unsigned char> png = encode_png(image);
  write_atomically(path, [&](std::ostream& out) {
    out.write(reinterpret_cast<const char*>(png.data()), static_cast<std::streamsize>(png.size()));
  });
}

}  // namespace blobtex

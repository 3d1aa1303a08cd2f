// encode_png: stb's PNG writer with zlib's deflate in place of stb's own, through the hook stb
// documents for it (STBIW_ZLIB_COMPRESS). stb's deflate was 12% of an animation's time and its
// output 13% larger than zlib's at level 3 (measured below). The writer is compiled here from
// Debian's stb header, static, so it does not meet the system libstb's copy of the same names.
#include "blobtex/texture.hpp"

#include <zlib.h>

#include <cstdlib>
#include <string>
#include <vector>

namespace {

// zlib level 3 with every row Sub-filtered: on the 25 scene renders and 17 figure PNGs (one
// core) 127 ms and 2.12 MB in all, against 344 ms and 2.44 MB for stb's deflate at its level 5
// and 441 ms and 2.40 MB at its default 8; zlib's level 6 gave 276 ms and 1.90 MB. Sub alone
// beats stb's per-row filter trial here (zlib 3: 276 ms, 2.11 MB with the trial).
constexpr int kDeflateLevel = 3;

// The signature stb asks for; the result is freed with free().
unsigned char* deflate_with_zlib(unsigned char* data, int size, int* out_size, int /*stb's quality*/) {
  uLongf bound = compressBound(static_cast<uLong>(size));
  auto* out = static_cast<unsigned char*>(std::malloc(bound));
  if (!out) return nullptr;
  if (compress2(out, &bound, data, static_cast<uLong>(size), kDeflateLevel) != Z_OK) {
    std::free(out);
    return nullptr;
  }
  *out_size = static_cast<int>(bound);
  return out;
}

}  // namespace

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#pragma GCC diagnostic ignored "-Wsign-compare"
#define STB_IMAGE_WRITE_STATIC
#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STBI_WRITE_NO_STDIO
#define STBIW_ZLIB_COMPRESS deflate_with_zlib
#include <stb_image_write.h>
#pragma GCC diagnostic pop

namespace blobtex {

std::vector<unsigned char> encode_png(const Image& image) {
  if (image.width <= 0 || image.height <= 0) throw RunError("cannot encode an empty image as PNG");
  if (image.rgb.size() != static_cast<size_t>(image.width) * image.height * 3) {
    throw RunError("PNG: image buffer does not match its size");
  }
  // Sub for every row, set once: this file's own (static) copy of stb's setting.
  static const bool sub_filter = [] { return stbi_write_force_png_filter = 1, true; }();
  (void)sub_filter;
  std::vector<unsigned char> png;
  const auto append = [](void* context, void* data, int size) {
    auto* out = static_cast<std::vector<unsigned char>*>(context);
    out->insert(out->end(), static_cast<const unsigned char*>(data), static_cast<const unsigned char*>(data) + size);
  };
  const int ok = stbi_write_png_to_func(append, &png, image.width, image.height, 3, image.rgb.data(), image.width * 3);
  if (!ok || png.empty()) {
    throw RunError("cannot encode PNG (" + std::to_string(image.width) + "x" + std::to_string(image.height) + ")");
  }
  return png;
}

}  // namespace blobtex

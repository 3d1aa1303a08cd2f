// Private: the fixed-size records of a binary little-endian PLY body, encoded in parallel.
#pragma once

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <ostream>

namespace blobtex::mesh_detail {

// Little-endian bytes of a 4-byte value at p (PLY's binary_little_endian).
inline void put_le(char* p, std::uint32_t x) {
  if constexpr (std::endian::native == std::endian::big) x = __builtin_bswap32(x);
  std::memcpy(p, &x, 4);
}
inline void put_le(char* p, float x) { put_le(p, std::bit_cast<std::uint32_t>(x)); }

// Writes `count` records of `bytes` bytes each, record k encoded at p by encode(k, p), in order,
// through a 1 MiB buffer whose records are encoded in parallel (at 537 k triangles the serial
// encoding had taken ~11 ms of a 16 ms PLY write).
class PlyRecords {
 public:
  static constexpr std::size_t kChunk = std::size_t(1) << 20;
  explicit PlyRecords(std::ostream& out) : out_(out), buffer_(new char[kChunk]) {}  // uninitialized

  template <class Encode>
  void write(std::size_t count, std::size_t bytes, const Encode& encode) {
    const std::size_t per_chunk = std::max<std::size_t>(1, kChunk / bytes);
    if (bytes > kChunk) buffer_.reset(new char[bytes]);
    for (std::size_t first = 0; first < count; first += per_chunk) {
      const std::size_t n = std::min(per_chunk, count - first);
      char* const buffer = buffer_.get();
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 8192), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t k = r.begin(); k != r.end(); ++k) encode(first + k, buffer + k * bytes);
      });
      out_.write(buffer, static_cast<std::streamsize>(n * bytes));
    }
  }

 private:
  std::ostream& out_;
  std::unique_ptr<char[]> buffer_;
};

}  // namespace blobtex::mesh_detail

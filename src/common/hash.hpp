// Stateless hashes for reproducible pseudo-random numbers (a sample's jitter, a pattern's
// points): the same key gives the same value on any thread, in any order.
#pragma once

#include <cstdint>

namespace blobtex::detail {

// The splitmix64 finalizer of x + the golden-ratio increment: a well-mixed 64-bit hash.
inline std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// A double in [0, 1) from the hash's top 53 bits.
inline double hash01(std::uint64_t key) { return double(mix64(key) >> 11) * 0x1.0p-53; }

}  // namespace blobtex::detail

// The pieces of the fixed random rotations that LSH (retrieval/lsh.cpp) and the vocabulary's
// signatures (retrieval/vocabulary.cpp) are made of: a portable generator for their signs and
// the Walsh-Hadamard transform they apply after the signs.
#pragma once

#include <cstdint>

namespace jaguar {

/// Steele, Lea and Flood's splitmix64: tiny, portable, and every seed gives a good sequence.
class SplitMix64 {
 public:
  explicit SplitMix64(uint64_t seed) : state_(seed) {}
  uint64_t next() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  /// Uniform in [0, n), up to a bias below n / 2^64.
  uint64_t below(uint64_t n) { return next() % n; }

 private:
  uint64_t state_;
};

/// In-place unnormalised Walsh-Hadamard transform of n (a power of two) floats, in Sylvester
/// order: for h = 1, 2, 4, ..., each pair (j, j + h) of a block of 2h becomes (sum, difference).
inline void walshHadamard(float* x, int n) {
  for (int h = 1; h < n; h *= 2)
    for (int i = 0; i < n; i += 2 * h)
      for (int j = i; j < i + h; ++j) {
        const float a = x[j], b = x[j + h];
        x[j] = a + b;
        x[j + h] = a - b;
      }
}

}  // namespace jaguar

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The seeded sampling of the library (consensus draws, K-fold shuffles, bootstrap resamples).
// Private to src/. Everything here is written out rather than taken from <random>: the standard
// fixes std::mt19937's output but not how std::uniform_int_distribution or std::shuffle use it, so
// libstdc++, libc++ and MSVC draw different samples from one seed. With these, a seed gives the
// same samples with any standard library and compiler.
#include <cstddef>
#include <cstdint>
#include <utility>

namespace kdereg::detail {

/// SplitMix64 (Steele, Lea, Flood, "Fast splittable pseudorandom number generators", OOPSLA 2014;
/// the constants of Vigna's splitmix64.c, prng.di.unimi.it): the seeding generator that
/// xoshiro256**'s authors recommend, so that nearby seeds give unrelated states.
inline std::uint64_t splitMix64(std::uint64_t& x) {
  std::uint64_t z = (x += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/// xoshiro256** 1.0 (Blackman, Vigna, "Scrambled linear pseudorandom number generators",
/// ACM TOMS 47(4), 2021; the reference xoshiro256starstar.c at prng.di.unimi.it), its 256-bit
/// state filled by four SplitMix64 outputs from the seed. Period 2^256 − 1.
class Xoshiro256 {
 public:
  explicit Xoshiro256(std::uint64_t seed) {
    for (auto& word : s_) word = splitMix64(seed);
  }

  /// The generator in a given state (not all zero), as the reference implementation's `s`.
  static Xoshiro256 fromState(std::uint64_t s0, std::uint64_t s1, std::uint64_t s2,
                              std::uint64_t s3) {
    Xoshiro256 g(0);
    g.s_[0] = s0;
    g.s_[1] = s1;
    g.s_[2] = s2;
    g.s_[3] = s3;
    return g;
  }

  /// The next 64-bit output.
  std::uint64_t next() {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

  /// A uniform integer in [0, range), range ≥ 1, without bias: Lemire's multiply-shift with
  /// rejection ("Fast random integer generation in an interval", ACM TOMOCS 29(1), 2019,
  /// Algorithm 5). The high word of x · range is the pick; x is redrawn while the low word falls
  /// below 2^64 mod range, which leaves exactly ⌊2^64 / range⌋ values of x for every pick.
  std::uint64_t below(std::uint64_t range) {
    std::uint64_t hi = 0;
    std::uint64_t lo = mul128(next(), range, hi);
    if (lo < range) {
      const std::uint64_t threshold = (0 - range) % range;  // 2^64 mod range
      while (lo < threshold) lo = mul128(next(), range, hi);
    }
    return hi;
  }

  /// A uniform index in [0, n), n ≥ 1, of any index type.
  template <typename Index>
  Index index(Index n) {
    return static_cast<Index>(below(static_cast<std::uint64_t>(n)));
  }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

  /// The 128-bit product a · b: returns its low word, stores its high word in `hi`. Written in
  /// 32-bit halves so that it needs no compiler's 128-bit type.
  static std::uint64_t mul128(std::uint64_t a, std::uint64_t b, std::uint64_t& hi) {
    const std::uint64_t a_lo = a & 0xFFFFFFFFull, a_hi = a >> 32;
    const std::uint64_t b_lo = b & 0xFFFFFFFFull, b_hi = b >> 32;
    const std::uint64_t ll = a_lo * b_lo, lh = a_lo * b_hi, hl = a_hi * b_lo, hh = a_hi * b_hi;
    const std::uint64_t mid = (ll >> 32) + (lh & 0xFFFFFFFFull) + (hl & 0xFFFFFFFFull);
    hi = hh + (lh >> 32) + (hl >> 32) + (mid >> 32);
    return (mid << 32) | (ll & 0xFFFFFFFFull);
  }

  std::uint64_t s_[4];
};

/// Fisher–Yates shuffle (Knuth, TAOCP vol. 2, Algorithm 3.4.2 P) of [first, first + n): position
/// i from the last down swaps with a uniform one of 0..i, so every order is equally likely.
template <typename RandomIt>
void shuffle(RandomIt first, std::size_t n, Xoshiro256& rng) {
  for (std::size_t i = n; i > 1; --i) {
    using std::swap;
    swap(first[i - 1], first[rng.index(i)]);
  }
}

}  // namespace kdereg::detail

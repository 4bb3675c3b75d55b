// SPDX-License-Identifier: BSD-3-Clause
// The library's seeded sampling (src/random.h): the generator against its reference outputs, the
// range mapping and the shuffle against their distributions.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <vector>

#include "random.h"

namespace kdereg {
namespace {

// The first outputs of Blackman and Vigna's xoshiro256starstar.c from the state {1, 2, 3, 4}, the
// vector other implementations test against (e.g. Rust's rand_xoshiro).
TEST(Random, GeneratorMatchesTheReferenceOutputs) {
  auto rng = detail::Xoshiro256::fromState(1, 2, 3, 4);
  const std::uint64_t expected[] = {11520ull,
                                    0ull,
                                    1509978240ull,
                                    1215971899390074240ull,
                                    1216172134540287360ull,
                                    607988272756665600ull,
                                    16172922978634559625ull,
                                    8476171486693032832ull,
                                    10595114339597558777ull,
                                    2904607092377533576ull};
  for (const std::uint64_t want : expected) EXPECT_EQ(rng.next(), want);
}

// SplitMix64 from 0 gives the published e220a8397b1dcdaf, 6e789e6aa1b965f4, 06c45d188009454f; the
// seeded generator's state is those values and its outputs follow (computed with an independent
// transcription of both reference implementations).
TEST(Random, SeedingIsSplitMix64) {
  std::uint64_t x = 0;
  EXPECT_EQ(detail::splitMix64(x), 0xe220a8397b1dcdafull);
  EXPECT_EQ(detail::splitMix64(x), 0x6e789e6aa1b965f4ull);
  EXPECT_EQ(detail::splitMix64(x), 0x06c45d188009454full);
  EXPECT_EQ(detail::splitMix64(x), 0xf88bb8a8724c81ecull);
  detail::Xoshiro256 seeded(0);
  auto from_state = detail::Xoshiro256::fromState(0xe220a8397b1dcdafull, 0x6e789e6aa1b965f4ull,
                                                  0x06c45d188009454full, 0xf88bb8a8724c81ecull);
  const std::uint64_t expected[] = {0x99ec5f36cb75f2b4ull, 0xbf6e1f784956452aull,
                                    0x1a5f849d4933e6e0ull, 0x6aa594f1262d2d2cull};
  for (const std::uint64_t want : expected) {
    EXPECT_EQ(seeded.next(), want);
    EXPECT_EQ(from_state.next(), want);
  }
  // The consensus start's default seed.
  detail::Xoshiro256 default_seed(0x6b646572u);
  EXPECT_EQ(default_seed.next(), 0x372d89c25250557aull);
  EXPECT_EQ(default_seed.next(), 0xff3ce585c5d3dd6eull);
}

// The mapping's picks for a fixed seed, from the same transcription: a small range, and one where
// 2^64 mod range = 2^62, so a quarter of the draws are rejected.
TEST(Random, RangeMappingMatchesTheTranscription) {
  detail::Xoshiro256 small(1);
  const std::uint64_t picks[] = {7, 5, 5, 3, 6, 1, 0, 3, 8, 5};
  for (const std::uint64_t want : picks) EXPECT_EQ(small.below(10), want);
  detail::Xoshiro256 large(1);
  const std::uint64_t large_picks[] = {9724964370078059667ull, 7200270850948905391ull,
                                       5414053927942159037ull, 9645503867996760278ull};
  for (const std::uint64_t want : large_picks) EXPECT_EQ(large.below(3ull << 62), want);
}

// Unbiased where the simple mappings are not. With range 3·2^62, x mod range puts half the picks
// in the lowest third, and the multiply-shift without rejection, ⌊3x/4⌋ in units of 2^62, makes
// half the picks ≡ 0 (mod 3); the rejection gives 1/3 each. 30000 draws: σ of a share ≈ 0.0027.
TEST(Random, RangeMappingIsUnbiased) {
  constexpr std::uint64_t range = 3ull << 62;
  constexpr int draws = 30000;
  detail::Xoshiro256 rng(7);
  std::array<int, 3> third{}, residue{};
  for (int i = 0; i < draws; ++i) {
    const std::uint64_t v = rng.below(range);
    ASSERT_LT(v, range);
    ++third[static_cast<std::size_t>(v >> 62)];
    ++residue[static_cast<std::size_t>(v % 3)];
  }
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(third[c] / double(draws), 1.0 / 3.0, 0.015) << "third " << c;
    EXPECT_NEAR(residue[c] / double(draws), 1.0 / 3.0, 0.015) << "residue " << c;
  }
  // A small range: every value, each within 5 σ of its expected count.
  for (const std::uint64_t n : {1ull, 2ull, 7ull, 10ull, 1000ull}) {
    std::vector<int> count(static_cast<std::size_t>(n), 0);
    const int m = 2000 * static_cast<int>(std::min<std::uint64_t>(n, 20));
    for (int i = 0; i < m; ++i) {
      const std::uint64_t v = rng.below(n);
      ASSERT_LT(v, n);
      ++count[static_cast<std::size_t>(v)];
    }
    if (n > 20) continue;  // 40 draws per value: only the range is checked
    const double p = 1.0 / double(n), mean = m * p, sd = std::sqrt(m * p * (1.0 - p));
    for (std::size_t v = 0; v < count.size(); ++v) {
      EXPECT_NEAR(count[v], mean, 5.0 * sd + 1e-9) << "range " << n << ", value " << v;
    }
  }
}

// The shuffle is a permutation, matches the transcription's order, and makes the 6 orders of 3
// items equally likely (60000 shuffles, each order within 5 σ of 10000).
TEST(Random, ShuffleIsAUniformPermutation) {
  detail::Xoshiro256 rng(1);
  std::vector<int> order(10);
  std::iota(order.begin(), order.end(), 0);
  detail::shuffle(order.begin(), order.size(), rng);
  EXPECT_EQ(order, (std::vector<int>{3, 6, 1, 5, 0, 9, 2, 8, 4, 7}));
  std::array<int, 6> seen{};
  constexpr int shuffles = 60000;
  for (int s = 0; s < shuffles; ++s) {
    std::array<int, 3> a{0, 1, 2};
    detail::shuffle(a.begin(), a.size(), rng);
    std::array<int, 3> sorted = a;
    std::sort(sorted.begin(), sorted.end());
    ASSERT_EQ(sorted, (std::array<int, 3>{0, 1, 2}));
    // Index of the order among the 6: first item · 2 + (second > third).
    ++seen[static_cast<std::size_t>(a[0] * 2 + (a[1] > a[2] ? 1 : 0))];
  }
  const double mean = shuffles / 6.0, sd = std::sqrt(shuffles * (1.0 / 6.0) * (5.0 / 6.0));
  for (int k = 0; k < 6; ++k) EXPECT_NEAR(seen[k], mean, 5.0 * sd) << "order " << k;
  std::vector<int> one{42};
  detail::shuffle(one.begin(), one.size(), rng);
  EXPECT_EQ(one, std::vector<int>{42});
}

}  // namespace
}  // namespace kdereg

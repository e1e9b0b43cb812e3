// A keyed permutation of [0, count) evaluated one index at a time, for training splits too large to
// shuffle by storing a permutation (a billion pixels would take 4 GiB on the host and the device).
#pragma once

#include <cstdint>

namespace nerfcl {

// A bijection of [0, count) for count in [1, 2^32] (pixel ids are 32-bit): a 4-round Feistel network on
// the smallest power-of-four domain 2^(2h) >= count, whose round function is Philox (seed,
// NERFCL_STREAM_RAY_SHUFFLE, epoch, round | 2^31, right half, 0), with cycle walking (an image at or past count is
// mapped again until it lands below count: a bijection of the domain restricted to [0, count) stays a
// bijection, and since the domain is less than 4 count, fewer than 4 walks are expected). Feistel rounds
// are bijections whatever their round function, so this one is by construction; inverse() undoes it.
// The same on every device and after a resume: a pure function of (seed, epoch, count, i).
class PixelPermutation {
 public:
  PixelPermutation(std::uint64_t count, std::uint32_t seed, std::uint32_t epoch);
  std::uint64_t count() const { return count_; }
  std::uint64_t operator()(std::uint64_t i) const;  // i < count
  std::uint64_t inverse(std::uint64_t j) const;     // j < count
  int half_bits() const { return half_; }

 private:
  std::uint64_t count_;
  std::uint32_t seed_, epoch_;
  int half_;  // h: the domain is 2^(2h)
  std::uint64_t round(std::uint64_t x) const;
  std::uint64_t unround(std::uint64_t x) const;
  std::uint32_t f(int r, std::uint32_t right) const;
};

}  // namespace nerfcl

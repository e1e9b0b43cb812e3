// The keyed Feistel permutation of pixel ids (see pixel_permutation.h).
#include "nerfcl/train/pixel_permutation.h"

#include "nerfcl/shared/philox.h"
#include "nerfcl/util/error.h"

namespace nerfcl {

namespace {
constexpr int kRounds = 4;
}

PixelPermutation::PixelPermutation(std::uint64_t count, std::uint32_t seed, std::uint32_t epoch)
    : count_(count), seed_(seed), epoch_(epoch), half_(1) {
  require(count >= 1 && count <= (std::uint64_t(1) << 32),
          "PixelPermutation: count must lie in [1, 2^32], got " + std::to_string(count));
  while ((std::uint64_t(1) << (2 * half_)) < count) ++half_;
}

std::uint32_t PixelPermutation::f(int r, std::uint32_t right) const {
  const nerfcl_u32x4 bits =
      nerfcl_random4(seed_, NERFCL_STREAM_RAY_SHUFFLE, epoch_, 0x80000000u | static_cast<nerfcl_uint>(r), right, 0u);
  return half_ >= 32 ? bits.x : bits.x & ((1u << half_) - 1u);
}

// One pass of the network: (L, R) -> (R, L ^ F_r(R)) for r = 0 .. 3, on x = L 2^h + R.
std::uint64_t PixelPermutation::round(std::uint64_t x) const {
  const std::uint64_t mask = (std::uint64_t(1) << half_) - 1;
  std::uint32_t left = static_cast<std::uint32_t>(x >> half_), right = static_cast<std::uint32_t>(x & mask);
  for (int r = 0; r < kRounds; ++r) {
    const std::uint32_t next = left ^ f(r, right);
    left = right;
    right = next;
  }
  return (std::uint64_t(left) << half_) | right;
}

// The inverse pass: (L', R') -> (R' ^ F_r(L'), L') for r = 3 .. 0.
std::uint64_t PixelPermutation::unround(std::uint64_t x) const {
  const std::uint64_t mask = (std::uint64_t(1) << half_) - 1;
  std::uint32_t left = static_cast<std::uint32_t>(x >> half_), right = static_cast<std::uint32_t>(x & mask);
  for (int r = kRounds - 1; r >= 0; --r) {
    const std::uint32_t previous = right ^ f(r, left);
    right = left;
    left = previous;
  }
  return (std::uint64_t(left) << half_) | right;
}

std::uint64_t PixelPermutation::operator()(std::uint64_t i) const {
  require(i < count_, "PixelPermutation: index " + std::to_string(i) + " is not below " + std::to_string(count_));
  std::uint64_t y = round(i);
  while (y >= count_) y = round(y);  // cycle walking: stays in i's cycle, so it reaches [0, count)
  return y;
}

std::uint64_t PixelPermutation::inverse(std::uint64_t j) const {
  require(j < count_, "PixelPermutation: index " + std::to_string(j) + " is not below " + std::to_string(count_));
  std::uint64_t x = unround(j);
  while (x >= count_) x = unround(x);
  return x;
}

}  // namespace nerfcl

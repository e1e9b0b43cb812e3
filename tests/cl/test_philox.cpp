// Philox4x32-10: known-answer vectors from the Random123 reference, and host == device.
#include <catch2/catch.hpp>

#include "nerfcl/shared/philox.h"
#include "support/test_context.h"

using namespace nerfcl;

TEST_CASE("philox4x32-10 matches the Random123 known-answer vectors", "[cl][random]") {
  // kat_vectors of Random123: philox4x32 10 rounds. Exact: 32-bit integer multiply, mul_hi, xor and add mod 2^32.
  nerfcl_u32x4 zero = nerfcl_philox4x32_10(0, 0, 0, 0, 0, 0);
  CHECK(zero.x == 0x6627e8d5u);
  CHECK(zero.y == 0xe169c58du);
  CHECK(zero.z == 0xbc57ac4cu);
  CHECK(zero.w == 0x9b00dbd8u);
  nerfcl_u32x4 ones =
      nerfcl_philox4x32_10(0xffffffffu, 0xffffffffu, 0xffffffffu, 0xffffffffu, 0xffffffffu, 0xffffffffu);
  CHECK(ones.x == 0x408f276du);
  CHECK(ones.y == 0x41c83b0eu);
  CHECK(ones.z == 0xa20bc7c6u);
  CHECK(ones.w == 0x6d5451fdu);
  nerfcl_u32x4 pi = nerfcl_philox4x32_10(0x243f6a88u, 0x85a308d3u, 0x13198a2eu, 0x03707344u, 0xa4093822u, 0x299f31d0u);
  CHECK(pi.x == 0xd16cfe09u);
  CHECK(pi.y == 0x94fdccebu);
  CHECK(pi.z == 0x5001e420u);
  CHECK(pi.w == 0x24126ea1u);
}

TEST_CASE("device Philox equals host Philox bit for bit", "[cl][random]") {
  Context& ctx = testing::test_context();
  const cl_uint n = 1000, seed = 17, stream = NERFCL_STREAM_STRATIFIED, step = 42;
  DeviceBuffer<float> out(ctx, n + 16, "random.out");
  out.fill(testing::kPoison);
  ctx.run(ctx.kernel("cl/random.cl", "random_uniform_fill"), {n, ctx.default_local_size()}, out, n, seed, stream, step);
  const std::vector<float> device = out.download();
  for (cl_uint i = 0; i < n; ++i) {
    const float host = nerfcl_uniform01(nerfcl_random4(seed, stream, step, i, 0, 0).x);
    // Bit-exact on every device: the words are integer arithmetic (same source for host and kernel), and the
    // float is (bits >> 8) < 2^24 converted exactly, times 2^-24 exactly (a normal value or 0: no FTZ effect).
    REQUIRE(device[i] == host);
    REQUIRE(device[i] >= 0.0f);  // by construction: at most (2^24 - 1) / 2^24
    REQUIRE(device[i] < 1.0f);
  }
  for (cl_uint i = n; i < n + 16; ++i) REQUIRE(device[i] == testing::kPoison);  // guard untouched: the fill's bits
}

// encode_frequency against a double-precision reference, including large arguments 2^k p.
#include <catch2/catch.hpp>
#include <cmath>

#include "nerfcl/nn/encode_frequency.h"
#include "support/test_context.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

// The seed's embedder: [p] + for k: [sin(2^k p_d)]_d + [cos(2^k p_d)]_d, in double on the exact argument.
std::vector<double> reference_row(const FrequencyEncoding& e, const float* p, int dim) {
  std::vector<double> row;
  if (e.include_input)
    for (int d = 0; d < dim; ++d) row.push_back(p[d]);
  for (int k = 0; k < e.levels; ++k) {
    for (int fn = 0; fn < 2; ++fn) {
      for (int d = 0; d < dim; ++d) {
        double arg = std::ldexp(double(p[d]), k);
        if (e.multiply_pi) arg *= M_PI;
        row.push_back(fn == 0 ? std::sin(arg) : std::cos(arg));
      }
    }
  }
  return row;
}

}  // namespace

TEST_CASE("encode_frequency matches the seed's embedder in double", "[nn_io][encoding]") {
  Context& ctx = test_context();
  struct Case {
    int levels;
    bool include, pi;
    int dim;
  };
  const Case cases[] = {{10, true, false, 3}, {4, true, false, 3}, {10, false, true, 3},
                        {6, true, true, 2},   {0, true, false, 3}, {1, false, false, 1}};
  for (const Case& c : cases) {
    for (std::size_t n : {std::size_t(1), std::size_t(63), std::size_t(1001)}) {
      FrequencyEncoding e;
      e.levels = c.levels;
      e.include_input = c.include;
      e.multiply_pi = c.pi;
      const int out_dim = e.output_dim(c.dim);
      const std::size_t col = 5, ld = col + out_dim + 7;  // writes into the middle of a wider matrix
      INFO("levels " << c.levels << " include " << c.include << " pi " << c.pi << " dim " << c.dim << " n " << n);
      std::vector<float> in = random_floats(n * c.dim, -4.0f, 4.0f, static_cast<std::uint32_t>(n + c.levels));
      // Extremes: |p| = 4 (2^9 * 4 = 2048 rad), just below, tiny and zero.
      const float extremes[] = {4.0f, -4.0f, 3.9999998f, -3.1415927f, 1e-30f, 0.0f, 2.7182817f};
      for (std::size_t i = 0; i < std::min<std::size_t>(in.size(), 7); ++i) in[i] = extremes[i];
      DeviceBuffer<float> in_dev(ctx, in, "test.points");
      DeviceBuffer<float> out(ctx, n * ld + 11, "test.encoded");
      out.fill(kPoison);
      encode_frequency(ctx, e, in_dev, n, out, ld, col, c.dim);
      const std::vector<float> got = out.download();
      REQUIRE(out_dim == (c.include ? c.dim : 0) + 2 * c.levels * c.dim);
      for (std::size_t i = 0; i < n; ++i) {
        const std::vector<double> want = reference_row(e, &in[i * c.dim], c.dim);
        for (std::size_t j = 0; j < ld; ++j) {
          const float v = got[i * ld + j];
          if (j < col || j >= col + out_dim) {
            REQUIRE(v == kPoison);  // columns outside the window are never written: bit-exact
            continue;
          }
          INFO("row " << i << " column " << j - col << " input " << in[i * c.dim]);
          // 2^k p is exact in float and the reference takes the same argument (times pi in double: ~1e-12 off at
          // 2^9·4·pi), so no argument rounding is amplified by 2^k. OpenCL 1.2 sin/cos/sincos/sinpi/cospi: ≤ 4 ulp
          // (full range reduction, no native_*), ≤ 4·2^-24 = 2.4e-7 for |value| < 1; copies of p are exact.
          REQUIRE(std::fabs(v - want[j - col]) <= 5e-7);
        }
      }
      for (std::size_t j = n * ld; j < got.size(); ++j) REQUIRE(got[j] == kPoison);
    }
  }
}

TEST_CASE("encode_frequency output sizes and checks", "[nn_io][encoding]") {
  Context& ctx = test_context();
  FrequencyEncoding position, direction;
  direction.levels = 4;
  CHECK(position.output_dim() == 63);
  CHECK(direction.output_dim() == 27);
  DeviceBuffer<float> in(ctx, 30, "test.in"), out(ctx, 10 * 63, "test.out");
  CHECK_THROWS_WITH(encode_frequency(ctx, position, in, 10, out, 62, 0), Catch::Contains("leading dimension"));
  CHECK_THROWS_WITH(encode_frequency(ctx, position, in, 10, out, 64, 0), Catch::Contains("test.out"));
  CHECK_THROWS_WITH(encode_frequency(ctx, position, in, 11, out, 63, 0), Catch::Contains("test.in"));
  CHECK_NOTHROW(encode_frequency(ctx, position, in, 10, out, 63, 0));
}

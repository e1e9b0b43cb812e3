// scan_exclusive (kernels/render/scan.cl) against a host prefix sum in 64-bit integers.
#include <catch2/catch.hpp>
#include <cstdint>
#include <random>

#include "nerfcl/render/scan.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

std::vector<cl_uint> random_counts(std::size_t n, cl_uint max_value, std::uint32_t seed) {
  std::mt19937 gen(seed);
  std::uniform_int_distribution<cl_uint> dist(0, max_value);
  std::vector<cl_uint> values(n);
  for (cl_uint& v : values) v = dist(gen);
  return values;
}

// out[i] = sum_{j<i} in[j] for i <= n, modulo 2^32.
std::vector<cl_uint> reference_scan(const std::vector<cl_uint>& in) {
  std::vector<cl_uint> out(in.size() + 1);
  std::uint64_t sum = 0;
  for (std::size_t i = 0; i <= in.size(); ++i) {
    out[i] = static_cast<cl_uint>(sum & 0xFFFFFFFFu);
    if (i < in.size()) sum += in[i];
  }
  return out;
}

}  // namespace

TEST_CASE("scan_exclusive matches a host prefix sum, out[n] = total", "[occupancy][scan]") {
  Context& ctx = test_context();
  ScanWorkspace workspace;
  const std::size_t block = scan_block_elements(ctx);
  // Sizes around the work-group and block boundaries, and one needing three levels.
  for (std::size_t n : {std::size_t(0), std::size_t(1), std::size_t(255), std::size_t(256), std::size_t(257), block - 1,
                        block, block + 1, std::size_t(100000), block * block + 1}) {
    for (bool in_place : {false, true}) {
      INFO("n " << n << " in place " << in_place);
      const std::vector<cl_uint> in = random_counts(n, n % 3 == 0 ? 1000 : 7, static_cast<std::uint32_t>(n + 1));
      const std::vector<cl_uint> want = reference_scan(in);
      DeviceBuffer<cl_uint> out = poisoned_uints(ctx, n + 1, "test.scan_out");
      DeviceBuffer<cl_uint> in_dev = poisoned_uints(ctx, n, "test.scan_in");
      if (in_place) {
        out.upload(in);
        scan_exclusive(ctx, out, n, out, workspace);
      } else {
        in_dev.upload(in);
        scan_exclusive(ctx, in_dev, n, out, workspace);
      }
      const std::vector<cl_uint> got = out.download();
      // Exact on every device: uint adds, which wrap modulo 2^32 in OpenCL C as in the host reference.
      std::size_t wrong = 0, first_wrong = n + 1;
      for (std::size_t i = 0; i <= n; ++i)
        if (got[i] != want[i]) {
          if (wrong++ == 0) first_wrong = i;
        }
      INFO("first wrong index " << first_wrong);
      REQUIRE(wrong == 0);
      CHECK(scan_total(out, n) == want[n]);
      CHECK(guard_damage(got, n + 1) == 0);
      if (!in_place) {
        const std::vector<cl_uint> input_after = in_dev.download();
        CHECK(std::equal(in.begin(), in.end(), input_after.begin()));  // the input is read only
      }
    }
  }
}

TEST_CASE("scan_exclusive wraps modulo 2^32 and checks its buffers", "[occupancy][scan]") {
  Context& ctx = test_context();
  ScanWorkspace workspace;
  const std::vector<cl_uint> in = random_counts(3000, 0xFFFFFFFFu, 5);
  DeviceBuffer<cl_uint> in_dev(ctx, in, "test.scan_in");
  DeviceBuffer<cl_uint> out(ctx, in.size() + 1, "test.scan_out");
  scan_exclusive(ctx, in_dev, in.size(), out, workspace);
  CHECK(out.download() == reference_scan(in));
  DeviceBuffer<cl_uint> short_out(ctx, in.size(), "test.short_out");
  CHECK_THROWS_WITH(scan_exclusive(ctx, in_dev, in.size(), short_out, workspace), Catch::Contains("test.short_out"));
  CHECK_THROWS_WITH(scan_exclusive(ctx, in_dev, in.size() + 1, out, workspace), Catch::Contains("test.scan_in"));
}

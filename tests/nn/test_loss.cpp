// gather_pixels, mse_loss (value reduced on the device, gradient) and psnr_from_mse.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <random>

#include "nerfcl/nn/loss.h"
#include "nerfcl/shared/philox.h"
#include "support/test_context.h"

using namespace nerfcl;
using namespace nerfcl::testing;

TEST_CASE("gather_pixels picks the target colours of global pixel ids", "[nn_io][loss]") {
  Context& ctx = test_context();
  const std::size_t images = 3, pixels = images * 17 * 11;
  const std::vector<float> stack = random_floats(pixels * 3, 0.0f, 1.0f, 1);
  DeviceBuffer<float> stack_dev(ctx, stack, "test.images");
  for (std::size_t rays : {std::size_t(1), std::size_t(77), std::size_t(4096)}) {
    std::mt19937 gen(static_cast<std::uint32_t>(rays));
    std::uniform_int_distribution<cl_uint> pick(0, static_cast<cl_uint>(pixels - 1));
    std::vector<cl_uint> ids(rays);
    for (cl_uint& p : ids) p = pick(gen);
    ids[0] = static_cast<cl_uint>(pixels - 1);
    DeviceBuffer<cl_uint> ids_dev(ctx, ids, "test.ids");
    DeviceBuffer<float> target(ctx, 3 * rays + 9, "test.target");
    target.fill(kPoison);
    gather_pixels(ctx, stack_dev, ids_dev, rays, target);
    const std::vector<float> got = target.download();
    // Bit-exact: pure data movement (a gather), and the guard cells are never written.
    for (std::size_t r = 0; r < rays; ++r)
      for (int c = 0; c < 3; ++c) REQUIRE(got[3 * r + c] == stack[3 * ids[r] + c]);
    for (std::size_t i = 3 * rays; i < got.size(); ++i) REQUIRE(got[i] == kPoison);
  }
  DeviceBuffer<cl_uint> bad(ctx, std::vector<cl_uint>{static_cast<cl_uint>(pixels)}, "test.bad_ids");
  DeviceBuffer<float> target(ctx, 3, "test.target");
  gather_pixels(ctx, stack_dev, bad, 1, target);
  CHECK(std::isnan(target.download()[0]));
  CHECK_THROWS_WITH(gather_pixels(ctx, stack_dev, bad, 2, target), Catch::Contains("test.bad_ids"));
}

TEST_CASE("gather_pixels_random_background re-composites each pixel over its ray's random colour", "[nn_io][loss]") {
  // Reference in double: straight colour c and alpha a give the stored pixel c a + (1 - a) bg; the
  // target over b must be c a + (1 - a) b, with b the Philox words the kernel draws for (seed, step, r).
  Context& ctx = test_context();
  const std::size_t pixels = 2 * 13 * 7, rays = 500;
  const std::vector<float> colour = random_floats(pixels * 3, 0.0f, 1.0f, 11);
  std::vector<float> alpha = random_floats(pixels, 0.0f, 1.0f, 12);
  alpha[0] = 0.0f;  // fully transparent and fully opaque pixels among them
  alpha[1] = 1.0f;
  const std::array<float, 3> stored_bg{1.0f, 0.25f, 0.0f};
  std::vector<float> stack(pixels * 3);
  for (std::size_t p = 0; p < pixels; ++p)
    for (int c = 0; c < 3; ++c) stack[3 * p + c] = colour[3 * p + c] * alpha[p] + (1.0f - alpha[p]) * stored_bg[c];
  std::vector<cl_uint> ids(rays);
  for (std::size_t r = 0; r < rays; ++r) ids[r] = static_cast<cl_uint>((r * 37) % pixels);
  DeviceBuffer<float> stack_dev(ctx, stack, "test.images"), alpha_dev(ctx, alpha, "test.alpha");
  DeviceBuffer<cl_uint> ids_dev(ctx, ids, "test.ids");
  DeviceBuffer<float> target(ctx, 3 * rays + 9, "test.target"), background(ctx, 3 * rays + 9, "test.background");
  target.fill(kPoison);
  background.fill(kPoison);
  const cl_uint seed = 5, step = 77;
  gather_pixels_random_background(ctx, stack_dev, alpha_dev, ids_dev, rays, stored_bg, seed, step, target, background);
  const std::vector<float> got = target.download(), got_bg = background.download();
  for (std::size_t i = 3 * rays; i < got.size(); ++i) REQUIRE((got[i] == kPoison && got_bg[i] == kPoison));
  double mean_bg = 0;
  for (std::size_t r = 0; r < rays; ++r) {
    const nerfcl_u32x4 bits = nerfcl_random4(seed, NERFCL_STREAM_BACKGROUND, step, cl_uint(r), 0, 0);
    const double b[3] = {nerfcl_uniform01(bits.x), nerfcl_uniform01(bits.y), nerfcl_uniform01(bits.z)};
    const std::size_t p = ids[r];
    for (int c = 0; c < 3; ++c) {
      // Bit-exact: integer Philox on both sides, then a 24-bit integer times 2^-24 (exact in float).
      REQUIRE(got_bg[3 * r + c] == float(b[c]));
      const double want = double(colour[3 * p + c]) * alpha[p] + (1.0 - alpha[p]) * b[c];
      // Values ≤ 1, so each rounding is ≤ 2^-25: 4 in the host's stored pixel, 4 in the kernel (1 - alpha, b - bg,
      // product, sum; FMA contraction drops one): ≤ 8·2^-25 = 2.4e-7.
      REQUIRE(std::fabs(got[3 * r + c] - want) <= 1e-6);
      mean_bg += b[c];
    }
  }
  mean_bg /= 3.0 * rays;
  CHECK(std::fabs(mean_bg - 0.5) < 0.03);  // host-side, fixed: a mean of 1500 U[0, 1) draws, sigma 7.5e-3: 4 sigma
  // A data-parallel rank's share: rays [200, 500) gathered alone with first_ray = 200 get exactly the
  // targets and colours those rays have in the whole batch (the key is the global ray index).
  const std::size_t first = 200, share = rays - first;
  DeviceBuffer<cl_uint> share_ids(ctx, std::vector<cl_uint>(ids.begin() + first, ids.end()), "test.share_ids");
  DeviceBuffer<float> share_target(ctx, 3 * share, "test.share_target"), share_bg(ctx, 3 * share, "test.share_bg");
  share_target.fill(kPoison);
  share_bg.fill(kPoison);
  gather_pixels_random_background(ctx, stack_dev, alpha_dev, share_ids, share, stored_bg, seed, step, share_target,
                                  share_bg, static_cast<cl_uint>(first));
  const std::vector<float> got_share = share_target.download(), got_share_bg = share_bg.download();
  for (std::size_t i = 0; i < 3 * share; ++i)
    REQUIRE((got_share[i] == got[3 * first + i] && got_share_bg[i] == got_bg[3 * first + i]));
  DeviceBuffer<float> short_alpha(ctx, pixels - 1, "test.short_alpha");
  CHECK_THROWS_WITH(gather_pixels_random_background(ctx, stack_dev, short_alpha, ids_dev, rays, stored_bg, seed, step,
                                                    target, background),
                    Catch::Contains("test.short_alpha"));
}

TEST_CASE("mse_loss: mean squared error on the device, its gradient, deterministic", "[nn_io][loss]") {
  Context& ctx = test_context();
  LossWorkspace workspace(ctx);
  for (std::size_t rays : {std::size_t(1), std::size_t(85), std::size_t(4096), std::size_t(40000)}) {
    INFO("rays " << rays);
    const std::size_t n = 3 * rays;
    const std::vector<float> pred = random_floats(n, -0.2f, 1.2f, 2), target = random_floats(n, 0.0f, 1.0f, 3);
    DeviceBuffer<float> pred_dev(ctx, pred, "test.pred"), target_dev(ctx, target, "test.target");
    DeviceBuffer<float> grad(ctx, n + 5, "test.grad");
    DeviceBuffer<float> losses(ctx, 4, "test.losses");
    grad.fill(kPoison);
    losses.fill(kPoison);
    const float scale = 0.5f;
    mse_loss(ctx, pred_dev, target_dev, rays, scale, grad, losses, 2, workspace);
    const std::vector<float> g = grad.download(), l = losses.download();
    double sum = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const double d = double(pred[i]) - target[i];
      sum += d * d;
      const double want = scale * 2.0 * d / double(n);
      // d (1 rounding), the host's float grad_factor (1) and the product (1): ≤ 3·2^-24 = 1.8e-7 relative; the
      // 1e-30 lets d = 0 give exactly 0.
      REQUIRE(std::fabs(g[i] - want) <= 1e-6 * std::fabs(want) + 1e-30);
    }
    for (std::size_t i = n; i < g.size(); ++i) REQUIRE(g[i] == kPoison);  // never written: bit-exact
    // Squares are ≥ 0, so the relative error is at most the roundings on one term's path: d and d² (3), the
    // per-thread strided sum (≤ n / G² terms, G = group size), two trees of log2 G levels (16 at G = 256) and the
    // division (2.5 ulp = 5·2^-24): ≤ 25·2^-24 = 1.5e-6 for these n at G = 256 (≤ 3e-6 at G = 64), within 1e-5.
    CHECK(std::fabs(l[2] - sum / n) <= 1e-5 * (sum / n));
    CHECK(l[0] == kPoison);
    CHECK(l[1] == kPoison);
    CHECK(l[3] == kPoison);
    // The same inputs give the same bits (fixed reduction order, no atomics): bit-exact on any one device.
    mse_loss(ctx, pred_dev, target_dev, rays, scale, grad, losses, 0, workspace);
    const std::vector<float> again = losses.download();
    CHECK(std::memcmp(&again[0], &l[2], sizeof(float)) == 0);
  }
  DeviceBuffer<float> small(ctx, 5, "test.small"), losses(ctx, 1, "test.losses");
  DeviceBuffer<float> six(ctx, 6, "test.six");
  CHECK_THROWS_WITH(mse_loss(ctx, six, six, 2, 1.0f, small, losses, 0, workspace), Catch::Contains("test.small"));
  CHECK_THROWS_WITH(mse_loss(ctx, six, six, 2, 1.0f, six, losses, 1, workspace), Catch::Contains("test.losses"));
}

TEST_CASE("psnr_from_mse", "[nn_io][loss]") {
  // Host double: -10·log10(mse) is within a few 1e-16 of 20 and 30 (Approx: 1.2e-5 relative); log10(1) = +0 exactly.
  CHECK(psnr_from_mse(0.01) == Approx(20.0));
  CHECK(psnr_from_mse(1.0) == 0.0);
  CHECK(psnr_from_mse(1e-3) == Approx(30.0));
  CHECK(std::isinf(psnr_from_mse(0.0)));
  CHECK(psnr_from_mse(0.0) > 0);
  CHECK(std::isnan(psnr_from_mse(-1.0)));
  CHECK(std::isnan(psnr_from_mse(std::nan(""))));
}

// subpixel_mean / subpixel_spread against double sums, and the supersampled loss chain (mean -> MSE -> spread)
// against central finite differences of its double reference.
#include <catch2/catch.hpp>
#include <cmath>

#include "nerfcl/nn/loss.h"
#include "nerfcl/render/supersample.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {
// Double mean of each pixel's per_pixel consecutive rows of `channels` values.
std::vector<double> reference_mean(const std::vector<float>& in, std::size_t pixels, std::size_t per_pixel,
                                   std::size_t channels) {
  std::vector<double> out(pixels * channels, 0.0);
  for (std::size_t q = 0; q < pixels; ++q)
    for (std::size_t i = 0; i < per_pixel; ++i)
      for (std::size_t c = 0; c < channels; ++c) out[q * channels + c] += in[(q * per_pixel + i) * channels + c];
  for (double& v : out) v /= double(per_pixel);
  return out;
}

// L = (1 / 3P) sum over pixels q, channels c of (mean_i x[q, i, c] - t[q, c])^2 in double: the pipeline's loss
// of supersampled pixels.
double reference_loss(const std::vector<double>& x, const std::vector<float>& target, std::size_t pixels,
                      std::size_t per_pixel) {
  double sum = 0;
  for (std::size_t q = 0; q < pixels; ++q)
    for (std::size_t c = 0; c < 3; ++c) {
      double mean = 0;
      for (std::size_t i = 0; i < per_pixel; ++i) mean += x[(q * per_pixel + i) * 3 + c];
      const double d = mean / double(per_pixel) - target[q * 3 + c];
      sum += d * d;
    }
  return sum / double(3 * pixels);
}
}  // namespace

TEST_CASE("subpixel_mean averages each pixel's rays and subpixel_spread hands them a scaled share", "[render][supersample]") {
  Context& ctx = test_context();
  for (std::size_t per_pixel : {std::size_t(1), std::size_t(4), std::size_t(9), std::size_t(16)})
    for (std::size_t channels : {std::size_t(1), std::size_t(3)}) {
      INFO("rays per pixel " << per_pixel << ", channels " << channels);
      const std::size_t pixels = lane_size(1013, 61), n = pixels * per_pixel * channels;
      const std::vector<float> in = random_floats(n, -2.0f, 3.0f, std::uint32_t(per_pixel * 10 + channels));
      DeviceBuffer<float> in_dev(ctx, in, "test.in");
      DeviceBuffer<float> mean = poisoned_floats(ctx, pixels * channels, "test.mean");
      subpixel_mean(ctx, in_dev, pixels, per_pixel, channels, mean);
      const std::vector<float> got = mean.download();
      const std::vector<double> want = reference_mean(in, pixels, per_pixel, channels);
      // Error analysis: K - 1 <= 15 float additions of |values| <= 3 (each <= u |partial sum| <= 48 u), then
      // 1/K (exact for K = 1, 4, 16; one rounding of 1/9 and one of the product for 9): |error| <= 15 * 48 u / K +
      // 3 u |mean| < 1e-4 for u = 2^-24. Bound 1e-5, 10x above the worst case.
      for (std::size_t e = 0; e < pixels * channels; ++e) REQUIRE(std::fabs(got[e] - want[e]) <= 1e-5);
      CHECK(guard_damage(got, pixels * channels) == 0);

      const std::vector<float> grad = random_floats(pixels * channels, -1.0f, 1.0f, 5);
      DeviceBuffer<float> grad_dev(ctx, grad, "test.grad");
      DeviceBuffer<float> spread = poisoned_floats(ctx, n, "test.spread");
      const float scale = 1.0f / float(per_pixel);
      subpixel_spread(ctx, grad_dev, pixels, per_pixel, channels, scale, spread);
      const std::vector<float> rays = spread.download();
      for (std::size_t q = 0; q < pixels; ++q)
        for (std::size_t i = 0; i < per_pixel; ++i)
          for (std::size_t c = 0; c < channels; ++c)  // one float product: exact to its rounding
            REQUIRE(rays[(q * per_pixel + i) * channels + c] == scale * grad[q * channels + c]);
      CHECK(guard_damage(rays, n) == 0);
    }
}

TEST_CASE("a NaN ray makes its pixel NaN and no other; bad shapes are refused by name", "[render][supersample]") {
  Context& ctx = test_context();
  std::vector<float> in = random_floats(4 * 4 * 3, 0.0f, 1.0f, 3);
  in[(2 * 4 + 3) * 3 + 1] = std::nanf("");  // pixel 2, ray 3, green
  DeviceBuffer<float> in_dev(ctx, in, "test.in");
  DeviceBuffer<float> mean = poisoned_floats(ctx, 4 * 3, "test.mean");
  subpixel_mean(ctx, in_dev, 4, 4, 3, mean);
  const std::vector<float> got = mean.download();
  for (std::size_t e = 0; e < 12; ++e) CHECK(std::isnan(got[e]) == (e == 2 * 3 + 1));
  DeviceBuffer<float> small(ctx, 2, "test.small");
  CHECK_THROWS_WITH(subpixel_mean(ctx, in_dev, 4, 4, 3, small), Catch::Contains("test.small"));
  CHECK_THROWS_WITH(subpixel_mean(ctx, in_dev, 1, 17, 3, mean), Catch::Contains("rays per pixel"));
  CHECK_THROWS_WITH(subpixel_spread(ctx, mean, 4, 4, 3, 1.0f, small), Catch::Contains("test.small"));
}

TEST_CASE("the supersampled loss chain matches its double reference and central differences", "[render][supersample]") {
  // The pipeline's loss of supersampled pixels: m = subpixel_mean(x), L = mse(m, t), dL/dx = spread(dL/dm, 1/K).
  Context& ctx = test_context();
  const std::size_t pixels = 97, per_pixel = 4, n = pixels * per_pixel * 3;
  const std::vector<float> x = random_floats(n, 0.0f, 1.0f, 21), target = random_floats(pixels * 3, 0.0f, 1.0f, 22);
  DeviceBuffer<float> x_dev(ctx, x, "test.ray_rgb"), target_dev(ctx, target, "test.target");
  DeviceBuffer<float> mean = poisoned_floats(ctx, pixels * 3, "test.mean"), grad_mean = poisoned_floats(ctx, pixels * 3, "test.grad_mean");
  DeviceBuffer<float> grad = poisoned_floats(ctx, n, "test.grad_ray_rgb"), loss(ctx, 1, "test.loss");
  LossWorkspace workspace(ctx);
  subpixel_mean(ctx, x_dev, pixels, per_pixel, 3, mean);
  mse_loss(ctx, mean, target_dev, pixels, 1.0f, grad_mean, loss, 0, workspace);
  subpixel_spread(ctx, grad_mean, pixels, per_pixel, 3, 1.0f / float(per_pixel), grad);
  const std::vector<double> xd(x.begin(), x.end());
  const double want = reference_loss(xd, target, pixels, per_pixel);
  // The loss: 291 squared differences of values in [-1, 1] summed in float by a tree (depth <= 9 + the
  // partial loop): relative error <= ~(9 + 2) u plus the mean's own rounding; 1e-5 relative is ~100x above.
  CHECK(double(loss.download()[0]) == Approx(want).epsilon(1e-5));
  const std::vector<float> g = grad.download();
  CHECK(guard_damage(g, n) == 0);
  // Central differences in double with h = 1e-4: L is quadratic in x, so the difference is exact up to double
  // rounding (~1e-16 / h relative); the float gradient 2 (m - t) / (3 P K) carries a few u of |m - t| <= 1:
  // |error| <= 1e-7 * (2 / (3 P K)) ~ 2e-10; bound 1e-9.
  const double h = 1e-4;
  for (std::size_t e = 0; e < n; e += 7) {
    std::vector<double> plus = xd, minus = xd;
    plus[e] += h;
    minus[e] -= h;
    const double fd = (reference_loss(plus, target, pixels, per_pixel) - reference_loss(minus, target, pixels, per_pixel)) / (2 * h);
    INFO("element " << e);
    REQUIRE(std::fabs(double(g[e]) - fd) <= 1e-9);
  }
}

// PSNR and SSIM against independent double-precision references.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "nerfcl/train/image_metrics.h"

using namespace nerfcl;

namespace {
// Direct (non-separable) SSIM over the valid region with an 11x11 Gaussian, sigma 1.5.
double reference_ssim(const std::vector<float>& a, const std::vector<float>& b, int w, int h, int ch) {
  double g[11][11], total = 0;
  for (int y = 0; y < 11; ++y)
    for (int x = 0; x < 11; ++x) total += g[y][x] = std::exp(-((x - 5) * (x - 5) + (y - 5) * (y - 5)) / (2 * 2.25));
  double sum = 0;
  for (int c = 0; c < ch; ++c) {
    double channel = 0;
    for (int oy = 0; oy + 11 <= h; ++oy)
      for (int ox = 0; ox + 11 <= w; ++ox) {
        double ma = 0, mb = 0, saa = 0, sbb = 0, sab = 0;
        for (int y = 0; y < 11; ++y)
          for (int x = 0; x < 11; ++x) {
            const double wgt = g[y][x] / total;
            const double va = a[((oy + y) * w + ox + x) * ch + c], vb = b[((oy + y) * w + ox + x) * ch + c];
            ma += wgt * va;
            mb += wgt * vb;
            saa += wgt * va * va;
            sbb += wgt * vb * vb;
            sab += wgt * va * vb;
          }
        const double c1 = 1e-4, c2 = 9e-4;
        channel += (2 * ma * mb + c1) * (2 * (sab - ma * mb) + c2) /
                   ((ma * ma + mb * mb + c1) * (saa - ma * ma + sbb - mb * mb + c2));
      }
    sum += channel / ((w - 10) * (h - 10));
  }
  return sum / ch;
}
}  // namespace

TEST_CASE("PSNR of known errors and of identical images", "[train][metrics]") {
  std::vector<float> a(300, 0.5f), b(300, 0.6f);
  // 0.6f is 0.6 + 2.4e-8, so the exact MSE of these floats is 0.01 (1 + 4.8e-7); double sums add ~1e-14.
  CHECK(mean_squared_error(a, b) == Approx(0.01).epsilon(1e-6));
  CHECK(psnr_from_mse_value(0.01) == Approx(20.0));  // double log10 (~1 ulp) under Catch's eps 1.2e-5
  // Exact: a - a is 0 for every value, so the MSE is 0 and the PSNR +inf; a negative MSE is NaN by definition.
  CHECK(std::isinf(psnr_from_mse_value(mean_squared_error(a, a))));
  CHECK(std::isnan(psnr_from_mse_value(-1.0)));
}

TEST_CASE("SSIM matches a direct reference and is 1 for identical images", "[train][metrics]") {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0, 1);
  const int w = 23, h = 17, ch = 3;
  std::vector<float> a(w * h * ch), b(w * h * ch);
  for (std::size_t i = 0; i < a.size(); ++i) {
    a[i] = u(rng);
    b[i] = std::min(1.0f, std::max(0.0f, a[i] + 0.2f * (u(rng) - 0.5f)));
  }
  // Identical images: each window's numerator and denominator are the same double ops (1 when not contracted,
  // a few ulp apart with FMA), averaged over 273 windows: ~1e-14; 1e-12 leaves 100x.
  CHECK(ssim(a, a, w, h, ch) == Approx(1.0).epsilon(1e-12));
  const double got = ssim(a, b, w, h, ch);
  // Separable against direct 121-tap filtering in double: other summation orders, the variance cancellation
  // (x ~4) and differently rounded weights: ~1e-13 relative; 1e-9 is far above that and still far below what
  // a wrong window, constant or region changes.
  CHECK(got == Approx(reference_ssim(a, b, w, h, ch)).epsilon(1e-9));
  // Range checks (NaN fails both): noise of std 0.058 on a signal of std 0.29 keeps SSIM well under 0.99.
  CHECK(got < 0.99);
  CHECK(got > 0.0);
}

TEST_CASE("a constant render is told apart from one with the view's structure", "[train][metrics]") {
  // Target: a dark object on white covering a tenth of the image; contrast sqrt(0.1 * 0.9) * 0.7 ~ 0.21.
  const int w = 40, h = 30;
  std::vector<float> target(std::size_t(w) * h * 3, 1.0f);
  for (int y = 10; y < 20; ++y)
    for (int x = 15; x < 27; ++x)
      for (int c = 0; c < 3; ++c) target[(std::size_t(y) * w + x) * 3 + c] = 0.3f;
  // Reference contrast in double: mean over pixels and channels of (v - channel mean)^2, square-rooted.
  const double share = 120.0 / 1200.0;
  // The image holds the float 0.3 (1.7e-8 relative off in 1 - 0.3); double sums add ~1e-15: 1e-6 leaves 60x.
  CHECK(rms_contrast(target) == Approx(0.7 * std::sqrt(share * (1 - share))).epsilon(1e-6));
  std::vector<float> white(target.size(), 1.0f), almost_white = white, blurred = target;
  for (std::size_t i = 0; i < almost_white.size(); i += 7) almost_white[i] = 0.99f;  // faint speckle
  for (float& v : blurred) v = 0.5f * v + 0.5f * 0.9f;                               // half the contrast
  // Threshold 0.1 x 0.21 = 0.021: white has contrast 0, the speckle ~0.0035 (6x under), the blur 0.105 (5x over).
  CHECK(is_constant_render(white, target));         // everything transparent over white
  CHECK(is_constant_render(almost_white, target));  // under a tenth of the contrast
  CHECK_FALSE(is_constant_render(blurred, target));
  CHECK_FALSE(is_constant_render(target, target));
  std::vector<float> nan_render = target;
  nan_render[5] = std::nanf("");
  CHECK(is_constant_render(nan_render, target));  // NaN is never a pass
  // The background alone: MSE = share * 0.7^2 over every channel.
  const double dark = 1.0 - double(0.3f);  // the float 0.3 the image holds
  // Both in double on the same floats: 360 equal squares summed, a divide, log10: ~1e-13 relative; 1e-9 is slack.
  CHECK(constant_image_psnr(target, {1, 1, 1}) == Approx(-10 * std::log10(share * dark * dark)).epsilon(1e-9));
}

// PSNR and SSIM on host images.
#include "nerfcl/train/image_metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "nerfcl/util/error.h"

namespace nerfcl {

double mean_squared_error(const std::vector<float>& a, const std::vector<float>& b) {
  require(a.size() == b.size() && !a.empty(), "mean_squared_error: images differ in size or are empty");
  double sum = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double d = static_cast<double>(a[i]) - static_cast<double>(b[i]);
    sum += d * d;
  }
  return sum / static_cast<double>(a.size());
}

double psnr_from_mse_value(double mse) {
  if (!(mse >= 0.0)) return std::numeric_limits<double>::quiet_NaN();
  if (mse == 0.0) return std::numeric_limits<double>::infinity();
  return -10.0 * std::log10(mse);
}

double rms_contrast(const std::vector<float>& rgb) {
  require(!rgb.empty() && rgb.size() % 3 == 0, "rms_contrast: expected a non-empty RGB image");
  const std::size_t pixels = rgb.size() / 3;
  double mean[3] = {0, 0, 0};
  for (std::size_t p = 0; p < pixels; ++p)
    for (int c = 0; c < 3; ++c) mean[c] += rgb[p * 3 + c];
  for (double& m : mean) m /= double(pixels);
  double sum = 0.0;
  for (std::size_t p = 0; p < pixels; ++p)
    for (int c = 0; c < 3; ++c) {
      const double d = double(rgb[p * 3 + c]) - mean[c];
      sum += d * d;
    }
  return std::sqrt(sum / double(rgb.size()));
}

bool is_constant_render(const std::vector<float>& render, const std::vector<float>& target) {
  require(render.size() == target.size(), "is_constant_render: images differ in size");
  // NaN contrast (a NaN render) compares false, so it is reported as constant too.
  return !(rms_contrast(render) >= kConstantImageContrastRatio * rms_contrast(target));
}

double constant_image_psnr(const std::vector<float>& target, const std::array<float, 3>& colour) {
  require(!target.empty() && target.size() % 3 == 0, "constant_image_psnr: expected a non-empty RGB image");
  std::vector<float> flat(target.size());
  for (std::size_t i = 0; i < flat.size(); ++i) flat[i] = colour[i % 3];
  return psnr_from_mse_value(mean_squared_error(flat, target));
}

double ssim(const std::vector<float>& a, const std::vector<float>& b, int width, int height, int channels) {
  require(width > 0 && height > 0 && channels > 0, "ssim: bad image size");
  require(a.size() == b.size() && a.size() == static_cast<std::size_t>(width) * height * channels,
          "ssim: images differ in size");
  // Window: 11 taps, sigma 1.5, normalised; clipped for tiny images.
  const int taps = std::min({11, width, height});
  std::vector<double> kernel(static_cast<std::size_t>(taps));
  double total = 0.0;
  for (int i = 0; i < taps; ++i) {
    const double x = i - (taps - 1) / 2.0;
    kernel[static_cast<std::size_t>(i)] = std::exp(-x * x / (2.0 * 1.5 * 1.5));
    total += kernel[static_cast<std::size_t>(i)];
  }
  for (double& k : kernel) k /= total;
  const double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
  const int out_w = width - taps + 1, out_h = height - taps + 1;

  // Separable filtering of x, y, x^2, y^2, xy: rows first, then columns, valid region only.
  double ssim_sum = 0.0;
  std::vector<double> row(static_cast<std::size_t>(out_w) * height * 5);
  for (int c = 0; c < channels; ++c) {
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < out_w; ++x) {
        double s[5] = {0, 0, 0, 0, 0};
        for (int k = 0; k < taps; ++k) {
          const std::size_t idx = (static_cast<std::size_t>(y) * width + x + k) * channels + c;
          const double va = a[idx], vb = b[idx], w = kernel[static_cast<std::size_t>(k)];
          s[0] += w * va;
          s[1] += w * vb;
          s[2] += w * va * va;
          s[3] += w * vb * vb;
          s[4] += w * va * vb;
        }
        for (int m = 0; m < 5; ++m) row[(static_cast<std::size_t>(y) * out_w + x) * 5 + m] = s[m];
      }
    double channel_sum = 0.0;
    for (int y = 0; y < out_h; ++y)
      for (int x = 0; x < out_w; ++x) {
        double s[5] = {0, 0, 0, 0, 0};
        for (int k = 0; k < taps; ++k)
          for (int m = 0; m < 5; ++m)
            s[m] += kernel[static_cast<std::size_t>(k)] * row[(static_cast<std::size_t>(y + k) * out_w + x) * 5 + m];
        const double mu_a = s[0], mu_b = s[1];
        const double var_a = s[2] - mu_a * mu_a, var_b = s[3] - mu_b * mu_b, cov = s[4] - mu_a * mu_b;
        channel_sum +=
            ((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / ((mu_a * mu_a + mu_b * mu_b + c1) * (var_a + var_b + c2));
      }
    ssim_sum += channel_sum / (static_cast<double>(out_w) * out_h);
  }
  return ssim_sum / channels;
}

}  // namespace nerfcl

// Background compositing and box-filter downscaling (see image_ops.h for the formulas). Sums are
// accumulated in double so the mean of a K x K block does not depend on summation order.
#include "nerfcl/data/image_ops.h"

#include "nerfcl/data/conventions.h"
#include "nerfcl/util/error.h"

namespace nerfcl {

std::vector<float> composite_to_rgb(const Image& image, const std::array<float, 3>& background) {
  const int c = image.channels;
  require(c >= 1 && c <= 4, "composite_to_rgb: " + std::to_string(c) + " channels; 1 to 4 are supported");
  const std::size_t pixels = static_cast<std::size_t>(image.width) * image.height;
  require(image.data.size() == pixels * c, "composite_to_rgb: data size does not match the image shape");
  std::vector<float> rgb(pixels * 3);
  const bool has_alpha = c == 2 || c == 4;
  const int color_channels = c >= 3 ? 3 : 1;  // gray (1 or 2 channels) is replicated to RGB
  for (std::size_t p = 0; p < pixels; ++p) {
    const float* px = &image.data[p * c];
    const float alpha = has_alpha ? px[c - 1] : 1.0f;
    for (int k = 0; k < 3; ++k) {
      const float value = px[color_channels == 3 ? k : 0];
      rgb[p * 3 + k] = has_alpha ? composite_over_background(value, alpha, background[k]) : value;
    }
  }
  return rgb;
}

Image downscale_box(const Image& image, int factor, const std::string& what) {
  if (factor < 1) throw Error(what + ": downscale factor must be >= 1, got " + std::to_string(factor));
  if (image.width % factor != 0 || image.height % factor != 0)
    throw Error(what + ": downscale " + std::to_string(factor) + " does not divide the image size " +
                std::to_string(image.width) + "x" + std::to_string(image.height));
  const int c = image.channels;
  require(image.data.size() == static_cast<std::size_t>(image.width) * image.height * c,
          what + ": data size does not match the image shape");
  if (factor == 1) return image;
  Image out;
  out.width = image.width / factor;
  out.height = image.height / factor;
  out.channels = c;
  out.data.resize(static_cast<std::size_t>(out.width) * out.height * c);
  const bool has_alpha = c == 2 || c == 4;
  const int color_channels = has_alpha ? c - 1 : c;
  const double block = static_cast<double>(factor) * factor;
  std::vector<double> sum(static_cast<std::size_t>(c));
  for (int y = 0; y < out.height; ++y) {
    for (int x = 0; x < out.width; ++x) {
      std::fill(sum.begin(), sum.end(), 0.0);
      for (int dy = 0; dy < factor; ++dy) {
        const float* row = &image.data[(static_cast<std::size_t>(y * factor + dy) * image.width + x * factor) * c];
        for (int dx = 0; dx < factor; ++dx) {
          const float* px = row + static_cast<std::size_t>(dx) * c;
          const double alpha = has_alpha ? px[c - 1] : 1.0;
          for (int k = 0; k < color_channels; ++k) sum[k] += has_alpha ? px[k] * alpha : px[k];
          if (has_alpha) sum[c - 1] += alpha;
        }
      }
      float* dst = &out.data[(static_cast<std::size_t>(y) * out.width + x) * c];
      if (has_alpha) {
        // C = sum(c a) / sum(a), A = sum(a) / K^2; fully transparent blocks get colour 0.
        const double alpha_sum = sum[c - 1];
        for (int k = 0; k < color_channels; ++k)
          dst[k] = alpha_sum > 0.0 ? static_cast<float>(sum[k] / alpha_sum) : 0.0f;
        dst[c - 1] = static_cast<float>(alpha_sum / block);
      } else {
        for (int k = 0; k < c; ++k) dst[k] = static_cast<float>(sum[k] / block);
      }
    }
  }
  return out;
}

}  // namespace nerfcl

// Frame sharpness and the per-window choice (see sharpness.h).
#include "nerfcl/capture/sharpness.h"

#include "nerfcl/util/error.h"

namespace nerfcl {

std::vector<float> grey_of(const Image& image) {
  require(image.channels >= 1 && image.channels <= 4, "grey image: unsupported channel count");
  const std::size_t pixels = static_cast<std::size_t>(image.width) * static_cast<std::size_t>(image.height);
  require(image.data.size() == pixels * static_cast<std::size_t>(image.channels), "grey image: wrong data size");
  std::vector<float> out(pixels);
  for (std::size_t p = 0; p < pixels; ++p) {
    const float* c = image.data.data() + p * static_cast<std::size_t>(image.channels);
    out[p] = image.channels >= 3 ? 0.299f * c[0] + 0.587f * c[1] + 0.114f * c[2] : c[0];
  }
  return out;
}

double laplacian_variance(const std::vector<float>& grey, int width, int height) {
  require(width >= 3 && height >= 3, "Laplacian variance: the image must be at least 3 x 3");
  require(grey.size() == static_cast<std::size_t>(width) * static_cast<std::size_t>(height),
          "Laplacian variance: grey size does not match width x height");
  const auto laplacian = [&](int x, int y) {
    const float* g = grey.data() + static_cast<std::size_t>(y) * width + x;
    return double(g[-1]) + g[1] + g[-width] + g[width] - 4.0 * g[0];
  };
  // Two passes (the mean, then the mean squared deviation), so no cancellation between large sums.
  const double n = double(width - 2) * double(height - 2);
  double sum = 0;
  for (int y = 1; y < height - 1; ++y)
    for (int x = 1; x < width - 1; ++x) sum += laplacian(x, y);
  const double mean = sum / n;
  double deviations = 0;
  for (int y = 1; y < height - 1; ++y)
    for (int x = 1; x < width - 1; ++x) deviations += (laplacian(x, y) - mean) * (laplacian(x, y) - mean);
  return deviations / n;
}

std::vector<std::size_t> sharpest_per_window(const std::vector<double>& scores, int count) {
  require(count >= 1, "frame choice: the number of frames to keep must be at least 1");
  const std::size_t n = scores.size();
  std::vector<std::size_t> out;
  if (static_cast<std::size_t>(count) >= n) {
    for (std::size_t i = 0; i < n; ++i) out.push_back(i);
    return out;
  }
  const std::size_t windows = static_cast<std::size_t>(count);
  for (std::size_t k = 0; k < windows; ++k) {
    const std::size_t begin = k * n / windows, end = (k + 1) * n / windows;
    std::size_t best = begin;
    for (std::size_t i = begin + 1; i < end; ++i)
      if (scores[i] > scores[best]) best = i;
    out.push_back(best);
  }
  return out;
}

}  // namespace nerfcl

// A five-stop colour ramp for depth maps.
#include "nerfcl/train/depth_colormap.h"

#include <algorithm>
#include <cmath>

namespace nerfcl {

std::vector<float> colorize_depth(const std::vector<float>& depth, const std::vector<float>& acc, float near_plane,
                                  float far_plane, float min_acc) {
  // Stops of a jet-like ramp: dark blue, cyan, green, yellow, red.
  static const float stops[5][3] = {
      {0.0f, 0.0f, 0.5f}, {0.0f, 0.8f, 1.0f}, {0.1f, 0.9f, 0.1f}, {1.0f, 0.9f, 0.0f}, {0.8f, 0.0f, 0.0f}};
  std::vector<float> rgb(depth.size() * 3, 0.0f);
  const float range = std::max(far_plane - near_plane, 1e-6f);
  for (std::size_t i = 0; i < depth.size(); ++i) {
    if (!(acc[i] >= min_acc)) continue;  // background (or NaN) stays black
    const float surface = depth[i] / acc[i];
    const float x = std::clamp((surface - near_plane) / range, 0.0f, 1.0f) * 4.0f;
    const int k = std::min(static_cast<int>(x), 3);
    const float f = x - static_cast<float>(k);
    for (int c = 0; c < 3; ++c) rgb[i * 3 + c] = stops[k][c] * (1 - f) + stops[k + 1][c] * f;
  }
  return rgb;
}

}  // namespace nerfcl

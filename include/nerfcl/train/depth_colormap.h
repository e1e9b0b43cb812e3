// Depth maps as pictures: expected depth normalised to [near, far] through a colour ramp, black
// where the ray hit nothing (opacity below a threshold).
#pragma once

#include <vector>

namespace nerfcl {

// rgb [H*W*3] from depth [H*W] and acc [H*W]: the depth is first divided by acc (the expected depth of
// the surface given that the ray hit), then mapped near -> blue ... far -> red.
std::vector<float> colorize_depth(const std::vector<float>& depth, const std::vector<float>& acc, float near_plane,
                                  float far_plane, float min_acc = 0.05f);

}  // namespace nerfcl

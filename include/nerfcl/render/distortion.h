// The distortion loss on each ray's compositing weights (mip-NeRF 360): it is small when a ray's weight
// sits in one short interval and grows with weight spread along the ray (fog, floaters in front of the
// surface). kernels/render/distortion.cl states the loss and its derivative.
#pragma once

#include <cstddef>

#include "nerfcl/render/samplers.h"

namespace nerfcl {

// How depths t map to the normalised distance s in [0, 1] the loss measures in.
enum class DistortionSpace {
  Linear,   // s = (t - near) / (far - near): bounded scenes
  Inverse,  // s = (1/near - 1/t) / (1/near - 1/far): contracted, unbounded scenes (needs near > 0)
};

struct DistortionParams {
  DistortionSpace space = DistortionSpace::Linear;
  float near = 0, far = 1;  // the depth bounds s is normalised over (near < far)
  float scale = 1;          // loss weight over the batch's rays: loss[r] = scale L_r
};

// Per ray r: grad_weights[s] = scale dL_r/dw_s at its packed samples (t, delta [S] as the march writes them,
// weights [S] from composite_forward), for composite_backward, and loss[r] = scale L_r when loss is given
// (nullptr: not computed into anything; training needs the gradient alone). Rays whose layout leaves the
// sample buffers get a NaN loss.
void distortion_loss(Context& context, const SampleLayout& layout, const RayBuffers& rays_in, std::size_t rays,
                     const DeviceBuffer<float>& t, const DeviceBuffer<float>& delta, const DeviceBuffer<float>& weights,
                     const DistortionParams& params, DeviceBuffer<float>& grad_weights,
                     DeviceBuffer<float>* loss = nullptr);

}  // namespace nerfcl

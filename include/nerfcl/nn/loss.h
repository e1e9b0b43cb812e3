// Photometric loss: target pixels gathered from the image stack, MSE with its gradient, PSNR.
#pragma once

#include <array>
#include <cstddef>

#include "nerfcl/cl/context.h"

namespace nerfcl {

// target[r*3 + c] = images[pixel_ids[r]*3 + c]; images is [N*H*W*3] (global pixel ids, as rays_generate).
// Ids past the stack give NaN targets.
void gather_pixels(Context& context, const DeviceBuffer<float>& images, const DeviceBuffer<cl_uint>& pixel_ids,
                   std::size_t rays, DeviceBuffer<float>& target);

// The same pixels over a random colour per ray (see loss.cl): b_r ~ U[0,1)^3 keyed by (seed, step,
// first_ray + r), first_ray being the index of ray 0 in the step's global batch (data-parallel ranks),
// target = images[p] + (1 - alpha[p]) (b_r - stored_background), background[r*3 + c] = b_r,c.
// alpha is [N*H*W]; stored_background is the colour the images were composited over at load.
void gather_pixels_random_background(Context& context, const DeviceBuffer<float>& images,
                                     const DeviceBuffer<float>& alpha, const DeviceBuffer<cl_uint>& pixel_ids,
                                     std::size_t rays, const std::array<float, 3>& stored_background, cl_uint seed,
                                     cl_uint step, DeviceBuffer<float>& target, DeviceBuffer<float>& background,
                                     cl_uint first_ray = 0);

// Work-group size of the loss reduction: this, or the largest power of two below it that the device
// allows (Context::group_size_for); fixed per device, so the summation order is too.
constexpr std::size_t kLossGroupSize = 256;

// Scratch of mse_loss: one partial sum per work-group of the first reduction stage.
struct LossWorkspace {
  DeviceBuffer<float> partials;  // [group size]
  LossWorkspace() = default;
  explicit LossWorkspace(Context& context);
};

// loss_out[loss_index] = mean over R*3 of (pred - target)^2, reduced on the device by a fixed tree
// (deterministic, no atomics); grad[i] = grad_scale * 2 (pred - target) / (3R). Shapes: pred, target,
// grad [R*3]. The host reads loss_out when it wants to (several steps may share one buffer).
void mse_loss(Context& context, const DeviceBuffer<float>& pred, const DeviceBuffer<float>& target, std::size_t rays,
              float grad_scale, DeviceBuffer<float>& grad, DeviceBuffer<float>& loss_out, std::size_t loss_index,
              LossWorkspace& workspace);

// PSNR in dB of an MSE on [0, 1] images: -10 log10(mse); +inf for mse = 0, NaN for mse < 0 or NaN.
double psnr_from_mse(double mse);

}  // namespace nerfcl

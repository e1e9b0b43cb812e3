// Supersampled pixels (kernels/render/supersample.cl): a pixel traced as K = s^2 rays takes their mean; the
// mean's derivative hands each ray 1/K of its pixel's gradient.
#pragma once

#include <cstddef>

#include "nerfcl/cl/context.h"

namespace nerfcl {

// The most rays per pixel side (s): K = s^2 <= 16 rays per pixel.
constexpr int kMaxSupersample = 4;

// out[c q + ch] = mean over i < per_pixel of in[c (per_pixel q + i) + ch], q < pixels, ch < channels.
// Shapes: in [pixels*per_pixel*channels], out [pixels*channels].
void subpixel_mean(Context& context, const DeviceBuffer<float>& in, std::size_t pixels, std::size_t per_pixel,
                   std::size_t channels, DeviceBuffer<float>& out);

// out[c (per_pixel q + i) + ch] = scale * in[c q + ch]: scale = 1 / per_pixel is the derivative of subpixel_mean,
// scale = 1 copies a pixel's value to each of its rays. Shapes: in [pixels*channels], out [pixels*per_pixel*channels].
void subpixel_spread(Context& context, const DeviceBuffer<float>& in, std::size_t pixels, std::size_t per_pixel,
                     std::size_t channels, float scale, DeviceBuffer<float>& out);

}  // namespace nerfcl

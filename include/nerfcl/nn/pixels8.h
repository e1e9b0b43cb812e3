// Training images stored on the device as the 8-bit levels their files held (kernels/nn/pixels8.cl):
// 4 bytes per RGBA pixel, 3 per RGB pixel, instead of 16 / 12 as floats, with targets gathered bit for bit
// equal to the float path's (gather_pixels, gather_pixels_random_background in nn/loss.h).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "nerfcl/cl/context.h"
#include "nerfcl/data/scene.h"

namespace nerfcl {

// The float a loader decodes 8-bit level k to (data/image_io.cpp): k / 255, rounded once.
inline float level_value(int k) { return static_cast<float>(k) / 255.0f; }
// level_value for k = 0 .. 255: the table the gather kernels read.
std::vector<float> level_table();

// A view's pixels as levels, channels per pixel (3: c_r c_g c_b; 4 with alpha: straight colour and a), when
// every stored value is exactly what pixels8.cl rebuilds from them: rgb = level_value(c) without alpha,
// composite_over_background(level_value(c), level_value(a), background) with it, and alpha = level_value(a).
// Empty when any pixel is not (a box-downscaled or float image): that view must stay float.
std::optional<std::vector<std::uint8_t>> encode_levels(const View& view, const std::array<float, 3>& background);

// The stored colours of pixel_ids[0, rays) from a stack of levels (as gather_pixels from floats).
// pixels [N * channels], levels [256] (level_table), background: the load's (Scene::background).
void gather_pixels8(Context& context, const DeviceBuffer<cl_uchar>& pixels, int channels,
                    const DeviceBuffer<float>& levels, const std::array<float, 3>& background,
                    const DeviceBuffer<cl_uint>& pixel_ids, std::size_t rays, DeviceBuffer<float>& target);
// gather_pixels_random_background from levels with alpha (channels = 4).
void gather_pixels8_random_background(Context& context, const DeviceBuffer<cl_uchar>& pixels, int channels,
                                      const DeviceBuffer<float>& levels, const DeviceBuffer<cl_uint>& pixel_ids,
                                      std::size_t rays, const std::array<float, 3>& stored_background, cl_uint seed,
                                      cl_uint step, DeviceBuffer<float>& target, DeviceBuffer<float>& background,
                                      cl_uint first_ray = 0);

}  // namespace nerfcl

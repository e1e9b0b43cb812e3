// Host routines of kernels/render/supersample.cl: shape checks and launches.
#include "nerfcl/render/supersample.h"

#include "render_checks.h"

namespace nerfcl {

namespace {
// Checks the shapes of one mean or spread and returns {pixels, per_pixel, channels} as kernel arguments.
struct GroupShape {
  cl_uint pixels, per_pixel, channels;
};
GroupShape group_shape(const char* routine, const DeviceBuffer<float>& grouped, const DeviceBuffer<float>& single,
                       std::size_t pixels, std::size_t per_pixel, std::size_t channels) {
  require(per_pixel >= 1 && per_pixel <= std::size_t(kMaxSupersample) * kMaxSupersample,
          std::string(routine) + ": " + std::to_string(per_pixel) + " rays per pixel (1 to " +
              std::to_string(kMaxSupersample * kMaxSupersample) + ")");
  require(channels >= 1, std::string(routine) + ": no channels");
  detail::to_uint(routine, "values", pixels * per_pixel * channels);  // every index the kernels form fits
  detail::require_size(routine, grouped, pixels * per_pixel * channels);
  detail::require_size(routine, single, pixels * channels);
  return {static_cast<cl_uint>(pixels), static_cast<cl_uint>(per_pixel), static_cast<cl_uint>(channels)};
}
}  // namespace

void subpixel_mean(Context& context, const DeviceBuffer<float>& in, std::size_t pixels, std::size_t per_pixel,
                   std::size_t channels, DeviceBuffer<float>& out) {
  const GroupShape shape = group_shape("subpixel_mean", in, out, pixels, per_pixel, channels);
  if (pixels == 0) return;
  context.run(context.kernel("render/supersample.cl", "subpixel_mean"),
              {pixels * channels, context.default_local_size()}, in, shape.pixels, shape.per_pixel, shape.channels,
              out);
}

void subpixel_spread(Context& context, const DeviceBuffer<float>& in, std::size_t pixels, std::size_t per_pixel,
                     std::size_t channels, float scale, DeviceBuffer<float>& out) {
  const GroupShape shape = group_shape("subpixel_spread", out, in, pixels, per_pixel, channels);
  if (pixels == 0) return;
  context.run(context.kernel("render/supersample.cl", "subpixel_spread"),
              {pixels * per_pixel * channels, context.default_local_size()}, in, shape.pixels, shape.per_pixel,
              shape.channels, scale, out);
}

}  // namespace nerfcl

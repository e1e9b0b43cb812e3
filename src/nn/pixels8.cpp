// Host side of 8-bit training pixels: the exactness check that lets a view be stored as levels, and the
// gathers of kernels/nn/pixels8.cl.
#include "nerfcl/nn/pixels8.h"

#include <cmath>
#include <cstring>
#include <string>

#include "nerfcl/data/conventions.h"

namespace nerfcl {

namespace {
bool same_bits(float a, float b) { return std::memcmp(&a, &b, sizeof(float)) == 0; }

// The level whose value is v, if one is (bit for bit).
std::optional<std::uint8_t> level_of(float v) {
  if (!(v >= 0.0f && v <= 1.0f)) return std::nullopt;
  const long k = std::lround(double(v) * 255.0);
  if (!same_bits(level_value(static_cast<int>(k)), v)) return std::nullopt;
  return static_cast<std::uint8_t>(k);
}

void require_rays(const char* routine, std::size_t rays, const DeviceBuffer<cl_uint>& ids,
                  const DeviceBuffer<float>& out) {
  require(rays <= UINT32_MAX / 3, std::string(routine) + ": too many rays");
  require(ids.size() >= rays && out.size() >= rays * 3, std::string(routine) + ": '" + ids.name() + "' or '" +
                                                            out.name() + "' is too small for " + std::to_string(rays) +
                                                            " rays");
}
}  // namespace

std::vector<float> level_table() {
  std::vector<float> table(256);
  for (int k = 0; k < 256; ++k) table[static_cast<std::size_t>(k)] = level_value(k);
  return table;
}

std::optional<std::vector<std::uint8_t>> encode_levels(const View& view, const std::array<float, 3>& background) {
  const std::size_t pixels = view.rgb.size() / 3;
  const bool alpha = !view.alpha.empty();
  const std::size_t channels = alpha ? 4 : 3;
  std::vector<std::uint8_t> out(pixels * channels);
  for (std::size_t p = 0; p < pixels; ++p) {
    std::uint8_t* px = &out[p * channels];
    if (!alpha) {
      for (int k = 0; k < 3; ++k) {
        const std::optional<std::uint8_t> level = level_of(view.rgb[p * 3 + std::size_t(k)]);
        if (!level) return std::nullopt;
        px[k] = *level;
      }
      continue;
    }
    const std::optional<std::uint8_t> a = level_of(view.alpha[p]);
    if (!a) return std::nullopt;
    px[3] = *a;
    const float av = level_value(*a);
    for (int k = 0; k < 3; ++k) {
      const float stored = view.rgb[p * 3 + std::size_t(k)];
      // The straight colour the composite came from (any level when a = 0: the composite is the background).
      long c = 0;
      if (*a > 0) c = std::lround(double(uncomposite_from_background(stored, av, background[std::size_t(k)])) * 255.0);
      if (c < 0 || c > 255) return std::nullopt;
      if (!same_bits(composite_over_background(level_value(int(c)), av, background[std::size_t(k)]), stored))
        return std::nullopt;
      px[k] = static_cast<std::uint8_t>(c);
    }
  }
  return out;
}

void gather_pixels8(Context& context, const DeviceBuffer<cl_uchar>& pixels, int channels,
                    const DeviceBuffer<float>& levels, const std::array<float, 3>& background,
                    const DeviceBuffer<cl_uint>& pixel_ids, std::size_t rays, DeviceBuffer<float>& target) {
  require(channels == 3 || channels == 4, "gather_pixels8: 3 or 4 channels");
  require(levels.size() == 256, "gather_pixels8: the level table has 256 entries");
  require_rays("gather_pixels8", rays, pixel_ids, target);
  const cl_ulong n_pixels = pixels.size() / static_cast<std::size_t>(channels);
  context.run(context.kernel("nn/pixels8.cl", "gather_pixels8"), {rays, context.default_local_size()}, pixels,
              static_cast<cl_uint>(channels), levels, n_pixels, background[0], background[1], background[2], pixel_ids,
              static_cast<cl_uint>(rays), target);
}

void gather_pixels8_random_background(Context& context, const DeviceBuffer<cl_uchar>& pixels, int channels,
                                      const DeviceBuffer<float>& levels, const DeviceBuffer<cl_uint>& pixel_ids,
                                      std::size_t rays, const std::array<float, 3>& stored_background, cl_uint seed,
                                      cl_uint step, DeviceBuffer<float>& target, DeviceBuffer<float>& background,
                                      cl_uint first_ray) {
  require(channels == 4, "gather_pixels8_random_background: random backgrounds need alpha (4 channels)");
  require(levels.size() == 256, "gather_pixels8_random_background: the level table has 256 entries");
  require_rays("gather_pixels8_random_background", rays, pixel_ids, target);
  require(background.size() >= rays * 3, "gather_pixels8_random_background: '" + background.name() + "' too small");
  const cl_ulong n_pixels = pixels.size() / 4;
  context.run(context.kernel("nn/pixels8.cl", "gather_pixels8_random_background"), {rays, context.default_local_size()},
              pixels, static_cast<cl_uint>(channels), levels, n_pixels, pixel_ids, static_cast<cl_uint>(rays),
              first_ray, seed, step, stored_background[0], stored_background[1], stored_background[2], target,
              background);
}

}  // namespace nerfcl

// Training targets from 8-bit pixel levels: the twins of loss.cl's gather kernels for a split stored as
// the levels its image files held (4 bytes per pixel with alpha, 3 without, instead of 16 or 12), giving
// the same floats the loaders give.
//
// A pixel is (c_r, c_g, c_b[, a]) levels; levels[k] is the float a loader decodes level k to (value / 255,
// rounded once on the host, so no device division is involved). Its stored colour is
//   rgb_c = levels[c_c]                                      without alpha
//   rgb_c = levels[c_c] · a + background_c · (1 - a)         with a = levels[c_a] (straight colour over
//                                                            the load's background, conventions.h)
// computed without contraction into fma, in the host's order, so it equals the loaders' float bit for bit
// (the host checks that every pixel does before it stores a split this way: scene_device.cpp).

// The composite of conventions.h's composite_over_background, operation for operation.
static inline float pixels8_composite(const float c, const float a, const float background) {
#pragma OPENCL FP_CONTRACT OFF
  const float over = c * a;
  const float behind = background * (1.0f - a);
  return over + behind;
}

// Stored colour channel k of pixel p (the rule above); alpha of pixel p in *a (1 without alpha).
static inline float pixels8_colour(__global const uchar* pixels, const uint channels, __constant float* levels,
                                   const ulong p, const uint k, const float background, float* a) {
  __global const uchar* px = pixels + p * channels;
  const float c = levels[px[k]];
  if (channels == 3u) {
    *a = 1.0f;
    return c;
  }
  *a = levels[px[3]];
  return pixels8_composite(c, *a, background);
}

// gather_pixels8: target[3r + k] = stored colour k of pixel p = pixel_ids[r] (NaN when p >= n_pixels), as
// gather_pixels. Shapes: pixels [n_pixels * channels], levels [256], pixel_ids [rays], target [rays * 3].
__kernel void gather_pixels8(__global const uchar* pixels, const uint channels, __constant float* levels,
                             const ulong n_pixels, const float bg_r, const float bg_g, const float bg_b,
                             __global const uint* pixel_ids, const uint rays, __global float* target) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint p = pixel_ids[r];
  const int valid = (ulong)p < n_pixels;
  const float stored_bg[3] = {bg_r, bg_g, bg_b};
  for (uint k = 0; k < 3; ++k) {
    float a;
    target[3 * r + k] = valid ? pixels8_colour(pixels, channels, levels, p, k, stored_bg[k], &a) : NAN;
  }
}

// gather_pixels8_random_background: gather_pixels_random_background's target from the stored colour above,
//   target[3r + k] = stored_k + (1 - a) (b_r,k - bg_k),  background[3r + k] = b_r,k,
// b_r from Philox (seed, NERFCL_STREAM_BACKGROUND, step, first_ray + r, 0, 0) as there; written as loss.cl
// writes it, so the two kernels round alike. Shapes: as gather_pixels8, background [rays * 3]; channels = 4.
__kernel void gather_pixels8_random_background(__global const uchar* pixels, const uint channels,
                                               __constant float* levels, const ulong n_pixels,
                                               __global const uint* pixel_ids, const uint rays, const uint first_ray,
                                               const uint seed, const uint step_index, const float bg_r,
                                               const float bg_g, const float bg_b, __global float* target,
                                               __global float* background) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint p = pixel_ids[r];
  const int valid = (ulong)p < n_pixels;
  const nerfcl_u32x4 bits = nerfcl_random4(seed, NERFCL_STREAM_BACKGROUND, step_index, first_ray + r, 0u, 0u);
  const float b[3] = {nerfcl_uniform01(bits.x), nerfcl_uniform01(bits.y), nerfcl_uniform01(bits.z)};
  const float stored_bg[3] = {bg_r, bg_g, bg_b};
  for (uint k = 0; k < 3; ++k) {
    float a = 1.0f;
    const float stored = valid ? pixels8_colour(pixels, channels, levels, p, k, stored_bg[k], &a) : NAN;
    const float transparency = valid ? 1.0f - a : NAN;
    target[3 * r + k] = valid ? stored + transparency * (b[k] - stored_bg[k]) : NAN;
    background[3 * r + k] = b[k];
  }
}

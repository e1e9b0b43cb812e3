// Supersampled pixels: a pixel traced as K = s^2 rays (rays_generate_subpixels / rays_generate_range with
// side s) has the mean of its rays' values as its value, the box filter a stored pixel already is.
// Forward (subpixel_mean) and its derivative (subpixel_spread with scale 1/K) sit side by side; the same
// spread with scale 1 hands a pixel's random background colour to each of its rays.

// subpixel_mean: out[c q + ch] = (1/K) sum_{i=0}^{K-1} in[c (K q + i) + ch] for q < pixels, ch < channels,
// summed in the order i = 0, 1, ... in float (K <= 16: the sum's rounding is <= (K - 1) u |values|, u = 2^-24),
// then multiplied by 1/K (exact for K a power of two). NaN in any ray gives NaN for its pixel.
// Shapes: in [pixels*K*channels], out [pixels*channels]; one work-item per output value.
__kernel void subpixel_mean(__global const float* in, const uint pixels, const uint per_pixel, const uint channels,
                            __global float* out) {
  const uint e = get_global_id(0);
  if (e >= pixels * channels) return;
  const uint q = e / channels, ch = e % channels;
  float sum = 0.0f;
  for (uint i = 0; i < per_pixel; ++i) sum += in[(size_t)channels * (per_pixel * q + i) + ch];
  out[e] = sum * (1.0f / (float)per_pixel);
}

// subpixel_spread: out[c (K q + i) + ch] = scale in[c q + ch]. Derivative of subpixel_mean: for
// m = (1/K) sum_i x_i, dL/dx_i = (1/K) dL/dm (scale = 1/K); scale = 1 copies a per-pixel value to its rays.
// Shapes: in [pixels*channels], out [pixels*K*channels]; one work-item per output value.
__kernel void subpixel_spread(__global const float* in, const uint pixels, const uint per_pixel, const uint channels,
                              const float scale, __global float* out) {
  const uint e = get_global_id(0);
  if (e >= pixels * per_pixel * channels) return;
  const uint ray = e / channels, ch = e % channels;
  out[e] = scale * in[(size_t)channels * (ray / per_pixel) + ch];
}

// Photometric loss: target gathering and the MSE with its gradient, reduced by a fixed two-stage tree
// (the work-group size and the grid are functions of the element count only, so the sum is
// deterministic and needs no atomics).

// gather_pixels: target[3r + c] = images[3 p + c], p = pixel_ids[r]; NaN when p >= n_pixels.
// Shapes: images [n_pixels*3], pixel_ids [rays], target [rays*3].
__kernel void gather_pixels(__global const float* images, const ulong n_pixels, __global const uint* pixel_ids,
                            const uint rays, __global float* target) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint p = pixel_ids[r];
  const int valid = (ulong)p < n_pixels;
  for (uint c = 0; c < 3; ++c) target[3 * r + c] = valid ? images[(size_t)p * 3 + c] : NAN;
}

// gather_pixels_random_background: the pixel over a random colour b_r instead of the one it was stored over.
//   b_r = U[0, 1)^3 from Philox (seed, NERFCL_STREAM_BACKGROUND, step, first_ray + r, 0, 0): keyed by the
//   ray's index in the step's global batch (first_ray = this rank's first ray in a data-parallel run)
//   target[3r + c] = images[3p + c] + (1 - alpha[p]) (b_r,c - bg_c),  p = pixel_ids[r]
// Exact because a stored pixel is premultiplied colour + (1 - alpha) bg (compositing is linear, and the
// box downscale averages both alike). background[3r + c] = b_r,c feeds the composite of ray r, so a
// transparent model can no longer match an RGBA pixel it does not explain (Instant-NGP's training).
// Shapes: images [n_pixels*3], alpha [n_pixels], pixel_ids [rays], target and background [rays*3].
__kernel void gather_pixels_random_background(__global const float* images, __global const float* alpha,
                                              const ulong n_pixels, __global const uint* pixel_ids, const uint rays,
                                              const uint first_ray, const uint seed, const uint step_index, const float bg_r, const float bg_g,
                                              const float bg_b, __global float* target, __global float* background) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint p = pixel_ids[r];
  const int valid = (ulong)p < n_pixels;
  const nerfcl_u32x4 bits = nerfcl_random4(seed, NERFCL_STREAM_BACKGROUND, step_index, first_ray + r, 0u, 0u);
  const float b[3] = {nerfcl_uniform01(bits.x), nerfcl_uniform01(bits.y), nerfcl_uniform01(bits.z)};
  const float stored_bg[3] = {bg_r, bg_g, bg_b};
  const float transparency = valid ? 1.0f - alpha[p] : NAN;
  for (uint c = 0; c < 3; ++c) {
    target[3 * r + c] = valid ? images[(size_t)p * 3 + c] + transparency * (b[c] - stored_bg[c]) : NAN;
    background[3 * r + c] = b[c];
  }
}

#ifndef NERFCL_LOSS_GROUP
#define NERFCL_LOSS_GROUP 256 /* must equal kLossGroupSize on the host */
#endif

// Tree sum of scratch[0..NERFCL_LOSS_GROUP) into scratch[0] (power-of-two group, fixed order).
static inline void loss_group_sum(__local float* scratch) {
  const uint l = get_local_id(0);
  for (uint width = NERFCL_LOSS_GROUP / 2; width > 0; width >>= 1) {
    barrier(CLK_LOCAL_MEM_FENCE);
    if (l < width) scratch[l] += scratch[l + width];
  }
  barrier(CLK_LOCAL_MEM_FENCE);
}

// mse_partial: for e < n (n = 3R), d = pred[e] - target[e], grad[e] = grad_factor d
// (grad_factor = 2 scale / n), and partials[group] = sum of d^2 over the elements e = gid + m*global.
__kernel __attribute__((reqd_work_group_size(NERFCL_LOSS_GROUP, 1, 1))) void mse_partial(
    __global const float* pred, __global const float* target, const uint n, const float grad_factor,
    __global float* grad, __global float* partials) {
  __local float scratch[NERFCL_LOSS_GROUP];
  const uint stride = get_global_size(0);
  float sum = 0.0f;
  for (uint e = get_global_id(0); e < n; e += stride) {
    const float d = pred[e] - target[e];
    grad[e] = grad_factor * d;
    sum += d * d;
  }
  scratch[get_local_id(0)] = sum;
  loss_group_sum(scratch);
  if (get_local_id(0) == 0) partials[get_group_id(0)] = scratch[0];
}

// mse_final: one work-group; loss_out[index] = (sum of partials[0..n_partials)) / n.
__kernel __attribute__((reqd_work_group_size(NERFCL_LOSS_GROUP, 1, 1))) void mse_final(
    __global const float* partials, const uint n_partials, const uint n, __global float* loss_out, const uint index) {
  __local float scratch[NERFCL_LOSS_GROUP];
  float sum = 0.0f;
  for (uint p = get_local_id(0); p < n_partials; p += NERFCL_LOSS_GROUP) sum += partials[p];
  scratch[get_local_id(0)] = sum;
  loss_group_sum(scratch);
  if (get_local_id(0) == 0) loss_out[index] = scratch[0] / (float)n;
}

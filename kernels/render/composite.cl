// Volume rendering over packed samples (Max 1995; NeRF eq. 3), forward and backward, one work-item
// per ray looping over its samples in depth order. Each device function sits beside its derivative.
//
// Forward, for the samples i of a ray (x_i = raw_i + noise_i, sigma_i = act(x_i)):
//   tau_i = sigma_i delta_i                     (optical depth of the sample; 0 when sigma or delta is 0)
//   T_i = exp(-sum_{j<i} tau_j)                 (transmittance from an exclusive cumsum, not a product)
//   alpha_i = 1 - exp(-tau_i) = -expm1(-tau_i),  w_i = T_i alpha_i
//   C = sum_i w_i c_i + (1 - A) bg,  D = sum_i w_i t_i,  A = sum_i w_i
// bg is one colour for every ray (bg_r, bg_g, bg_b), or ray r's own colour ray_background[3r..3r+2]
// when has_ray_background (training over random backgrounds); either way a constant of the ray.
// Backward: T_{i+1} = T_i e^{-tau_i}, so dw_i/dtau_i = T_{i+1}, dw_j/dtau_i = -w_j (j > i), 0 (j < i).
// For any per-sample q_j independent of tau: d(sum_j w_j q_j)/dtau_i = T_{i+1} q_i - sum_{j>i} w_j q_j.
// With upstream gC = dL/dC, gD = dL/dD, gA = dL/dA and g_j = <gC, c_j - bg> + gD t_j + gA:
//   dL/dtau_i = T_{i+1} g_i - S_i,  S_i = sum_{j>i} w_j g_j   (suffix sum, accumulated back to front)
//   dL/draw_i = dL/dtau_i delta_i act'(x_i),  dL/dc_i = w_i gC.
// bg enters only through g_j's constant term, so a per-ray bg changes nothing else in the backward.
// A loss may also depend on the weights themselves (the distortion loss, distortion.cl): with gW_j = dL/dw_j
// given per sample (has_grad_weights), g_j gains + gW_j and the same two lines hold.
// Early termination (eps > 0): samples with T_i < eps get w_i = 0 and zero gradients, and every sum runs
// over the included samples only, which is the exact gradient of the truncated sum.
// Last-sample delta (1e10 |d|, at most 1e30) is finite and tau = 0 whenever sigma = 0 or delta = 0,
// so tau is never inf * 0; tau = inf (huge density) gives alpha = 1, T = 0 downstream, no NaN.

// Gaussian noise on raw density: std * N(0,1) by Box-Muller from (seed, DENSITY_NOISE, step, key, index, 0);
// u1 in (0, 1] so log never sees 0, cospi(2 u2) keeps the angle exact.
static inline float composite_noise(const float std, const uint seed, const uint step_index, const uint key, const uint index) {
  if (std == 0.0f) return 0.0f;
  const nerfcl_u32x4 r = nerfcl_random4(seed, NERFCL_STREAM_DENSITY_NOISE, step_index, key, index, 0u);
  const float u1 = nerfcl_uniform01_open0(r.x), u2 = nerfcl_uniform01(r.y);
  return std * sqrt(-2.0f * log(u1)) * cospi(2.0f * u2);
}

// act and act' (relu, softplus, exp) are density_activation / density_activation_derivative of
// kernels/common/density.cl, in every program's prelude.

// tau = sigma delta, 0 when either is 0 (so inf * 0 never happens) or delta < 0; NaN propagates.
static inline float optical_depth(const float sigma, const float delta) {
  if (isnan(sigma) || isnan(delta)) return sigma + delta;
  return (sigma == 0.0f || delta <= 0.0f) ? 0.0f : sigma * delta;
}
// dtau/dsigma = delta where tau = sigma delta is used, else 0.
static inline float optical_depth_derivative(const float sigma, const float delta) {
  return (sigma == 0.0f || delta <= 0.0f) ? 0.0f : delta;
}

// The colour behind ray r: its own (has_ray_background) or the one shared by every ray.
static inline float3 composite_background(const uint r, const float bg_r, const float bg_g, const float bg_b,
                                          __global const float* ray_background, const int has_ray_background) {
  if (has_ray_background) return vload3(r, ray_background);
  return (float3)(bg_r, bg_g, bg_b);
}

// True when the ray's samples [first, first + count) lie inside a buffer of n_samples.
static inline int composite_layout_valid(const uint first, const uint count, const uint n_samples) {
  return first <= n_samples && count <= n_samples - first;
}

// composite_forward: per ray r, the sums above over its packed samples s = ray_offset[r] + i.
// Shapes: ray_offset, ray_count, keys [rays]; raw_sigma, delta, t, weights [n_samples]; rgb [n_samples*3];
// out_rgb [rays*3], out_depth, out_acc [rays]. depth in units of t. Invalid layouts give NaN ray outputs.
__kernel void composite_forward(__global const uint* ray_offset, __global const uint* ray_count,
                                __global const uint* keys, const uint rays, const uint n_samples,
                                __global const float* raw_sigma, __global const float* rgb, __global const float* delta,
                                __global const float* t, const int activation, const float noise_std, const uint seed,
                                const uint step_index, const float bg_r, const float bg_g, const float bg_b,
                                __global const float* ray_background, const int has_ray_background,
                                const float termination, __global float* out_rgb, __global float* out_depth,
                                __global float* out_acc, __global float* weights) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint first = ray_offset[r], count = ray_count[r], key = keys[r];
  if (!composite_layout_valid(first, count, n_samples)) {
    out_rgb[3 * r] = out_rgb[3 * r + 1] = out_rgb[3 * r + 2] = NAN;
    out_depth[r] = out_acc[r] = NAN;
    return;
  }
  float optical = 0.0f;  // sum_{j<i} tau_j
  float acc = 0.0f, depth = 0.0f;
  float3 colour = (float3)(0.0f);
  for (uint i = 0; i < count; ++i) {
    const uint s = first + i;
    const float transmittance = exp(-optical);
    if (transmittance < termination) {  // T only decreases: every later sample is dropped too
      weights[s] = 0.0f;
      continue;
    }
    const float x = raw_sigma[s] + composite_noise(noise_std, seed, step_index, key, i);
    const float tau = optical_depth(density_activation(x, activation), delta[s]);
    const float w = transmittance * -expm1(-tau);
    weights[s] = w;
    acc += w;
    depth += w * t[s];
    colour += w * (float3)(rgb[3 * s], rgb[3 * s + 1], rgb[3 * s + 2]);
    optical += tau;
  }
  const float behind = 1.0f - acc;
  const float3 bg = composite_background(r, bg_r, bg_g, bg_b, ray_background, has_ray_background);
  out_rgb[3 * r + 0] = colour.x + behind * bg.x;
  out_rgb[3 * r + 1] = colour.y + behind * bg.y;
  out_rgb[3 * r + 2] = colour.z + behind * bg.z;
  out_depth[r] = depth;
  out_acc[r] = acc;
}

// composite_backward: per ray, pass 1 (front to back) recomputes x_i, tau_i, T_{i+1}, w_i exactly as the
// forward and parks T_{i+1} in grad_raw_sigma[s], w_i and delta_i act'(x_i) in grad_sample_rgb[3s..3s+1];
// pass 2 (back to front) accumulates S_i and writes dL/draw_i, dL/dc_i over them. Shapes: as forward, plus
// grad_rgb [rays*3], grad_depth, grad_acc [rays] (read only when has_depth / has_acc), grad_weights
// [n_samples] (read only when has_grad_weights), grad_raw_sigma
// [n_samples], grad_sample_rgb [n_samples*3]. Invalid layouts write nothing.
__kernel void composite_backward(__global const uint* ray_offset, __global const uint* ray_count,
                                 __global const uint* keys, const uint rays, const uint n_samples,
                                 __global const float* raw_sigma, __global const float* rgb,
                                 __global const float* delta, __global const float* t, const int activation,
                                 const float noise_std, const uint seed, const uint step_index, const float bg_r,
                                 const float bg_g, const float bg_b, __global const float* ray_background,
                                 const int has_ray_background, const float termination, __global const float* grad_rgb,
                                 __global const float* grad_depth, const int has_depth, __global const float* grad_acc,
                                 const int has_acc, __global const float* grad_weights, const int has_grad_weights,
                                 __global float* grad_raw_sigma, __global float* grad_sample_rgb) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint first = ray_offset[r], count = ray_count[r], key = keys[r];
  if (!composite_layout_valid(first, count, n_samples)) return;

  // Pass 1: included samples are the first `included` ones (T is non-increasing).
  float optical = 0.0f;
  uint included = 0;
  for (uint i = 0; i < count; ++i) {
    const uint s = first + i;
    const float transmittance = exp(-optical);
    if (transmittance < termination) {
      grad_raw_sigma[s] = 0.0f;
      grad_sample_rgb[3 * s] = grad_sample_rgb[3 * s + 1] = grad_sample_rgb[3 * s + 2] = 0.0f;
      continue;
    }
    included = i + 1;
    const float x = raw_sigma[s] + composite_noise(noise_std, seed, step_index, key, i);
    const float sigma = density_activation(x, activation);
    const float ds = delta[s];
    const float tau = optical_depth(sigma, ds);
    optical += tau;
    grad_raw_sigma[s] = exp(-optical);                      // T_{i+1}
    grad_sample_rgb[3 * s] = transmittance * -expm1(-tau);  // w_i
    grad_sample_rgb[3 * s + 1] = optical_depth_derivative(sigma, ds) * density_activation_derivative(x, activation);
  }

  // Pass 2: g_i = <gC, c_i> + gD t_i + (gA - <gC, bg>) (+ gW_i).
  const float3 g_colour = (float3)(grad_rgb[3 * r], grad_rgb[3 * r + 1], grad_rgb[3 * r + 2]);
  const float g_depth = has_depth ? grad_depth[r] : 0.0f;
  const float3 bg = composite_background(r, bg_r, bg_g, bg_b, ray_background, has_ray_background);
  const float g_constant = (has_acc ? grad_acc[r] : 0.0f) - dot(g_colour, bg);
  float suffix = 0.0f;  // S_i = sum_{j>i} w_j g_j
  for (uint i = included; i-- > 0;) {
    const uint s = first + i;
    const float next_transmittance = grad_raw_sigma[s];
    const float w = grad_sample_rgb[3 * s];
    const float chain = grad_sample_rgb[3 * s + 1];
    const float g = dot(g_colour, (float3)(rgb[3 * s], rgb[3 * s + 1], rgb[3 * s + 2])) + g_depth * t[s] + g_constant +
                    (has_grad_weights ? grad_weights[s] : 0.0f);
    const float grad_tau = next_transmittance * g - suffix;
    suffix += w * g;
    grad_raw_sigma[s] = chain == 0.0f ? 0.0f : grad_tau * chain;
    grad_sample_rgb[3 * s + 0] = w * g_colour.x;
    grad_sample_rgb[3 * s + 1] = w * g_colour.y;
    grad_sample_rgb[3 * s + 2] = w * g_colour.z;
  }
}

// Distortion loss on each ray's weights (mip-NeRF 360, Barron et al. 2022, eq. 15), with its derivative
// with respect to the weights; composite_backward (composite.cl) carries dL/dw on to the densities.
// One work-item per ray looping over its packed samples in depth order.
//
// Sample i of a ray covers depths [t_i, t_i + delta_i / |d|] (delta_i is its world length, d the ray's
// unnormalised direction). Each end maps to a normalised distance s in [0, 1]:
//   linear (bounded scenes):     s(t) = (t - near) / (far - near)
//   inverse (contracted scenes): s(t) = (1/near - 1/t) / (1/near - 1/far)   (mip-NeRF 360's g(t) = 1/t)
// clamped to [0, 1] (t <= 0 maps to 0 in the inverse space), so an interval past far or a huge last delta
// never leaves the unit range. With a_i = s(t_i), b_i = s(t_i + delta_i / |d|), m_i = (a_i + b_i) / 2 and
// width u_i = b_i - a_i:
//   L = sum_i sum_j w_i w_j |m_i - m_j| + (1/3) sum_i w_i^2 u_i
// The march emits disjoint intervals in depth order (b_i <= a_{i+1}, s is monotone), so m is non-decreasing
// and the double sum is
//   2 sum_i w_i (m_i P_i - Q_i),   P_i = sum_{j<i} w_j,  Q_i = sum_{j<i} w_j m_j   (prefix sums)
// Derivative, with the suffix sums P'_i = sum_{j>i} w_j, Q'_i = sum_{j>i} w_j m_j:
//   dL/dw_i = 2 (m_i P_i - Q_i) + 2 (Q'_i - m_i P'_i) + (2/3) w_i u_i
// Both sums are exact running sums (pass 1 front to back parks the prefix term in grad_weights, pass 2 back
// to front adds the suffix term), so nothing is recovered by subtracting totals.
// Outputs are scaled by `scale` (the loss weight over the rays of the batch): loss[r] = scale L_r (written
// only when has_loss: training needs the gradient alone), grad_weights[s] = scale dL_r/dw_s. A NaN weight or
// depth makes the ray's loss and gradients NaN.

#define NERFCL_DISTORTION_LINEAR 0
#define NERFCL_DISTORTION_INVERSE 1

// s(t) of the space above, clamped to [0, 1]; NaN stays NaN (fmin / fmax would drop it).
static inline float distortion_distance(const float t, const int space, const float near, const float far) {
  if (isnan(t)) return t;
  float s;
  if (space == NERFCL_DISTORTION_INVERSE)
    s = t <= 0.0f ? 0.0f : (1.0f / near - 1.0f / t) / (1.0f / near - 1.0f / far);
  else
    s = (t - near) / (far - near);
  return s < 0.0f ? 0.0f : (s > 1.0f ? 1.0f : s);
}

// distortion_loss: shapes ray_offset, ray_count [rays]; directions [rays*3]; t, delta, weights, grad_weights
// [n_samples]; loss [rays] (when has_loss). Rays whose layout leaves the buffers get a NaN loss and write no
// gradient.
__kernel void distortion_loss(__global const uint* ray_offset, __global const uint* ray_count, const uint rays,
                              const uint n_samples, __global const float* directions, __global const float* t,
                              __global const float* delta, __global const float* weights, const int space,
                              const float near, const float far, const float scale, const int has_loss,
                              __global float* loss, __global float* grad_weights) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint first = ray_offset[r], count = ray_count[r];
  if (!(first <= n_samples && count <= n_samples - first)) {
    if (has_loss) loss[r] = NAN;
    return;
  }
  const float3 d = vload3(r, directions);
  const float inv_norm = 1.0f / length(d);  // |d| > 0 for every marched ray; 0 gives inf and then NaN below

  // Pass 1 (front to back): the loss, and the prefix term m_i P_i - Q_i parked in grad_weights[s].
  float prefix_w = 0.0f, prefix_wm = 0.0f, total = 0.0f;
  for (uint i = 0; i < count; ++i) {
    const uint s = first + i;
    const float a = distortion_distance(t[s], space, near, far);
    const float b = distortion_distance(t[s] + delta[s] * inv_norm, space, near, far);
    const float m = 0.5f * (a + b), u = b - a, w = weights[s];
    const float before = m * prefix_w - prefix_wm;
    total += 2.0f * w * before + w * w * u / 3.0f;
    grad_weights[s] = 2.0f * before + 2.0f * w * u / 3.0f;
    prefix_w += w;
    prefix_wm += w * m;
  }
  if (has_loss) loss[r] = scale * total;

  // Pass 2 (back to front): add the suffix term 2 (Q'_i - m_i P'_i) and scale.
  float suffix_w = 0.0f, suffix_wm = 0.0f;
  for (uint i = count; i-- > 0;) {
    const uint s = first + i;
    const float a = distortion_distance(t[s], space, near, far);
    const float b = distortion_distance(t[s] + delta[s] * inv_norm, space, near, far);
    const float m = 0.5f * (a + b), w = weights[s];
    grad_weights[s] = scale * (grad_weights[s] + 2.0f * (suffix_wm - m * suffix_w));
    suffix_w += w;
    suffix_wm += w * m;
  }
}

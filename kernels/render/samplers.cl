// Depth samplers over packed samples: the dense layout, stratified depths, and per-sample points,
// unit view directions and deltas. Randomness comes only from nerfcl_random4 keyed by the ray key.

// layout_dense: ray_offset[r] = r*n, ray_count[r] = n. Shapes: [rays].
__kernel void layout_dense(__global uint* ray_offset, __global uint* ray_count, const uint rays, const uint n) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  ray_offset[r] = r * n;
  ray_count[r] = n;
}

// Depth of sample k of n in [near, far]: near + (far - near) (k + u)/n, u in [0, 1) the position inside
// the bin (0.5 = midpoint), clamped to [near, far] against rounding (by comparisons, so NaN bounds stay
// NaN). Non-decreasing in k for fixed bounds.
static inline float stratified_depth(const float near, const float far, const uint k, const uint n, const float u) {
  const float t = near + (far - near) * (((float)k + u) / (float)n);
  return t < near ? near : (t > far ? far : t);
}

static inline float stratified_u(const int jitter, const uint seed, const uint step_index, const uint key, const uint k) {
  return jitter ? nerfcl_uniform01(nerfcl_random4(seed, NERFCL_STREAM_STRATIFIED, step_index, key, k, 0u).x) : 0.5f;
}

// samples_stratified: t[r*n + k] = stratified_depth(near, far, k, n, u_rk), u_rk from
// (seed, NERFCL_STREAM_STRATIFIED, step, keys[r], k, 0) when jitter, else 0.5. One work-item per sample.
// Shapes: keys [rays], t [rays*n]; t in scene units along d.
__kernel void samples_stratified(__global const uint* keys, const uint rays, const uint n, const float near,
                                 const float far, const int jitter, const uint seed, const uint step_index,
                                 __global float* t) {
  const uint s = get_global_id(0);
  if (s >= rays * n) return;
  const uint r = s / n, k = s % n;
  t[s] = stratified_depth(near, far, k, n, stratified_u(jitter, seed, step_index, keys[r], k));
}

// samples_stratified_bounds: the same with per-ray bounds ray_near[r], ray_far[r] [rays]; far < near
// acts as far = near. NaN bounds give NaN depths.
__kernel void samples_stratified_bounds(__global const uint* keys, __global const float* ray_near,
                                        __global const float* ray_far, const uint rays, const uint n, const int jitter,
                                        const uint seed, const uint step_index, __global float* t) {
  const uint s = get_global_id(0);
  if (s >= rays * n) return;
  const uint r = s / n, k = s % n;
  const float near = ray_near[r];
  const float far = ray_far[r] < near ? near : ray_far[r];
  t[s] = stratified_depth(near, far, k, n, stratified_u(jitter, seed, step_index, keys[r], k));
}

#ifndef NERFCL_LAST_DELTA
#define NERFCL_LAST_DELTA 1e10f /* the seed's delta of the last sample, times |d| */
#endif
#ifndef NERFCL_MAX_DELTA
#define NERFCL_MAX_DELTA 1e30f /* deltas stay finite: inf * 0 would make NaN gradients */
#endif

// samples_points: per ray r (one work-item; samples are packed, counts vary), for its samples s:
//   points[s] = o + t[s] d, view_dirs[s] = d / |d| (0 if |d| = 0),
//   delta[s] = clamp((t[s+1] - t[s]) |d|, 0, NERFCL_MAX_DELTA), last sample: min(1e10 |d|, NERFCL_MAX_DELTA).
// Rays whose samples fall outside [0, n_samples) are skipped (nothing written).
// Shapes: origins, directions [rays*3], ray_offset, ray_count [rays], t, delta [n_samples],
// points, view_dirs [n_samples*3].
__kernel void samples_points(__global const float* origins, __global const float* directions,
                             __global const uint* ray_offset, __global const uint* ray_count, const uint rays,
                             const uint n_samples, __global const float* t, __global float* points,
                             __global float* view_dirs, __global float* delta) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint first = ray_offset[r], count = ray_count[r];
  if (first > n_samples || count > n_samples - first) return;
  const float3 o = (float3)(origins[3 * r], origins[3 * r + 1], origins[3 * r + 2]);
  const float3 d = (float3)(directions[3 * r], directions[3 * r + 1], directions[3 * r + 2]);
  const float norm = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
  const float inv_norm = safe_div(1.0f, norm, 0.0f);
  const float3 v = d * inv_norm;
  const uint end = first + count;
  for (uint s = first; s < end; ++s) {
    const float ts = t[s];
    points[3 * s + 0] = o.x + ts * d.x;
    points[3 * s + 1] = o.y + ts * d.y;
    points[3 * s + 2] = o.z + ts * d.z;
    view_dirs[3 * s + 0] = v.x;
    view_dirs[3 * s + 1] = v.y;
    view_dirs[3 * s + 2] = v.z;
    // A NaN depth must stay visible: fmin/fmax would drop it, so clamp with comparisons.
    float ds = (s + 1 < end) ? (t[s + 1] - ts) * norm : NERFCL_LAST_DELTA * norm;
    ds = ds < 0.0f ? 0.0f : (ds > NERFCL_MAX_DELTA ? NERFCL_MAX_DELTA : ds);
    delta[s] = ds;
  }
}

// samples_view_dirs: view_dirs[s] = d_r / |d_r| (0 if |d_r| = 0) for every sample s of ray r, from
// `directions` other than the rays the samples were placed on (an NDC scene's samples lie on NDC rays, its
// view directions are the world rays'). Rays whose samples fall outside [0, n_samples) are skipped.
// Shapes: directions [rays*3], ray_offset, ray_count [rays], view_dirs [n_samples*3].
__kernel void samples_view_dirs(__global const float* directions, __global const uint* ray_offset,
                                __global const uint* ray_count, const uint rays, const uint n_samples,
                                __global float* view_dirs) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint first = ray_offset[r], count = ray_count[r];
  if (first > n_samples || count > n_samples - first) return;
  const float3 d = (float3)(directions[3 * r], directions[3 * r + 1], directions[3 * r + 2]);
  const float3 v = d * safe_div(1.0f, sqrt(d.x * d.x + d.y * d.y + d.z * d.z), 0.0f);
  for (uint s = first; s < first + count; ++s) {
    view_dirs[3 * s + 0] = v.x;
    view_dirs[3 * s + 1] = v.y;
    view_dirs[3 * s + 2] = v.z;
  }
}

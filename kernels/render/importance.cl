// Hierarchical sampling of the seed (sample_pdf in bmild/nerf run_nerf_helpers.py) fused with the merge
// of coarse and fine depths; one work-item per ray, O(nc + nf) work, no scratch memory.
//
// For ray r with coarse depths t_0..t_{nc-1} and weights w_0..w_{nc-1}:
//   bins b_j = (t_j + t_{j+1})/2, j = 0..nc-2            (nc-1 edges)
//   p_j = w_{j+1} + 1e-5, j = 0..nc-3, P_k = sum_{j<k} p_j (nc-2 masses)
//   cdf_k = P_k / P_{nc-2}, k = 0..nc-2                   (cdf_0 = 0, cdf_{nc-2} = 1 exactly)
//   u_k = (k + U_k)/nf (training; sorted stratified) or k/(nf-1) (deterministic; 0 when nf = 1)
//   below = (number of cdf entries <= u_k) - 1 (searchsorted right), above = min(below + 1, nc-2)
//   f = (u - cdf_below) / (cdf_above - cdf_below), the denominator replaced by 1 when < 1e-5
//   fine_k = b_below + f (b_above - b_below)
// u is sorted, so `below` only moves forward and the fine depths come out sorted: the coarse and fine
// lists are merged as they are produced (ties: coarse first). Output merged_t [rays*(nc+nf)].

#ifndef NERFCL_IMPORTANCE_PADDING
#define NERFCL_IMPORTANCE_PADDING 1e-5f
#endif
#ifndef NERFCL_IMPORTANCE_MIN_STEP
#define NERFCL_IMPORTANCE_MIN_STEP 1e-5f
#endif

// State of the forward sweep through the CDF of one ray.
typedef struct {
  uint below;        // bin index: cdf_below <= u < cdf_{below+1}
  float mass_below;  // P_below
  float mass_next;   // P_{below+1} (= P_below at the last edge)
} importance_sweep;

// cdf_index = P_index / P_last, with cdf_last = 1 exactly: P_last / total is x / x (the same sums in the
// same order), which is 1 only under correctly rounded division, and OpenCL 1.2 allows 2.5 ulp.
static inline float importance_cdf(const float mass, const uint index, const uint last, const float total) {
  return index >= last ? 1.0f : mass / total;
}

// Fine depth for u (u non-decreasing between calls); t, w point at the ray's coarse depths and weights.
static inline float importance_next(importance_sweep* sw, const float u, __global const float* t, __global const float* w,
                             const uint nc, const float total) {
  const uint last = nc - 2;  // index of the last cdf entry
  while (sw->below < last && importance_cdf(sw->mass_next, sw->below + 1, last, total) <= u) {
    sw->below += 1;
    sw->mass_below = sw->mass_next;
    if (sw->below < last) sw->mass_next = sw->mass_below + (w[sw->below + 1] + NERFCL_IMPORTANCE_PADDING);
  }
  const uint below = sw->below, above = below < last ? below + 1 : last;
  const float cdf_below = importance_cdf(sw->mass_below, below, last, total);
  const float cdf_above = above == below ? cdf_below : importance_cdf(sw->mass_next, above, last, total);
  float cdf_step = cdf_above - cdf_below;
  if (cdf_step < NERFCL_IMPORTANCE_MIN_STEP) cdf_step = 1.0f;
  const float bin_below = 0.5f * (t[below] + t[below + 1]);
  const float bin_above = 0.5f * (t[above] + t[above + 1]);
  const float f = (u - cdf_below) / cdf_step;
  return bin_below + f * (bin_above - bin_below);
}

static inline float importance_u(const uint k, const uint nf, const int deterministic, const uint seed, const uint step_index,
                          const uint key) {
  // The last deterministic u is 1 exactly (k / (nf-1) would be (nf-1)/(nf-1): 1 only if correctly rounded).
  if (deterministic) return nf > 1 ? (k + 1 == nf ? 1.0f : (float)k / (float)(nf - 1)) : 0.0f;
  const float jitter = nerfcl_uniform01(nerfcl_random4(seed, NERFCL_STREAM_IMPORTANCE, step_index, key, k, 0u).x);
  return ((float)k + jitter) / (float)nf;
}

// samples_importance: see the top of the file. Shapes: keys [rays], coarse_t, coarse_w [rays*nc],
// merged_t [rays*(nc+nf)]; depths in units of t. Requires nc >= 3, nf >= 1 (checked by the host).
__kernel void samples_importance(__global const uint* keys, const uint rays, __global const float* coarse_t,
                                 __global const float* coarse_w, const uint nc, const uint nf, const int deterministic,
                                 const uint seed, const uint step_index, __global float* merged_t) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  __global const float* t = coarse_t + (size_t)r * nc;
  __global const float* w = coarse_w + (size_t)r * nc;
  __global float* out = merged_t + (size_t)r * (nc + nf);
  const uint key = keys[r];

  // Total mass, summed in the same order as the sweep's running sums so that cdf_{nc-2} == 1.
  float total = 0.0f;
  for (uint j = 1; j + 1 < nc; ++j) total += w[j] + NERFCL_IMPORTANCE_PADDING;

  importance_sweep sw;
  sw.below = 0;
  sw.mass_below = 0.0f;
  sw.mass_next = w[1] + NERFCL_IMPORTANCE_PADDING;  // P_1 (nc >= 3)
  uint a = 0, k = 0;
  float fine = importance_next(&sw, importance_u(0, nf, deterministic, seed, step_index, key), t, w, nc, total);
  for (uint o = 0; o < nc + nf; ++o) {
    if (a < nc && (k >= nf || t[a] <= fine)) {
      out[o] = t[a++];
    } else {
      out[o] = fine;
      if (++k < nf) fine = importance_next(&sw, importance_u(k, nf, deterministic, seed, step_index, key), t, w, nc, total);
    }
  }
}

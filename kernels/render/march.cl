// Empty-space skipping: ray/box clipping, ray marching through an occupancy grid into packed samples
// (count pass, device scan, write pass), and compaction of the samples that stay visible (early ray
// termination, nerfacc's render_visibility). One work-item per ray; t is in units of the unnormalised d.

#ifndef NERFCL_MARCH_SLACK
#define NERFCL_MARCH_SLACK 1e-3f /* cells: points this far outside the box still belong to its edge cells */
#endif

// rays_clip_box: slab method. For each axis a with d_a != 0, t0_a = (lo_a - o_a) / d_a, t1_a = (hi_a - o_a) / d_a;
// an axis with d_a = 0 bounds nothing when lo_a <= o_a <= hi_a and empties the interval otherwise (the
// guarded division of axis-parallel rays). t_near = max(near, max_a min(t0_a, t1_a)), t_far = min(far,
// min_a max(t0_a, t1_a)); a miss (t_near >= t_far) gives t_near = t_far = far. A non-finite o or d gives
// NaN bounds. Shapes: origins, directions [rays*3]; t_near, t_far [rays].
__kernel void rays_clip_box(__global const float* origins, __global const float* directions, const uint rays,
                            const float lo_x, const float lo_y, const float lo_z, const float hi_x, const float hi_y,
                            const float hi_z, const float near, const float far, __global float* t_near,
                            __global float* t_far) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const float lo[3] = {lo_x, lo_y, lo_z}, hi[3] = {hi_x, hi_y, hi_z};
  float enter = near, leave = far;
  int finite = 1;
  for (int a = 0; a < 3; ++a) {
    const float o = origins[3 * r + a], d = directions[3 * r + a];
    finite = finite && isfinite(o) && isfinite(d);
    if (d == 0.0f) {
      if (o < lo[a] || o > hi[a]) leave = -INFINITY;  // parallel to the slab and outside it
      continue;
    }
    const float t0 = (lo[a] - o) / d, t1 = (hi[a] - o) / d;
    enter = fmax(enter, fmin(t0, t1));
    leave = fmin(leave, fmax(t0, t1));
  }
  if (!finite) {
    t_near[r] = t_far[r] = NAN;
    return;
  }
  const int hit = enter < leave;
  t_near[r] = hit ? enter : far;
  t_far[r] = hit ? leave : far;
}

// The grid as the marcher sees it: box corner lo, cell size (hi - lo) / R, R / (hi - lo) cells per unit.
// With contract, the grid covers contracted space (kernels/common/contraction.cl): the marcher walks the
// ray in normalised space y = (x - centre) unit and looks cells up at contract(y).
typedef struct {
  float lo[3], size[3], scale[3];
  uint res, coarse_res, factor;
  int contract;
  float centre[3], unit;
} march_grid;

static inline march_grid march_make_grid(const uint res, const uint coarse_res, const uint factor, const float lo_x,
                                         const float lo_y, const float lo_z, const float hi_x, const float hi_y,
                                         const float hi_z, const int contract, const float centre_x,
                                         const float centre_y, const float centre_z, const float unit) {
  march_grid g;
  const float lo[3] = {lo_x, lo_y, lo_z}, hi[3] = {hi_x, hi_y, hi_z};
  for (int a = 0; a < 3; ++a) {
    g.lo[a] = lo[a];
    g.size[a] = (hi[a] - lo[a]) / (float)res;
    g.scale[a] = (float)res / (hi[a] - lo[a]);
  }
  g.res = res;
  g.coarse_res = coarse_res;
  g.factor = factor;
  g.contract = contract;
  g.centre[0] = centre_x;
  g.centre[1] = centre_y;
  g.centre[2] = centre_z;
  g.unit = unit;
  return g;
}

// Depth where the ray o + t d leaves the block of cells first_a .. first_a + span - 1 on every axis:
// min over axes with d_a != 0 of (face_a - o_a) / d_a, face_a = lo_a + (first_a + span [d_a > 0]) size_a.
// +INFINITY when d = 0.
static inline float march_block_exit(const float o[3], const float d[3], const march_grid* g, const int first[3],
                                     const int span) {
  float leave = INFINITY;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0f) continue;
    const float face = g->lo[a] + (float)(d[a] > 0.0f ? first[a] + span : first[a]) * g->size[a];
    leave = fmin(leave, (face - o[a]) / d[a]);
  }
  return leave;
}

// Whether a block lies in the inner cube [-1, 1]^3 of contracted space, where contract(y) = y and the
// straight exit of march_block_exit holds (always, without contraction). Beyond it rays bend in the
// grid's coordinates, so nothing is jumped there: candidates are stepped over one by one.
static inline int march_block_straight(const march_grid* g, const int first[3], const int span) {
  if (!g->contract) return 1;
  for (int a = 0; a < 3; ++a) {
    const float lo = g->lo[a] + (float)first[a] * g->size[a], hi = g->lo[a] + (float)(first[a] + span) * g->size[a];
    if (!(lo >= -1.0f && hi <= 1.0f)) return 0;
  }
  return 1;
}

// The point the field sees at depth t: o + t d, or contract(o + t d) in normalised space.
static inline void march_point(const float o[3], const float d[3], const float t, const march_grid* g, float p[3]) {
  for (int a = 0; a < 3; ++a) p[a] = o[a] + t * d[a];
  if (!g->contract) return;
  const float f = nerfcl_contract_factor(nerfcl_max_norm(p[0], p[1], p[2]));
  for (int a = 0; a < 3; ++a) p[a] *= f;
}

// 1 when o + t d (normalised and contracted with g->contract) lies in an occupied cell. Otherwise 0 and
// *exit_t = the depth where the ray leaves the empty cell (or the empty coarse block) around the point,
// or -INFINITY when the point lies outside the box (beyond the slack) or the block is not straight,
// where nothing can be skipped.
static inline int march_lookup(const float o[3], const float d[3], const float t, const march_grid* g,
                               __global const uchar* occupied, __global const uchar* coarse, float* exit_t) {
  float p[3];
  march_point(o, d, t, g, p);
  int cell[3], block[3];
  for (int a = 0; a < 3; ++a) {
    const float u = (p[a] - g->lo[a]) * g->scale[a];
    if (!(u >= -NERFCL_MARCH_SLACK && u < (float)g->res + NERFCL_MARCH_SLACK)) {
      *exit_t = -INFINITY;
      return 0;
    }
    cell[a] = clamp((int)floor(u), 0, (int)g->res - 1);
    block[a] = cell[a] / (int)g->factor;
  }
  const uint cr = g->coarse_res;
  if (!coarse[block[0] + cr * (block[1] + cr * block[2])]) {
    const int first[3] = {block[0] * (int)g->factor, block[1] * (int)g->factor, block[2] * (int)g->factor};
    *exit_t = march_block_straight(g, first, (int)g->factor) ? march_block_exit(o, d, g, first, (int)g->factor)
                                                             : -INFINITY;
    return 0;
  }
  if (occupied[cell[0] + g->res * (cell[1] + g->res * cell[2])]) return 1;
  *exit_t = march_block_straight(g, cell, 1) ? march_block_exit(o, d, g, cell, 1) : -INFINITY;
  return 0;
}

// Step at depth t: dt_min, or clamp(t cone, dt_min, dt_max) when cone > 0; with contraction at least
// dt_min nerfcl_contracted_step(|o + t d|_inf) (about one contracted length per step), at most dt_max.
static inline float march_dt(const float t, const float o[3], const float d[3], const march_grid* g,
                             const float dt_min, const float dt_max, const float cone) {
  const float dt = cone > 0.0f ? clamp(t * cone, dt_min, dt_max) : dt_min;
  if (!g->contract) return dt;
  const float r = nerfcl_max_norm(o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]);
  return fmin(dt_max, fmax(dt, dt_min * nerfcl_contracted_step(r)));
}

// Writes sample index s: depth t, step length delta (world units), the point p (the grid's coordinates),
// unit direction v, ray r.
static inline void march_store(const uint s, const float t, const float delta, const float p[3], const float v[3],
                               const uint r, __global float* out_t, __global float* out_delta, __global float* points,
                               __global float* view_dirs, __global uint* sample_ray) {
  out_t[s] = t;
  out_delta[s] = delta;
  for (int a = 0; a < 3; ++a) {
    points[3 * s + a] = p[a];
    view_dirs[3 * s + a] = v[a];
  }
  sample_ray[s] = r;
}

// Marches ray r over [t_near, t_far) (see ray_march in ray_march.h for the candidate depths) and returns
// its sample count; when store, sample i < limit is written at index first + i. A candidate in an empty
// cell resumes the march at the last candidate at or before the cell's exit (at least one step on): a
// candidate past the exit is never skipped, so the emitted set equals a lookup at every candidate. With
// contraction the ray is walked in normalised space (o - centre) unit + t d unit: the same t, and delta
// stays the world length dt |d|.
static inline uint march_ray(const uint r, const float o_world[3], const float d_world[3], const float t_near,
                             const float t_far, const march_grid* g, __global const uchar* occupied,
                             __global const uchar* coarse, const float dt_min, const float dt_max, const float cone,
                             const float u, const uint max_steps, const int store, const uint first, const uint limit,
                             __global float* out_t, __global float* out_delta, __global float* points,
                             __global float* view_dirs, __global uint* sample_ray) {
  const float norm = sqrt(d_world[0] * d_world[0] + d_world[1] * d_world[1] + d_world[2] * d_world[2]);
  const float inv_norm = safe_div(1.0f, norm, 0.0f);
  const float v[3] = {d_world[0] * inv_norm, d_world[1] * inv_norm, d_world[2] * inv_norm};
  float o[3], d[3], p[3];
  for (int a = 0; a < 3; ++a) {
    o[a] = g->contract ? (o_world[a] - g->centre[a]) * g->unit : o_world[a];
    d[a] = g->contract ? d_world[a] * g->unit : d_world[a];
  }
  int finite = isfinite(t_near) && isfinite(t_far);
  for (int a = 0; a < 3; ++a) finite = finite && isfinite(o[a]) && isfinite(d[a]);
  if (!finite) {  // one NaN sample, so the broken ray shows in the loss instead of rendering background
    const float nan3[3] = {NAN, NAN, NAN};
    if (store && limit > 0) march_store(first, NAN, NAN, nan3, v, r, out_t, out_delta, points, view_dirs, sample_ray);
    return 1;
  }
  uint count = 0;
  float exit_t;
  if (cone > 0.0f || g->contract) {
    // t_{k+1} = t_k + dt(t_k): a recurrence, so skipped candidates are stepped over (arithmetic only).
    float t = t_near + u * march_dt(t_near, o, d, g, dt_min, dt_max, cone);
    for (uint k = 0; k < max_steps && t < t_far;) {
      const float dt = march_dt(t, o, d, g, dt_min, dt_max, cone);
      if (march_lookup(o, d, t, g, occupied, coarse, &exit_t)) {
        if (store && count < limit) {
          march_point(o, d, t, g, p);
          march_store(first + count, t, dt * norm, p, v, r, out_t, out_delta, points, view_dirs, sample_ray);
        }
        ++count;
        t += dt;
        ++k;
        continue;
      }
      t += dt;
      ++k;
      for (; k < max_steps; ++k) {
        const float next = t + march_dt(t, o, d, g, dt_min, dt_max, cone);
        if (!(next < exit_t)) break;
        t = next;
      }
    }
  } else {
    // t_k = t_near + (k + u) dt in closed form: an empty cell jumps k to floor((exit_t - t_near) / dt - u).
    for (uint k = 0; k < max_steps;) {
      const float t = t_near + ((float)k + u) * dt_min;
      if (!(t < t_far)) break;
      if (march_lookup(o, d, t, g, occupied, coarse, &exit_t)) {
        if (store && count < limit) {
          march_point(o, d, t, g, p);
          march_store(first + count, t, dt_min * norm, p, v, r, out_t, out_delta, points, view_dirs, sample_ray);
        }
        ++count;
        ++k;
        continue;
      }
      const float last = floor((exit_t - t_near) / dt_min - u);
      k = last > (float)k + 1.0f ? (last < (float)max_steps ? (uint)last : max_steps) : k + 1;
    }
  }
  return count;
}

static inline float march_u(const int jitter, const uint seed, const uint step_index, const uint key) {
  return jitter ? nerfcl_uniform01(nerfcl_random4(seed, NERFCL_STREAM_STRATIFIED, step_index, key, 0u, 1u).x) : 0.5f;
}

// march_count: counts[r] = number of samples ray r emits (pass 1). Shapes: origins, directions [rays*3];
// keys, t_near, t_far, counts [rays]; occupied [R^3]; coarse [C^3].
__kernel void march_count(__global const float* origins, __global const float* directions,
                          __global const uint* keys, __global const float* t_near, __global const float* t_far,
                          const uint rays, __global const uchar* occupied, __global const uchar* coarse,
                          const uint res, const uint coarse_res, const uint factor, const float lo_x,
                          const float lo_y, const float lo_z, const float hi_x, const float hi_y, const float hi_z,
                          const int contract, const float centre_x, const float centre_y, const float centre_z,
                          const float unit, const float dt_min, const float dt_max, const float cone, const int jitter,
                          const uint seed, const uint step_index, const uint max_steps, __global uint* counts) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const march_grid g = march_make_grid(res, coarse_res, factor, lo_x, lo_y, lo_z, hi_x, hi_y, hi_z, contract, centre_x,
                                       centre_y, centre_z, unit);
  const float o[3] = {origins[3 * r], origins[3 * r + 1], origins[3 * r + 2]};
  const float d[3] = {directions[3 * r], directions[3 * r + 1], directions[3 * r + 2]};
  counts[r] = march_ray(r, o, d, t_near[r], t_far[r], &g, occupied, coarse, dt_min, dt_max, cone,
                        march_u(jitter, seed, step_index, keys[r]), max_steps, 0, 0u, 0u, 0, 0, 0, 0, 0);
}

// march_write: pass 2. offsets [rays+1] is the exclusive scan of the counts; ray r writes its samples at
// offsets[r] + i for i < min(count, capacity - offsets[r]) and ray_offset[r] = min(offsets[r], capacity),
// ray_count[r] = that many. Shapes: as march_count, plus ray_offset, ray_count [rays]; t, delta,
// sample_ray [capacity]; points, view_dirs [capacity*3].
__kernel void march_write(__global const float* origins, __global const float* directions,
                          __global const uint* keys, __global const float* t_near, __global const float* t_far,
                          const uint rays, __global const uchar* occupied, __global const uchar* coarse,
                          const uint res, const uint coarse_res, const uint factor, const float lo_x,
                          const float lo_y, const float lo_z, const float hi_x, const float hi_y, const float hi_z,
                          const int contract, const float centre_x, const float centre_y, const float centre_z,
                          const float unit, const float dt_min, const float dt_max, const float cone, const int jitter,
                          const uint seed, const uint step_index, const uint max_steps, __global const uint* offsets,
                          const uint capacity, __global uint* ray_offset, __global uint* ray_count,
                          __global float* t, __global float* delta, __global float* points,
                          __global float* view_dirs, __global uint* sample_ray) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint first = min(offsets[r], capacity);
  // The slot pass 1 reserved, cut at the capacity: pass 2 never writes past it.
  const uint limit = min(offsets[r + 1] - offsets[r], capacity - first);
  ray_offset[r] = first;
  // A ray with no room (wholly past a capped batch's capacity, or with no samples) stores nothing: its
  // count min(count, 0) = 0 needs no walk.
  if (limit == 0) {
    ray_count[r] = 0;
    return;
  }
  const march_grid g = march_make_grid(res, coarse_res, factor, lo_x, lo_y, lo_z, hi_x, hi_y, hi_z, contract, centre_x,
                                       centre_y, centre_z, unit);
  const float o[3] = {origins[3 * r], origins[3 * r + 1], origins[3 * r + 2]};
  const float d[3] = {directions[3 * r], directions[3 * r + 1], directions[3 * r + 2]};
  const uint count = march_ray(r, o, d, t_near[r], t_far[r], &g, occupied, coarse, dt_min, dt_max, cone,
                               march_u(jitter, seed, step_index, keys[r]), max_steps, 1, first, limit, t, delta, points,
                               view_dirs, sample_ray);
  ray_count[r] = min(count, limit);
}

// sigma = density_activation(x) as the compositor applies it (kernels/common/density.cl); tau = sigma delta
// with the compositor's guards (0 when sigma = 0 or delta <= 0, NaN propagates).
static inline float visible_tau(const float sigma, const float delta) {
  if (isnan(sigma) || isnan(delta)) return sigma + delta;
  return (sigma == 0.0f || delta <= 0.0f) ? 0.0f : sigma * delta;
}

// Visits the samples of a ray that stay visible: T_i = exp(-sum_{j<i} tau_j) over all samples, kept iff
// T_i >= t_eps and alpha_i = 1 - exp(-tau_i) >= alpha_min; returns how many. When store, the kept ones
// are copied (t, delta, points, view_dirs, sample_ray) to out + dst, dst = out_first, out_first + 1, ...
static inline uint visible_ray(const uint first, const uint count, __global const float* raw_sigma,
                        __global const float* delta, const int activation, const float t_eps, const float alpha_min,
                        const int store, const uint out_first, __global const float* in_t,
                        __global const float* in_points, __global const float* in_dirs,
                        __global const uint* in_ray, __global float* out_t, __global float* out_delta,
                        __global float* out_points, __global float* out_dirs, __global uint* out_ray) {
  float optical = 0.0f;
  uint kept = 0;
  for (uint i = 0; i < count; ++i) {
    const uint s = first + i;
    if (exp(-optical) < t_eps) break;  // T only decreases: every later sample is dropped too
    const float tau = visible_tau(density_activation(raw_sigma[s], activation), delta[s]);
    optical += tau;
    if (!(-expm1(-tau) >= alpha_min) && !isnan(tau)) continue;
    if (store) {
      const uint o = out_first + kept;
      out_t[o] = in_t[s];
      out_delta[o] = delta[s];
      for (int a = 0; a < 3; ++a) {
        out_points[3 * o + a] = in_points[3 * s + a];
        out_dirs[3 * o + a] = in_dirs[3 * s + a];
      }
      out_ray[o] = in_ray[s];
    }
    ++kept;
  }
  return kept;
}

// march_visible_count: counts[r] = visible samples of ray r (0 for a layout outside [0, n_samples)).
// Shapes: ray_offset, ray_count, counts [rays]; raw_sigma, delta [n_samples].
__kernel void march_visible_count(__global const uint* ray_offset, __global const uint* ray_count, const uint rays,
                                  const uint n_samples, __global const float* raw_sigma, __global const float* delta,
                                  const int activation, const float t_eps, const float alpha_min,
                                  __global uint* counts) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint first = ray_offset[r], count = ray_count[r];
  if (first > n_samples || count > n_samples - first) {
    counts[r] = 0;
    return;
  }
  counts[r] = visible_ray(first, count, raw_sigma, delta, activation, t_eps, alpha_min, 0, 0u, 0, 0, 0, 0, 0, 0, 0,
                          0, 0);
}

// march_visible_write: copies the visible samples of ray r to offsets[r] .. (offsets = exclusive scan of the
// counts, [rays+1]) and sets out_offset[r] = offsets[r], out_count[r] = the count. Shapes: per-sample
// inputs [n_samples] (points, view_dirs [n_samples*3]); outputs [offsets[rays]] (x3 for points, dirs).
__kernel void march_visible_write(__global const uint* ray_offset, __global const uint* ray_count, const uint rays,
                                  const uint n_samples, __global const float* raw_sigma, __global const float* delta,
                                  const int activation, const float t_eps, const float alpha_min,
                                  __global const uint* offsets, __global const float* in_t,
                                  __global const float* in_points, __global const float* in_dirs,
                                  __global const uint* in_ray, __global uint* out_offset, __global uint* out_count,
                                  __global float* out_t, __global float* out_delta, __global float* out_points,
                                  __global float* out_dirs, __global uint* out_ray) {
  const uint r = get_global_id(0);
  if (r >= rays) return;
  const uint first = ray_offset[r], count = ray_count[r];
  out_offset[r] = offsets[r];
  out_count[r] = offsets[r + 1] - offsets[r];
  if (first > n_samples || count > n_samples - first) return;
  visible_ray(first, count, raw_sigma, delta, activation, t_eps, alpha_min, 1, offsets[r], in_t, in_points, in_dirs,
              in_ray, out_t, out_delta, out_points, out_dirs, out_ray);
}

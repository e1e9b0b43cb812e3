// Multiresolution hash encoding (Instant-NGP): trilinear interpolation of per-level feature tables
// at points of [0, 1]^3, and the backward pass into the tables, summed in 64-bit fixed point with
// integer atomics (order-independent, hence deterministic; OpenCL 1.2 has no float atomics).
//
// Level layout (levels[4l .. 4l+3], written by the host, include/nerfcl/nn/hash_grid.h):
//   N = resolution, offset = first entry of the level, entries = T_l, dense = 1 when (N+1)^3 <= T_l.
// Entry e of feature f of a level lives at table[table_offset + (offset + e) * F + f].
// Work-item g handles level l = g / n of point i = g % n, so neighbouring work-items read the same
// level's table (coarse levels stay in cache).

#ifndef NN_HASH_F
#define NN_HASH_F 2  // features per level
#endif
#ifndef NN_HASH_INT64_ATOMICS
#define NN_HASH_INT64_ATOMICS 0  // 1: 64-bit atom_add (cl_khr_int64_base_atomics); 0: two 32-bit atomics
#endif

#if NN_HASH_INT64_ATOMICS
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#endif

// One axis of the cell containing x (clamped to [0, 1]) on a lattice of resolution N:
//   cell = min(floor(x N), N - 1),  frac = x N - cell in [0, 1],  rest = 1 - frac = cell + 1 - x N.
// frac and rest are each one fma (x N - cell and cell + 1 - x N, rounded once), so both carry the
// full precision of x even at N = 2048 (x·N rounded to float first would lose 11 bits, and 1 - frac
// would lose the digits of a frac near 1). When x N rounds up to an integer k that the exact
// product is below, floor gives k and frac comes out slightly negative: step back a cell. x = 1
// lands in the last cell with frac = 1. NaN coordinates are treated as 0 (fmax/fmin).
static inline void hash_grid_axis(const float x, const uint resolution, uint* cell, float* frac, float* rest) {
  const float p = fmin(fmax(x, 0.0f), 1.0f);
  const float n = (float)resolution;
  float c = fmin(floor(p * n), n - 1.0f);
  float w = fma(p, n, -c);
  if (w < 0.0f) {
    c -= 1.0f;
    w = fma(p, n, -c);
  }
  *cell = (uint)c;
  *frac = w;
  *rest = fma(-p, n, c + 1.0f);
}

// Entry of lattice vertex (x, y, z) within its level: dense row-major index, or the spatial hash
// x·1 ⊕ y·2654435761 ⊕ z·805459861 (uint32 arithmetic, wrapping) mod entries (a power of two).
static inline uint hash_grid_entry(const uint x, const uint y, const uint z, const uint resolution, const uint entries,
                                   const uint dense) {
  if (dense) {
    const uint s = resolution + 1u;
    return x + s * (y + s * z);
  }
  return (x ^ (y * 2654435761u) ^ (z * 805459861u)) & (entries - 1u);
}

// Corner c (bit 0: +x, bit 1: +y, bit 2: +z) of the cell: its entry and trilinear weight
//   w_c = Π_axis (bit ? frac : rest)   (rest = 1 - frac).
static inline uint hash_grid_corner(const uint c, const uint* cell, const float* frac, const float* rest,
                                    const uint resolution, const uint entries, const uint dense, float* weight) {
  const uint bx = c & 1u, by = (c >> 1) & 1u, bz = (c >> 2) & 1u;
  *weight = (bx ? frac[0] : rest[0]) * (by ? frac[1] : rest[1]) * (bz ? frac[2] : rest[2]);
  return hash_grid_entry(cell[0] + bx, cell[1] + by, cell[2] + bz, resolution, entries, dense);
}

// The cell of point i at a level of resolution N (hash_grid_axis on each axis), and dL/dfeatures of that
// point and level l: the part both backward kernels share.
static inline void hash_grid_point(__global const float* points, const uint i, const uint resolution,
                                   __global const float* grad, const uint ld, const uint col, const uint l, uint* cell,
                                   float* frac, float* rest, float* dy) {
  for (int a = 0; a < 3; ++a) hash_grid_axis(points[3 * i + a], resolution, &cell[a], &frac[a], &rest[a]);
  __global const float* src = grad + i * ld + col + l * NN_HASH_F;
  for (int f = 0; f < NN_HASH_F; ++f) dy[f] = src[f];
}

// hash_grid_forward: out[i*ld + col + l*F + f] = Σ_c w_c(x_i) table[table_offset + (offset_l + e_c)*F + f]
// for i < n, l < n_levels, f < F. Shapes: points [n*3] (unit cube), levels [n_levels*4],
// table [≥ table_offset + entries*F], out [≥ (n-1)*ld + col + n_levels*F]. Unitless features.
__kernel void hash_grid_forward(__global const float* points, const uint n, const uint n_levels,
                                __global const uint* levels, __global const float* table, const uint table_offset,
                                __global float* out, const uint ld, const uint col) {
  const uint g = get_global_id(0);
  if (g >= n * n_levels) return;
  const uint l = g / n, i = g - l * n;
  const uint resolution = levels[4 * l], offset = levels[4 * l + 1], entries = levels[4 * l + 2],
             dense = levels[4 * l + 3];
  uint cell[3];
  float frac[3], rest[3];
  for (int a = 0; a < 3; ++a) hash_grid_axis(points[3 * i + a], resolution, &cell[a], &frac[a], &rest[a]);
  float acc[NN_HASH_F];
  for (int f = 0; f < NN_HASH_F; ++f) acc[f] = 0.0f;
  for (uint c = 0; c < 8u; ++c) {
    float w;
    const uint e = hash_grid_corner(c, cell, frac, rest, resolution, entries, dense, &w);
    __global const float* v = table + table_offset + (offset + e) * NN_HASH_F;
    for (int f = 0; f < NN_HASH_F; ++f) acc[f] = fma(w, v[f], acc[f]);
  }
  __global float* dst = out + i * ld + col + l * NN_HASH_F;
  for (int f = 0; f < NN_HASH_F; ++f) dst[f] = acc[f];
}

// round(v · scale) to the nearest integer, ties to even, saturated at ±2^62, for finite v. The product is
// clamped in float first (±2^62 is a float). Below 2^23 in magnitude, (|x| + 2^23) - 2^23 rounds |x| to
// an integer in the default rounding mode (round to nearest, ties to even: the sum's unit in the last
// place is 1; (x - 2^23) + 2^23 for negative x); from 2^23 on every float is an integer already. The
// integer-valued float then converts to long exactly. Equal to clamp(convert_long_sat_rte(v · scale),
// -2^62, 2^62) and to rint, both of which PoCL implements as library calls (with convert_long_sat_rte this
// backward took ~1.3× as long on its CPU device: bench_hash, README).
static inline long hash_grid_fixed(const float v, const float scale) {
  const float x = clamp(v * scale, -0x1.0p62f, 0x1.0p62f);
  const float r = x >= 0.0f ? (x < 0x1.0p23f ? (x + 0x1.0p23f) - 0x1.0p23f : x)
                            : (x > -0x1.0p23f ? (x - 0x1.0p23f) + 0x1.0p23f : x);
  return (long)r;
}

// Adds the fixed-point value q (a multiple of 2^-bits, as a 64-bit integer) to accumulator k and
// raises *flag when the running sum leaves the signed 64-bit range. Integer addition commutes, so
// the final sums do not depend on the order in which work-items arrive.
//   int64 path: one atom_add.
//   split path: the accumulator is two uint words (low at 2k, high at 2k+1, both paths agree only
//   through hash_grid_from_fixed, which reads them the same way). atomic_add on the low word returns
//   its old value, from which the carry out of the low word is known exactly; adding (high part +
//   carry) to the high word then keeps lo + 2^32·hi equal to the exact sum mod 2^64 in any order.
static inline void hash_grid_accumulate(__global long* accumulator, const uint k, const long q, __global uint* flag) {
#if NN_HASH_INT64_ATOMICS
  const long old = atom_add((volatile __global long*)(accumulator + k), q);
  const long sum = (long)((ulong)old + (ulong)q);
  if (((old ^ sum) & (q ^ sum)) < 0) atomic_or((volatile __global uint*)flag, 1u);
#else
  volatile __global uint* words = (volatile __global uint*)accumulator + 2 * (size_t)k;
  const ulong u = (ulong)q;
  const uint lo = (uint)u, hi = (uint)(u >> 32);
  const uint old_lo = atomic_add(words, lo);
  const uint carry = (uint)(old_lo + lo) < old_lo ? 1u : 0u;
  const uint add_hi = hi + carry;  // |q| <= 2^62, so this never wraps past a sign change
  if (add_hi != 0u) {
    const int old_hi = (int)atomic_add(words + 1, add_hi);
    const int sum_hi = (int)((uint)old_hi + add_hi);
    if (((old_hi ^ sum_hi) & ((int)add_hi ^ sum_hi)) < 0) atomic_or((volatile __global uint*)flag, 1u);
  }
#endif
}

// hash_grid_backward: for each point i, level l, corner c and feature f,
//   accumulator[(offset_l + e_c)*F + f] += round(w_c(x_i) · grad[i*ld + col + l*F + f] · 2^bits),
// rounded to nearest even and saturated at ±2^62; zero contributions are skipped. A non-finite
// contribution raises *flag instead. Shapes: points [n*3], levels [n_levels*4], grad [as forward's
// out], accumulator long[entries*F] (zeroed by the host), flag uint[1] (zeroed by the host).
__kernel void hash_grid_backward(__global const float* points, const uint n, const uint n_levels,
                                 __global const uint* levels, __global const float* grad, const uint ld, const uint col,
                                 const float scale, __global long* accumulator, __global uint* flag) {
  const uint g = get_global_id(0);
  if (g >= n * n_levels) return;
  const uint l = g / n, i = g - l * n;
  const uint resolution = levels[4 * l], offset = levels[4 * l + 1], entries = levels[4 * l + 2],
             dense = levels[4 * l + 3];
  uint cell[3];
  float frac[3], rest[3], dy[NN_HASH_F];
  hash_grid_point(points, i, resolution, grad, ld, col, l, cell, frac, rest, dy);
  for (uint c = 0; c < 8u; ++c) {
    float w;
    const uint e = hash_grid_corner(c, cell, frac, rest, resolution, entries, dense, &w);
    for (int f = 0; f < NN_HASH_F; ++f) {
      const float v = w * dy[f];
      if (!isfinite(v)) {
        atomic_or((volatile __global uint*)flag, 1u);
        continue;
      }
      const long q = hash_grid_fixed(v, scale);
      if (q != 0) hash_grid_accumulate(accumulator, (offset + e) * NN_HASH_F + f, q, flag);
    }
  }
}

// Adds q to accumulator k without atomics (the caller owns entry k: no other work-item touches it) and
// sets *bad when the running sum leaves the signed 64-bit range. The same integer sums as
// hash_grid_accumulate, in the same representation (one long, or the low and high uint words).
static inline void hash_grid_accumulate_owned(__global long* accumulator, const uint k, const long q, int* bad) {
#if NN_HASH_INT64_ATOMICS
  const long old = accumulator[k];
#else
  __global uint* words = (__global uint*)accumulator + 2 * (size_t)k;
  const long old = (long)(((ulong)words[1] << 32) | (ulong)words[0]);
#endif
  const long sum = (long)((ulong)old + (ulong)q);
  if (((old ^ sum) & (q ^ sum)) < 0) *bad = 1;
#if NN_HASH_INT64_ATOMICS
  accumulator[k] = sum;
#else
  words[0] = (uint)(ulong)sum;
  words[1] = (uint)((ulong)sum >> 32);
#endif
}

// hash_grid_backward_owned: the sums of hash_grid_backward, with no atomics. Work-item g owns stripe
// p = g % stripes of level l = g / stripes: the entries e with e % stripes = p. It walks every point i in
// order and adds the rounded contributions of the corners it owns with plain integer adds; no two
// work-items write the same entry, and the integer sums equal hash_grid_backward's bit for bit (the same
// rounding of each contribution, exact addition). For devices with few compute units whose atomics cost a
// locked read-modify-write each (CPUs): a level's table stays in cache while its work-item walks.
// With track = 1 it also lists the entries it touched, for the table's sparse Adam (hash_adam.cl): the
// first non-zero contribution to entry k = offset + e sets marks[k] and appends k to list g,
// touched[segments[g] ..], whose length it stores in counts[g] (marks and counts are clear on entry; list g
// has room for every entry the work-item owns). Shapes: as hash_grid_backward, marks uchar[entries of the
// table], touched uint[Σ list sizes], segments and counts uint[n_levels * stripes]; launched as
// n_levels * stripes work-items, one per work-group.
__kernel void hash_grid_backward_owned(__global const float* points, const uint n, const uint n_levels,
                                       __global const uint* levels, __global const float* grad, const uint ld,
                                       const uint col, const float scale, const uint stripes,
                                       __global long* accumulator, __global uint* flag, const uint track,
                                       __global uchar* marks, __global uint* touched, __global const uint* segments,
                                       __global uint* counts) {
  const uint g = get_global_id(0);
  if (g >= n_levels * stripes) return;
  const uint l = g / stripes, p = g - l * stripes;
  const uint resolution = levels[4 * l], offset = levels[4 * l + 1], entries = levels[4 * l + 2],
             dense = levels[4 * l + 3];
  uint listed = 0u;
  int bad = 0;
  for (uint i = 0; i < n; ++i) {
    uint cell[3];
    float frac[3], rest[3], dy[NN_HASH_F];
    hash_grid_point(points, i, resolution, grad, ld, col, l, cell, frac, rest, dy);
    for (uint c = 0; c < 8u; ++c) {
      float w;
      const uint e = hash_grid_corner(c, cell, frac, rest, resolution, entries, dense, &w);
      if (e % stripes != p) continue;
      for (int f = 0; f < NN_HASH_F; ++f) {
        const float v = w * dy[f];
        if (!isfinite(v)) {
          bad = 1;
          continue;
        }
        const long q = hash_grid_fixed(v, scale);
        if (q == 0) continue;
        hash_grid_accumulate_owned(accumulator, (offset + e) * NN_HASH_F + f, q, &bad);
        if (track && !marks[offset + e]) {
          marks[offset + e] = (uchar)1;
          touched[segments[g] + listed++] = offset + e;
        }
      }
    }
  }
  if (track) counts[g] = listed;
  if (bad) atomic_or((volatile __global uint*)flag, 1u);
}

// hash_grid_from_fixed: grad[grad_offset + k] = accumulator[k] · inv_scale for k < count (one
// rounding, the int64 -> float conversion), or NaN everywhere when *flag is set.
__kernel void hash_grid_from_fixed(__global const long* accumulator, const uint count, __global const uint* flag,
                                   const float inv_scale, __global float* grad, const uint grad_offset) {
  const uint k = get_global_id(0);
  if (k >= count) return;
  if (*flag) {
    grad[grad_offset + k] = NAN;
    return;
  }
#if NN_HASH_INT64_ATOMICS
  const long v = accumulator[k];
#else
  __global const uint* words = (__global const uint*)accumulator + 2 * (size_t)k;
  const long v = (long)(((ulong)words[1] << 32) | (ulong)words[0]);
#endif
  grad[grad_offset + k] = convert_float_rte(v) * inv_scale;
}

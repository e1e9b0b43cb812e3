// The hash table's sparse Adam step (lazy Adam): only the entries the step's gradient touched are
// updated, reading their fixed-point gradient straight from the backward's accumulator and clearing it
// for the next step, so no pass over the whole table (zeroing, conversion to float, dense Adam) is made.
//
// Per entry e of the table (F features at table[table_offset + e*F + f]) with accumulated sums q_f:
//   touched(e) = (q_f != 0 for some f)
//   if touched(e), for every f:
//     g = q_f · inv_scale            (NaN when *flag: a contribution overflowed or was not finite)
//     m = β1·m + (1-β1)·g;  v = β2·v + (1-β2)·g²
//     p -= step_size · m / (sqrt(v) · inv_sqrt_bias2 + ε)
//   q_f = 0
// which is adam.cl's update with weight decay 0 (the table has none), applied where the gradient is
// non-zero; an untouched entry keeps p, m and v as they are (a dense Adam would decay its moments and
// move it by m̂ / (sqrt(v̂) + ε)). The rule is a property of the summed gradient, not of the
// enumeration, so both kernels below give the same bits: hash_adam_listed walks the lists of entries
// the owned backward recorded (hash_grid_backward_owned), hash_adam_dense every entry.
// status[0] |= 1 when a gradient is NaN/inf (always when *flag is set, touched entries or not), |= 2 when
// a finite gradient gave a non-finite m, v or p (adam.cl's flags). Shapes: accumulator long[entries*F] (or uint words,
// NN_HASH_INT64_ATOMICS = 0), params/m/v float[≥ table_offset + entries*F], marks uchar[entries], flag uint[1], status
// uint[1].

#ifndef NN_HASH_F
#define NN_HASH_F 2  // features per level
#endif
#ifndef NN_HASH_INT64_ATOMICS
#define NN_HASH_INT64_ATOMICS 0  // accumulator layout: 1 one long per value, 0 low and high uint words
#endif

// Reads and clears accumulator value k.
static inline long hash_adam_take(__global long* accumulator, const uint k) {
#if NN_HASH_INT64_ATOMICS
  const long q = accumulator[k];
  accumulator[k] = 0;
#else
  __global uint* words = (__global uint*)accumulator + 2 * (size_t)k;
  const long q = (long)(((ulong)words[1] << 32) | (ulong)words[0]);
  words[0] = 0u;
  words[1] = 0u;
#endif
  return q;
}

static inline long hash_adam_peek(__global const long* accumulator, const uint k) {
#if NN_HASH_INT64_ATOMICS
  return accumulator[k];
#else
  __global const uint* words = (__global const uint*)accumulator + 2 * (size_t)k;
  return (long)(((ulong)words[1] << 32) | (ulong)words[0]);
#endif
}

// The update of entry e (the rule above). Returns the status bits it raised.
static inline uint hash_adam_entry(const uint e, __global long* accumulator, const uint flagged, const float inv_scale,
                                   __global float* params, __global float* m, __global float* v,
                                   const uint table_offset, const float beta1, const float beta2, const float epsilon,
                                   const float step_size, const float inv_sqrt_bias2) {
  int touched = 0;
  for (int f = 0; f < NN_HASH_F; ++f) touched |= hash_adam_peek(accumulator, e * NN_HASH_F + f) != 0;
  if (!touched) return 0u;
  uint bits = 0u;
  for (int f = 0; f < NN_HASH_F; ++f) {
    const uint k = e * NN_HASH_F + f;
    const long q = hash_adam_take(accumulator, k);
    const float g = flagged ? NAN : convert_float_rte(q) * inv_scale;
    const uint i = table_offset + k;
    const float m_new = beta1 * m[i] + (1.0f - beta1) * g;
    const float v_new = beta2 * v[i] + (1.0f - beta2) * g * g;
    const float p_new = params[i] - step_size * m_new / (sqrt(v_new) * inv_sqrt_bias2 + epsilon);
    m[i] = m_new;
    v[i] = v_new;
    params[i] = p_new;
    if (!isfinite(g))
      bits |= 1u;
    else if (!isfinite(p_new) || !isfinite(m_new) || !isfinite(v_new))
      bits |= 2u;
  }
  return bits;
}

// hash_adam_listed: work-item s walks list s, entries touched[segments[s] .. segments[s] + counts[s]),
// updates each (hash_adam_entry), clears its mark, and empties the list (counts[s] = 0). A list holds each
// entry once and no entry is in two lists (one owner per entry), so no two work-items write the same value.
__kernel void hash_adam_listed(__global long* accumulator, __global uchar* marks, __global const uint* touched,
                               __global const uint* segments, __global uint* counts, const uint n_lists,
                               __global const uint* flag, const float inv_scale, __global float* params,
                               __global float* m, __global float* v, const uint table_offset, const float beta1,
                               const float beta2, const float epsilon, const float step_size,
                               const float inv_sqrt_bias2, __global uint* status) {
  const uint s = get_global_id(0);
  if (s >= n_lists) return;
  const uint flagged = *flag, first = segments[s], count = counts[s];
  uint bits = 0u;
  for (uint j = 0; j < count; ++j) {
    const uint e = touched[first + j];
    marks[e] = (uchar)0;
    bits |= hash_adam_entry(e, accumulator, flagged, inv_scale, params, m, v, table_offset, beta1, beta2, epsilon,
                            step_size, inv_sqrt_bias2);
  }
  counts[s] = 0u;
  if (s == 0u && flagged) bits |= 1u;
  if (bits) atomic_or((volatile __global uint*)status, bits);
}

// hash_adam_dense: the same update over every entry e < entries (for backwards that keep no lists: the
// atomic paths, or sums over data-parallel ranks), clearing marks[e] when clear_marks (the lists of a
// backward whose sums were replaced are dropped; the host empties their counts).
__kernel void hash_adam_dense(__global long* accumulator, __global uchar* marks, const uint clear_marks,
                              const uint entries, __global const uint* flag, const float inv_scale,
                              __global float* params, __global float* m, __global float* v, const uint table_offset,
                              const float beta1, const float beta2, const float epsilon, const float step_size,
                              const float inv_sqrt_bias2, __global uint* status) {
  const uint e = get_global_id(0);
  if (e >= entries) return;
  if (clear_marks) marks[e] = (uchar)0;
  const uint flagged = *flag;
  uint bits = hash_adam_entry(e, accumulator, flagged, inv_scale, params, m, v, table_offset, beta1, beta2, epsilon,
                              step_size, inv_sqrt_bias2);
  if (e == 0u && flagged) bits |= 1u;
  if (bits) atomic_or((volatile __global uint*)status, bits);
}

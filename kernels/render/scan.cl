// Exclusive prefix sums of uint counts (Blelloch-style two-level scheme: scan inside work-group
// blocks, scan the block totals, add them back). Used to turn per-ray sample counts into offsets.

#ifndef NERFCL_SCAN_WG
#define NERFCL_SCAN_WG 128 /* work-items per group; must match the host's local size */
#endif
#ifndef NERFCL_SCAN_ITEMS
#define NERFCL_SCAN_ITEMS 8 /* consecutive elements per work-item */
#endif
#define NERFCL_SCAN_BLOCK (NERFCL_SCAN_WG * NERFCL_SCAN_ITEMS)

// scan_blocks: for every block b of NERFCL_SCAN_BLOCK elements,
//   out[i] = sum_{b*BLOCK <= j < i} x_j  for i < n_out,   block_sums[b] = sum_{j in block b} x_j,
// with x_j = in[j] for j < n_in and 0 beyond (so n_out = n_in + 1 gives out[n_in] = the block's total
// up to n_in). Shapes: in [n_in], out [n_out], block_sums [ceil(n_out / BLOCK)]. in and out may be the
// same buffer (each work-item reads its elements before writing them). Sums wrap modulo 2^32.
__kernel __attribute__((reqd_work_group_size(NERFCL_SCAN_WG, 1, 1))) void scan_blocks(
    __global const uint* in, const uint n_in, const uint n_out, __global uint* out, __global uint* block_sums) {
  __local uint partial[NERFCL_SCAN_WG];
  const uint lid = get_local_id(0);
  const uint base = get_group_id(0) * NERFCL_SCAN_BLOCK + lid * NERFCL_SCAN_ITEMS;
  uint values[NERFCL_SCAN_ITEMS];
  uint sum = 0;
  for (uint i = 0; i < NERFCL_SCAN_ITEMS; ++i) {
    const uint index = base + i;
    values[i] = index < n_in ? in[index] : 0u;
    sum += values[i];
  }
  partial[lid] = sum;
  barrier(CLK_LOCAL_MEM_FENCE);
  // Hillis-Steele inclusive scan of the per-item sums: after the pass with stride s, partial[l] holds
  // the sum of items max(0, l - 2s + 1) .. l.
  for (uint stride = 1; stride < NERFCL_SCAN_WG; stride <<= 1) {
    const uint left = lid >= stride ? partial[lid - stride] : 0u;
    barrier(CLK_LOCAL_MEM_FENCE);
    partial[lid] += left;
    barrier(CLK_LOCAL_MEM_FENCE);
  }
  uint running = partial[lid] - sum;  // exclusive prefix of this item inside the block
  for (uint i = 0; i < NERFCL_SCAN_ITEMS; ++i) {
    const uint index = base + i;
    if (index < n_out) out[index] = running;
    running += values[i];
  }
  if (lid == NERFCL_SCAN_WG - 1) block_sums[get_group_id(0)] = partial[NERFCL_SCAN_WG - 1];
}

// scan_add: out[i] += block_offsets[i / BLOCK] for i < n_out, where block_offsets is the exclusive scan
// of the block totals. Shapes: out [n_out], block_offsets [ceil(n_out / BLOCK)].
__kernel void scan_add(__global uint* out, const uint n_out, __global const uint* block_offsets) {
  const uint i = get_global_id(0);
  if (i >= n_out) return;
  out[i] += block_offsets[i / NERFCL_SCAN_BLOCK];
}

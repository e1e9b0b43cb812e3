// nerfcl's own GEMM, shaped for CPU devices: C = alpha · op(A) · B + beta · C, row-major floats.
// op(A) is m×k: element (i, p) at a[a_offset + i·a_row_step + p·a_k_step] (A untransposed:
// steps lda, 1; transposed: 1, lda). B is k×n with contiguous rows: (p, j) at b[b_offset + p·ldb + j]
// (the host transposes a Bᵀ operand into scratch first). C (i, j) at out[out_offset + i·ldo + j].
//
// Why a kernel of its own: PoCL runs a work-group as a loop over its work-items and vectorises across
// them; CLBlast's tiles come out at about half of what a CPU's FMA units do. Here every work-group is
// one work-item that holds a GEMM_TM × 32 block of C in registers as 2·GEMM_TM float16 vectors and, for
// each p, adds a(i, p) · B[p, j0 .. j0+31] to each row (one broadcast, two vector FMAs per row): the
// register-blocked outer-product loop of a CPU BLAS, which PoCL compiles to AVX-512 FMAs with a
// broadcast operand (kernels with vectors of 16 floats; narrower vector units split them).
//
// Work decomposition (the host's choice, gemm_cpu.cpp): work-item w covers rows
// [rb·rows_per_item, +rows_per_item) and the k range [ks·k_per_item, +k_per_item), with
// rb = w mod row_blocks, ks = w / row_blocks. With one k slice the item writes C itself; with more
// (split-k, for k ≫ m, n: the weight gradients dW = dYᵀ X) slice ks writes its own partial sum
// matrix at out + ks·slice_elements, which gemm_cpu_reduce adds in slice order (deterministic).
// Within an item, the k range runs in blocks of k_block rows (each block's A and B rows stay in
// cache while every tile of the item uses them); a block after the first reloads the sums so far.
//
// Edges without masks: a tile is always GEMM_TM full rows and 2 × 16 full columns (the host builds
// the program with GEMM_TM ≤ m, and this path needs n ≥ 16). A tile that would run past row m or
// column n is shifted back to end at m or n; it recomputes rows/columns an earlier tile owns and
// stores only its own (i0 ≤ i < the item's row end, j ≥ j0). Columns n < 16 take the scalar path.
//
// Accumulation: a tile sums s = Σ a(i, p) · b(p, j) over one k block's p in registers, then stores
// out = alpha · s + beta · out after the first block (beta = 0 never reads out: it may hold NaN, as
// in BLAS) and out = alpha · s + out after a later one; split-k passes alpha 1, beta 0 and the
// reduction applies them. Sums run over p in increasing order within an item: a result depends on
// the plan (which follows the core count), never on timing or scheduling. Rows a shifted tile does
// not own are never read or stored (another item may be writing them).
// Indices are 32-bit: the host checks every extent is below 2^32.

#ifndef GEMM_TM
#define GEMM_TM 8  // rows per register tile (2·GEMM_TM accumulators + 2 B vectors of 32 vector registers)
#endif

// Stores C[row, js .. js+15] = alpha · acc + (first block: beta · C, later: C) for the columns
// j ≥ first (js < first: an edge chunk shifted left, whose first lanes belong to the tile before).
inline void gemm_cpu_store16(__global float* row, const uint js, const uint first, const float16 acc,
                             const bool first_block, const float alpha, const float beta) {
  const float keep = first_block ? beta : 1.0f;  // factor of the old value
  if (js >= first) {
    float16 v = alpha * acc;
    if (keep != 0.0f) v = fma((float16)(keep), vload16(0, row + js), v);
    vstore16(v, 0, row + js);
    return;
  }
  float lane[16];
  vstore16(acc, 0, lane);
  for (uint q = first - js; q < 16; ++q) {
    float v = alpha * lane[q];
    if (keep != 0.0f) v = fma(keep, row[js + q], v);
    row[js + q] = v;
  }
}

// One GEMM_TM × 32 tile over the k rows [kb, ke): columns ja .. ja+15 and jb .. jb+15 (jb = ja + 16
// except for 16 ≤ n < 32, where the two chunks overlap), rows i_start .. i_start + GEMM_TM - 1,
// stored where i_first ≤ i < i_end and j ≥ j_first.
inline void gemm_cpu_tile32(__global const float* a, const uint a_row_step, const uint a_k_step,
                            __global const float* b, const uint ldb, __global float* out, const uint ldo,
                            const uint i_start, const uint i_first, const uint i_end, const uint ja, const uint jb,
                            const uint j_first, const uint kb, const uint ke, const bool first_block,
                            const float alpha, const float beta) {
  float16 c0[GEMM_TM], c1[GEMM_TM];
#pragma unroll
  for (int r = 0; r < GEMM_TM; ++r) {
    c0[r] = (float16)(0.0f);
    c1[r] = (float16)(0.0f);
  }
  __global const float* ap = a + i_start * a_row_step + kb * a_k_step;
  __global const float* bp = b + kb * ldb;
  for (uint p = kb; p < ke; ++p) {
    const float16 b0 = vload16(0, bp + ja), b1 = vload16(0, bp + jb);
#pragma unroll
    for (int r = 0; r < GEMM_TM; ++r) {
      const float16 air = (float16)(ap[r * a_row_step]);  // a(i_start + r, p), broadcast
      c0[r] = fma(air, b0, c0[r]);
      c1[r] = fma(air, b1, c1[r]);
    }
    ap += a_k_step;
    bp += ldb;
  }
  const uint first_b = max(j_first, ja + 16);
#pragma unroll
  for (int r = 0; r < GEMM_TM; ++r) {
    if (i_start + r < i_first || i_start + r >= i_end) continue;
    __global float* row = out + (i_start + r) * ldo;
    gemm_cpu_store16(row, ja, j_first, c0[r], first_block, alpha, beta);
    gemm_cpu_store16(row, jb, first_b, c1[r], first_block, alpha, beta);
  }
}

// The scalar path for n < 16 (the density and colour heads): GEMM_TM rows, one column at a time.
inline void gemm_cpu_tile_narrow(__global const float* a, const uint a_row_step, const uint a_k_step,
                                 __global const float* b, const uint ldb, __global float* out, const uint ldo,
                                 const uint n, const uint i_start, const uint i_first, const uint i_end, const uint kb,
                                 const uint ke, const bool first_block, const float alpha, const float beta) {
  for (uint j = 0; j < n; ++j) {
    float acc[GEMM_TM];
#pragma unroll
    for (int r = 0; r < GEMM_TM; ++r) acc[r] = 0.0f;
    __global const float* ap = a + i_start * a_row_step + kb * a_k_step;
    __global const float* bp = b + kb * ldb + j;
    for (uint p = kb; p < ke; ++p) {
      const float bj = *bp;
#pragma unroll
      for (int r = 0; r < GEMM_TM; ++r) acc[r] = fma(ap[r * a_row_step], bj, acc[r]);
      ap += a_k_step;
      bp += ldb;
    }
    const float keep = first_block ? beta : 1.0f;  // factor of the old value
#pragma unroll
    for (int r = 0; r < GEMM_TM; ++r) {
      if (i_start + r < i_first || i_start + r >= i_end) continue;
      __global float* c = out + (i_start + r) * ldo + j;
      float v = alpha * acc[r];
      if (keep != 0.0f) v = fma(keep, *c, v);
      *c = v;
    }
  }
}

// gemm_cpu_tiles: one work-item per work-group; global size row_blocks · k_slices (see above).
// Shapes: a, b as above; out holds C (one slice) or k_slices partial matrices of slice_elements
// (m·n, ld n) each.
__kernel __attribute__((reqd_work_group_size(1, 1, 1))) void gemm_cpu_tiles(
    __global const float* a, const uint a_offset, const uint a_row_step, const uint a_k_step,
    __global const float* b, const uint b_offset, const uint ldb, __global float* out, const uint out_offset,
    const uint ldo, const uint slice_elements, const uint m, const uint n, const uint k, const uint row_blocks,
    const uint rows_per_item, const uint k_per_item, const uint k_block, const float alpha, const float beta) {
  const uint item = get_global_id(0);
  const uint row_begin = (item % row_blocks) * rows_per_item, slice = item / row_blocks;
  const uint row_end = min(m, row_begin + rows_per_item);
  const uint k_begin = slice * k_per_item, k_end = min(k, k_begin + k_per_item);
  if (row_begin >= row_end || k_begin >= k_end) return;
  a += a_offset;
  b += b_offset;
  out += out_offset + slice * slice_elements;
  for (uint kb = k_begin; kb < k_end; kb += k_block) {
    const uint ke = min(k_end, kb + k_block);
    const bool first_block = kb == k_begin;
    for (uint i0 = row_begin; i0 < row_end; i0 += GEMM_TM) {
      const uint i_start = min(i0, m - GEMM_TM);  // shifted back at the bottom edge (m ≥ GEMM_TM)
      if (n < 16) {
        gemm_cpu_tile_narrow(a, a_row_step, a_k_step, b, ldb, out, ldo, n, i_start, i0, row_end, kb, ke, first_block,
                             alpha, beta);
        continue;
      }
      for (uint j0 = 0; j0 < n; j0 += 32) {
        // Chunk starts: a full tile, else the last 32 columns (n ≥ 32), else columns 0 and n - 16.
        const uint ja = j0 + 32 <= n ? j0 : (n >= 32 ? n - 32 : 0);
        const uint jb = j0 + 32 <= n ? j0 + 16 : n - 16;
        gemm_cpu_tile32(a, a_row_step, a_k_step, b, ldb, out, ldo, i_start, i0, row_end, ja, jb, j0, kb, ke,
                        first_block, alpha, beta);
      }
    }
  }
}

// gemm_cpu_reduce: C(i, j) = alpha · Σ_s partial[s·m·n + i·n + j] + beta · C(i, j), the slices summed
// in order s = 0, 1, ... (the same result on every run and device). beta = 0 never reads C.
// Shapes: partial float[slices·m·n]; C (i, j) at c[c_offset + i·ldc + j]. One work-item per element.
__kernel void gemm_cpu_reduce(__global const float* partial, const uint slices, const uint m, const uint n,
                              __global float* c, const uint c_offset, const uint ldc, const float alpha,
                              const float beta) {
  const uint e = get_global_id(0);
  if (e >= m * n) return;
  float sum = 0.0f;
  for (uint s = 0; s < slices; ++s) sum += partial[s * (m * n) + e];
  __global float* target = c + c_offset + (e / n) * ldc + e % n;
  float v = alpha * sum;
  if (beta != 0.0f) v = fma(beta, *target, v);
  *target = v;
}

// gemm_cpu_transpose: dst[c·rows + r] = src[src_offset + r·lds + c] for r < rows, c < cols (a Bᵀ
// operand, stored n×k, into the k×n layout gemm_cpu_tiles reads). One work-item per element.
__kernel void gemm_cpu_transpose(__global const float* src, const uint src_offset, const uint lds, const uint rows,
                                 const uint cols, __global float* dst) {
  const uint e = get_global_id(0);
  if (e >= rows * cols) return;
  const uint c = e / rows, r = e % rows;
  dst[e] = src[src_offset + r * lds + c];
}

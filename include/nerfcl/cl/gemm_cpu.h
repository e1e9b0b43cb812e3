// nerfcl's own GEMM kernel for CPU devices (kernels/cl/gemm_cpu.cl): register tiles of float16
// vectors, one work-item per work-group, split-k with an ordered second pass for k ≫ m, n. gemm()
// (cl/gemm.h) runs it instead of CLBlast where the context's GemmRouting says so; tests and the
// tuner call it directly.
#pragma once

#include <cstddef>
#include <string>

#include "nerfcl/cl/buffer.h"
#include "nerfcl/cl/context.h"
#include "nerfcl/cl/gemm.h"

namespace nerfcl {

// How one call is cut into work-items (see the kernel's header comment).
struct GemmCpuPlan {
  std::size_t tile_rows = 8;      // GEMM_TM: rows per register tile (≤ m)
  std::size_t rows_per_item = 0;  // a multiple of tile_rows (or m)
  std::size_t row_blocks = 0;
  std::size_t k_per_item = 0;
  std::size_t k_slices = 1;  // > 1: split-k into partial sums, then the ordered reduction
  std::size_t k_block = 0;   // k rows per cache block (each block reloads the sums so far)
  std::size_t items() const { return row_blocks * k_slices; }
  std::string to_string() const;
};

// The plan gemm_cpu uses on a device with compute_units cores. Split-k when C is small and k long
// (k ≥ 2048, k ≥ 8·max(m, n), m·n ≤ 2^20: the weight gradients dW = dYᵀ X of a layer over a batch):
// each item then covers all of C for k/k_slices rows of the sum, in blocks of 128 that stay in cache.
// Otherwise the rows of C are cut into about 16 items per core, and a long sum runs in blocks of
// 256 rows (fewer for n > 256: a block's rows of B stay within 256 KB).
GemmCpuPlan plan_gemm_cpu(unsigned compute_units, std::size_t m, std::size_t n, std::size_t k);

// C = alpha·op(A)·op(B) + beta·C with gemm()'s contract (row-major, offsets and leading dimensions in
// elements, beta = 0 never reads C). Shapes are checked by gemm(); this checks the 32-bit extents the
// kernel indexes with. A Bᵀ operand is transposed into scratch first (k·n floats); split-k keeps its
// partial sums in scratch (k_slices·m·n floats), grown on demand and held per context. With a plan,
// that plan runs instead of plan_gemm_cpu's (tests); its fields must be consistent.
void gemm_cpu(Context& ctx, Transpose ta, Transpose tb, std::size_t m, std::size_t n, std::size_t k, float alpha,
              const DeviceBuffer<float>& a, std::size_t a_offset, std::size_t lda, const DeviceBuffer<float>& b,
              std::size_t b_offset, std::size_t ldb, float beta, DeviceBuffer<float>& c, std::size_t c_offset,
              std::size_t ldc, const GemmCpuPlan* plan = nullptr);

// Floats of scratch held for ctx, and its release (gemm_release_workspace calls it).
std::size_t gemm_cpu_scratch_floats(const Context& ctx);
void gemm_cpu_release(const Context& ctx) noexcept;

}  // namespace nerfcl

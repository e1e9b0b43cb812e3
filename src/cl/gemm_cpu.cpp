// Host routine of nerfcl's CPU GEMM: the work plan, scratch per context, the Bᵀ transpose, the tile
// kernel and the split-k reduction.
#include "nerfcl/cl/gemm_cpu.h"

#include <algorithm>
#include <limits>
#include <map>
#include <mutex>
#include <sstream>

namespace nerfcl {

namespace {
constexpr const char* kFile = "cl/gemm_cpu.cl";
constexpr std::size_t kTileRows = 8;                 // GEMM_TM: 16 of the 32 AVX-512 registers accumulate
constexpr std::size_t kItemsPerUnit = 16;            // work-items per core: PoCL hands them out dynamically
constexpr std::size_t kSplitMinK = 2048;             // split-k only for sums at least this long ...
constexpr std::size_t kSplitMaxMn = 1 << 20;         // ... into partial matrices of at most this many floats
constexpr std::size_t kSplitBlock = 128;             // k rows per cache block: 2 × 128 × 256 floats = 256 KB
constexpr std::size_t kSplitMinSlice = 512;          // k rows per slice at least (partials cost m·n per slice)
constexpr std::size_t kDirectBlock = 256;            // k rows per cache block without split-k, at most ...
constexpr std::size_t kDirectBlockFloats = 1 << 16;  // ... and B's rows of a block within 256 KB
constexpr std::size_t kSplitMaxScratch = 1 << 24;    // partial sums held in scratch at most (64 MiB)
// Measured on a 2-core AMD EPYC (AVX-512, PoCL 3.1), m = n = 256, k = 65536 AᵀB: 32 slices of 2048
// rows in blocks of 128 310 GFLOP/s, 64 slices of 1024 in blocks of 64 274 (OpenBLAS 300, CLBlast tuned 106).
// kItemsPerUnit, kSplitMinK, kSplitMaxMn and kDirectBlock were set once from that experiment and the
// cache sizes (1 MB L2), not searched; `nerfcl bench gemm` times the result on the network's shapes.

std::size_t ceil_div(std::size_t x, std::size_t y) { return (x + y - 1) / y; }
std::size_t round_up(std::size_t x, std::size_t y) { return ceil_div(x, y) * y; }

cl_uint to_uint(std::size_t value, const std::string& what) {
  require(value <= std::numeric_limits<cl_uint>::max(),
          "gemm_cpu: " + what + " (" + std::to_string(value) + ") exceeds 2^32 - 1");
  return static_cast<cl_uint>(value);
}

struct Scratch {
  DeviceBuffer<float> transposed_b;
  DeviceBuffer<float> partial;
};
std::mutex& scratch_mutex() {
  static std::mutex mutex;
  return mutex;
}
std::map<const Context*, Scratch>& scratches() {
  static std::map<const Context*, Scratch> map;
  return map;
}
DeviceBuffer<float>& grown(Context& ctx, DeviceBuffer<float>& buffer, std::size_t floats, const char* name) {
  // The in-order queue finishes earlier calls that read the old buffer before it is released.
  if (buffer.size() < floats) buffer = DeviceBuffer<float>(ctx, floats, name);
  return buffer;
}

void check_plan(const GemmCpuPlan& p, std::size_t m, std::size_t k) {
  to_uint(p.rows_per_item, "rows per item");
  to_uint(p.k_per_item, "k per item");
  to_uint(p.items(), "work-items");
  const bool ok = p.k_block <= k && p.tile_rows >= 1 && p.tile_rows <= m && p.rows_per_item > 0 &&
                  (p.rows_per_item % p.tile_rows == 0 || p.rows_per_item >= m) &&
                  p.row_blocks == ceil_div(m, p.rows_per_item) && p.k_per_item > 0 && p.k_slices >= 1 &&
                  p.k_slices == ceil_div(k, p.k_per_item) && p.k_block > 0;
  require(ok, "gemm_cpu: inconsistent plan " + p.to_string());
}
}  // namespace

std::string GemmCpuPlan::to_string() const {
  std::ostringstream out;
  out << "tile_rows " << tile_rows << ", " << row_blocks << " row blocks of " << rows_per_item << ", " << k_slices
      << " k slices of " << k_per_item << " in blocks of " << k_block;
  return out.str();
}

GemmCpuPlan plan_gemm_cpu(unsigned compute_units, std::size_t m, std::size_t n, std::size_t k) {
  GemmCpuPlan plan;
  plan.tile_rows = std::min(kTileRows, m);
  const std::size_t items = kItemsPerUnit * std::max(1u, compute_units);
  if (k >= kSplitMinK && k >= 8 * std::max(m, n) && m * n <= kSplitMaxMn) {
    plan.rows_per_item = m;  // one item covers all of C for its slice of the sum
    plan.row_blocks = 1;
    plan.k_slices = std::max<std::size_t>(1, std::min({items, k / kSplitMinSlice, kSplitMaxScratch / (m * n)}));
    plan.k_per_item = round_up(ceil_div(k, plan.k_slices), kSplitBlock);
    plan.k_slices = ceil_div(k, plan.k_per_item);
    plan.k_block = kSplitBlock;
    if (plan.k_slices == 1) plan.k_block = plan.k_per_item;
    return plan;
  }
  plan.rows_per_item = round_up(ceil_div(m, items), plan.tile_rows);
  plan.row_blocks = ceil_div(m, plan.rows_per_item);
  plan.k_per_item = k;
  plan.k_slices = 1;
  // A long sum runs in cache blocks whose rows of B (k_block × n) stay in a 1 MB L2 while every tile
  // of the item passes over them, instead of streaming B from memory once per row tile.
  const std::size_t block = std::clamp<std::size_t>(kDirectBlockFloats / n, 32, kDirectBlock);
  plan.k_block = k <= 2 * block ? k : block;
  return plan;
}

void gemm_cpu(Context& ctx, Transpose ta, Transpose tb, std::size_t m, std::size_t n, std::size_t k, float alpha,
              const DeviceBuffer<float>& a, std::size_t a_offset, std::size_t lda, const DeviceBuffer<float>& b,
              std::size_t b_offset, std::size_t ldb, float beta, DeviceBuffer<float>& c, std::size_t c_offset,
              std::size_t ldc, const GemmCpuPlan* given) {
  if (m == 0 || n == 0) return;
  require(k > 0, "gemm_cpu: k must be positive");
  const GemmCpuPlan plan = given ? *given : plan_gemm_cpu(ctx.info().compute_units, m, n, k);
  check_plan(plan, m, k);
  // Every index the kernels form stays below 2^32: operand extents, C's, the partial sums'.
  to_uint(a_offset + (ta == Transpose::No ? (m - 1) * lda + k : (k - 1) * lda + m), "A's extent");
  to_uint(b_offset + (tb == Transpose::No ? (k - 1) * ldb + n : (n - 1) * ldb + k), "B's extent");
  to_uint(c_offset + (m - 1) * ldc + n, "C's extent");
  to_uint(plan.k_slices * m * n, "the partial sums' extent");

  std::lock_guard<std::mutex> lock(scratch_mutex());
  Scratch& scratch = scratches()[&ctx];
  // B in the layout the tiles read: k×n with contiguous rows.
  const DeviceBuffer<float>* b_rows = &b;
  cl_uint b_rows_offset = static_cast<cl_uint>(b_offset), b_rows_ld = static_cast<cl_uint>(ldb);
  if (tb == Transpose::Yes) {
    DeviceBuffer<float>& t = grown(ctx, scratch.transposed_b, k * n, "gemm_cpu.transposed_b");
    ctx.run(ctx.kernel(kFile, "gemm_cpu_transpose"), {n * k, ctx.default_local_size()}, b,
            static_cast<cl_uint>(b_offset), static_cast<cl_uint>(ldb), static_cast<cl_uint>(n), static_cast<cl_uint>(k),
            t);
    b_rows = &t;
    b_rows_offset = 0;
    b_rows_ld = static_cast<cl_uint>(n);
  }
  const cl_uint a_row_step = static_cast<cl_uint>(ta == Transpose::No ? lda : 1);
  const cl_uint a_k_step = static_cast<cl_uint>(ta == Transpose::No ? 1 : lda);
  cl::Kernel& tiles = ctx.kernel(kFile, "gemm_cpu_tiles", {{"GEMM_TM", std::to_string(plan.tile_rows)}});
  const cl_uint mu = static_cast<cl_uint>(m), nu = static_cast<cl_uint>(n), ku = static_cast<cl_uint>(k);
  const cl_uint row_blocks = static_cast<cl_uint>(plan.row_blocks), rows = static_cast<cl_uint>(plan.rows_per_item),
                k_per_item = static_cast<cl_uint>(plan.k_per_item), k_block = static_cast<cl_uint>(plan.k_block);
  if (plan.k_slices == 1) {
    ctx.run(tiles, {plan.items(), 1}, a, static_cast<cl_uint>(a_offset), a_row_step, a_k_step, *b_rows, b_rows_offset,
            b_rows_ld, c, static_cast<cl_uint>(c_offset), static_cast<cl_uint>(ldc), cl_uint(0), mu, nu, ku, row_blocks,
            rows, k_per_item, k_block, alpha, beta);
    return;
  }
  DeviceBuffer<float>& partial = grown(ctx, scratch.partial, plan.k_slices * m * n, "gemm_cpu.partial");
  ctx.run(tiles, {plan.items(), 1}, a, static_cast<cl_uint>(a_offset), a_row_step, a_k_step, *b_rows, b_rows_offset,
          b_rows_ld, partial, cl_uint(0), nu, static_cast<cl_uint>(m * n), mu, nu, ku, row_blocks, rows, k_per_item,
          k_block, 1.0f, 0.0f);
  ctx.run(ctx.kernel(kFile, "gemm_cpu_reduce"), {m * n, ctx.default_local_size()}, partial,
          static_cast<cl_uint>(plan.k_slices), mu, nu, c, static_cast<cl_uint>(c_offset), static_cast<cl_uint>(ldc),
          alpha, beta);
}

std::size_t gemm_cpu_scratch_floats(const Context& ctx) {
  std::lock_guard<std::mutex> lock(scratch_mutex());
  auto it = scratches().find(&ctx);
  return it == scratches().end() ? 0 : it->second.transposed_b.size() + it->second.partial.size();
}

void gemm_cpu_release(const Context& ctx) noexcept {
  std::lock_guard<std::mutex> lock(scratch_mutex());
  scratches().erase(&ctx);
}

}  // namespace nerfcl

// nerfcl's CPU GEMM kernel (cl/gemm_cpu.h) against a double host GEMM: every transpose combination,
// the edge paths (m below the tile, n below 16, between 16 and 32, not a multiple of 32), split-k
// with several slices, row blocks and cache blocks, offsets, padded leading dimensions, guard
// regions, beta = 0 over NaN, bit-identical repeats, the plan rule, and gemm() routing to it.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>

#include "nerfcl/cl/gemm.h"
#include "nerfcl/cl/gemm_cpu.h"
#include "nerfcl/cl/gemm_tuning.h"
#include "support/gemm_operands.h"
#include "support/test_context.h"

using namespace nerfcl;

namespace {

struct Shape {
  std::size_t m, n, k;
};

// How a call is made: directly (with an optional forced plan) or through gemm() with a routing.
enum class Via { Direct, Routed };

// Runs one call on poisoned storage and compares every element of C with the double reference,
// and every element outside C's view with what was there (bit for bit). Returns the largest
// error / tolerance seen (< 1 passes; NaN never does).
double check_case(bool ta, bool tb, Shape s, float alpha, float beta, std::uint32_t seed,
                  const GemmCpuPlan* plan = nullptr, Via via = Via::Direct, std::vector<float>* result = nullptr) {
  Context& ctx = testing::test_context();
  INFO("m=" << s.m << " n=" << s.n << " k=" << s.k << " ta=" << ta << " tb=" << tb << " alpha=" << alpha
            << " beta=" << beta << (plan ? " plan " + plan->to_string() : std::string()));
  const testing::PaddedGemmOperands op(ta, tb, s.m, s.n, s.k, beta, seed);
  const std::size_t lda = op.lda, ldb = op.ldb, ldc = op.ldc, ao = op.ao, bo = op.bo, co = op.co;
  const std::vector<float>& c0 = op.c0;
  DeviceBuffer<float> da(ctx, op.a, "gemm_cpu.a"), db(ctx, op.b, "gemm_cpu.b"), dc(ctx, c0, "gemm_cpu.c");
  const Transpose tra = ta ? Transpose::Yes : Transpose::No, trb = tb ? Transpose::Yes : Transpose::No;
  if (via == Via::Direct)
    gemm_cpu(ctx, tra, trb, s.m, s.n, s.k, alpha, da, ao, lda, db, bo, ldb, beta, dc, co, ldc, plan);
  else
    gemm(ctx, tra, trb, s.m, s.n, s.k, alpha, da, ao, lda, db, bo, ldb, beta, dc, co, ldc);
  const std::vector<float> got = dc.download();
  if (result) *result = got;
  const GemmCpuPlan used = plan ? *plan : plan_gemm_cpu(ctx.info().compute_units, s.m, s.n, s.k);
  // Roundings beyond the k FMAs: each cache block's store (alpha · s, then the FMA with the old value:
  // two) and the reduction's addition of each k slice.
  const std::size_t partials = used.k_slices + 2 * ((used.k_per_item + used.k_block - 1) / used.k_block);
  double worst = 0.0;
  std::size_t touched = 0;
  for (std::size_t i = 0; i < s.m; ++i)
    for (std::size_t j = 0; j < s.n; ++j) {
      double sum = 0.0, magnitude = 0.0;
      for (std::size_t p = 0; p < s.k; ++p) {
        const double av = op.a_at(i, p), bv = op.b_at(p, j);
        sum += av * bv;
        magnitude += std::fabs(av * bv);
      }
      const double old = c0[co + i * ldc + j];
      const double want = double(alpha) * sum + (beta == 0.0f ? 0.0 : double(beta) * old);
      // Error bound (Higham, recursive summation): each of an item's k FMAs, the two roundings of each
      // block's store, each slice's addition in the reduction and its alpha / beta step round once, each by
      // at most u = 2^-24 of a partial result bounded by |alpha|·Σ|a·b| + |beta·c|: |error| ≤ (k + partials + 2)·u·
      // (|alpha|·Σ|a·b| + |beta·c|) to first order. Random inputs stay ~√k below it; a wrong index or a
      // lost term breaks it by O(1).
      const double beta_c = beta == 0.0f ? 0.0 : std::fabs(double(beta) * old);  // old is NaN when beta = 0
      const double tol =
          double(s.k + partials + 2) * std::ldexp(1.0, -24) * (std::fabs(double(alpha)) * magnitude + beta_c) + 1e-30;
      const double err = std::fabs(double(got[co + i * ldc + j]) - want) / tol;
      worst = std::isnan(err) ? INFINITY : std::max(worst, err);
    }
  for (std::size_t e = 0; e < got.size(); ++e) {
    if (!op.inside_c(e) && std::memcmp(&got[e], &c0[e], sizeof(float)) != 0) ++touched;
  }
  CHECK(worst < 1.0);
  CHECK(touched == 0);
  return worst;
}

}  // namespace

TEST_CASE("gemm_cpu matches a double host GEMM on every edge path and transpose combination", "[nn][gemm][gemm_cpu]") {
  // m: below the 8-row tile (1, 3), not a multiple of it (9, 33); n: the scalar path (1, 3, 15), the
  // overlapping chunks (16, 27), the shifted last tile (63, 100); k small and odd.
  const std::vector<Shape> shapes = {{1, 1, 1},    {3, 5, 7},     {9, 16, 5},  {9, 27, 33},
                                     {33, 63, 65}, {40, 100, 17}, {1, 256, 9}, {8, 15, 40}};
  std::uint32_t seed = 500;
  for (const Shape& s : shapes)
    for (int ta = 0; ta < 2; ++ta)
      for (int tb = 0; tb < 2; ++tb) {
        check_case(ta, tb, s, 1.0f, 0.0f, seed++);
        check_case(ta, tb, s, 0.5f, 1.5f, seed++);
      }
}

TEST_CASE("gemm_cpu's split-k, row blocks and cache blocks agree with the reference", "[nn][gemm][gemm_cpu]") {
  // Plans forced: several k slices whose length is not a multiple of the cache block, the last slice
  // short; several row blocks with a short last one (its shifted tile recomputes rows it must not
  // store); tile heights other than 8.
  struct Forced {
    Shape shape;
    GemmCpuPlan plan;
  };
  const std::vector<Forced> cases = {
      {{20, 40, 1000}, {8, 20, 1, 300, 4, 64}},  // 4 slices (300, 300, 300, 100), blocks of 64
      {{20, 40, 1000}, {5, 20, 1, 1000, 1, 1000}},
      {{37, 33, 50}, {8, 16, 3, 50, 1, 50}},  // row blocks 16, 16, 5
      {{37, 33, 70}, {4, 8, 5, 20, 4, 7}},    // row blocks and slices together
      {{3, 300, 2000}, {3, 3, 1, 512, 4, 128}},
      {{37, 33, 70}, {8, 16, 3, 70, 1, 16}},     // one slice in several blocks: beta applied once
      {{20, 5, 1000}, {8, 8, 3, 1000, 1, 300}},  // the narrow path in blocks
  };
  std::uint32_t seed = 900;
  for (const Forced& f : cases)
    for (int ta = 0; ta < 2; ++ta) {
      check_case(ta, false, f.shape, 1.0f, 0.0f, seed++, &f.plan);
      check_case(ta, true, f.shape, -0.75f, 0.25f, seed++, &f.plan);
    }
  Context& ctx = testing::test_context();
  GemmCpuPlan bad = cases[0].plan;
  bad.k_slices = 3;  // does not cover k = 1000 with 300 per slice
  DeviceBuffer<float> a(ctx, 20 * 1000, "a"), b(ctx, 1000 * 40, "b"), c(ctx, 20 * 40, "c");
  CHECK_THROWS_WITH(
      gemm_cpu(ctx, Transpose::No, Transpose::No, 20, 40, 1000, 1.0f, a, 0, 1000, b, 0, 40, 0.0f, c, 0, 40, &bad),
      Catch::Contains("inconsistent plan"));
  const GemmCpuPlan ragged = {8, 12, 2, 1000, 1, 256};  // 12 rows per item, not a multiple of the tile
  CHECK_THROWS_WITH(
      gemm_cpu(ctx, Transpose::No, Transpose::No, 20, 40, 1000, 1.0f, a, 0, 1000, b, 0, 40, 0.0f, c, 0, 40, &ragged),
      Catch::Contains("inconsistent plan"));
}

TEST_CASE("gemm_cpu at the network's weight-gradient shape: split-k, bit-identical when repeated",
          "[nn][gemm][gemm_cpu]") {
  // dW = dYᵀ X of a hidden layer over a batch (the simulator: 2 048 rows instead of 16 384, still split-k).
  const std::size_t rows = testing::lane_size(16384, 2048);
  Context& ctx = testing::test_context();
  const GemmCpuPlan plan = plan_gemm_cpu(ctx.info().compute_units, 64, 64, rows);
  INFO(plan.to_string());
  CHECK(plan.k_slices > 1);
  std::vector<float> first, second;
  check_case(true, false, {64, 64, rows}, 1.0f, 0.0f, 31, nullptr, Via::Direct, &first);
  check_case(true, false, {64, 64, rows}, 1.0f, 0.0f, 31, nullptr, Via::Direct, &second);
  CHECK(std::memcmp(first.data(), second.data(), first.size() * sizeof(float)) == 0);
  // The plan's rule: split-k for a long sum into a small C, about 16 items per core, blocks of 128;
  // row blocks (a multiple of the tile) for the forward products.
  const GemmCpuPlan dw = plan_gemm_cpu(2, 256, 256, 65536);
  CHECK(dw.k_slices == 32);
  CHECK(dw.k_per_item == 2048);
  CHECK(dw.k_block == 128);
  CHECK(dw.row_blocks == 1);
  const GemmCpuPlan forward = plan_gemm_cpu(2, 65536, 256, 256);
  CHECK(forward.k_slices == 1);
  CHECK(forward.rows_per_item == 2048);
  CHECK(forward.row_blocks == 32);
  CHECK(forward.k_block == 256);
  CHECK(plan_gemm_cpu(2, 2048, 256, 2048).k_block == 256);  // a long sum without split-k: cache blocks
  CHECK(plan_gemm_cpu(2, 2048, 2048, 2048).k_block == 32);  // of at most 256 KB of B
  CHECK(plan_gemm_cpu(2, 3, 256, 65536).tile_rows == 3);
  CHECK(plan_gemm_cpu(1024, 1024, 1024, 65536).k_slices == 16);  // scratch capped at 2^24 floats
}

TEST_CASE("gemm() runs nerfcl's kernel where the routing says so, and CLBlast elsewhere", "[nn][gemm][gemm_cpu]") {
  Context& ctx = testing::test_context();
  GemmParameterGuard guard(ctx);  // puts the routing back, also when a check throws
  GemmRouting routing;
  routing.engine[1][0] = GemmEngine::Nerfcl;  // A^T B only
  set_gemm_routing(ctx, routing);
  CHECK(gemm_routing(ctx) == routing);
  gemm_release_workspace(ctx);
  CHECK(gemm_cpu_scratch_floats(ctx) == 0);
  // A split-k call through gemm() grows nerfcl's scratch; the other combinations leave it alone.
  check_case(false, true, {40, 33, 3000}, 1.0f, 0.0f, 71, nullptr, Via::Routed);
  CHECK(gemm_cpu_scratch_floats(ctx) == 0);
  check_case(true, false, {40, 33, 3000}, 1.0f, 0.0f, 72, nullptr, Via::Routed);
  CHECK(gemm_cpu_scratch_floats(ctx) > 0);
  set_gemm_routing(ctx, GemmRouting::all(GemmEngine::Nerfcl));
  for (int ta = 0; ta < 2; ++ta)
    for (int tb = 0; tb < 2; ++tb) check_case(ta, tb, {33, 63, 65}, 0.5f, 1.5f, 80 + 2 * ta + tb, nullptr, Via::Routed);
  CHECK(parse_gemm_engine("nerfcl") == GemmEngine::Nerfcl);
  CHECK_THROWS_WITH(parse_gemm_engine("cublas"), Catch::Contains("expected clblast or nerfcl"));
}

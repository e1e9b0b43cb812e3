// The CLBlast GEMM wrapper against a double-precision host GEMM: every transpose combination,
// offsets and padded leading dimensions, guard regions, beta = 0 over NaN, shape errors, the
// reusable workspace and the shape recorder.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>

#include "nerfcl/cl/gemm.h"
#include "nn_reference.h"
#include "support/gemm_operands.h"
#include "support/test_context.h"

using namespace nerfcl;

namespace {

// C = alpha·op(A)·op(B) + beta·C over row-major storage, as documented in gemm.h.
// Rows i of C with checked(i) only (the big cases sample rows).
bool checked_row(std::size_t i, std::size_t m, std::size_t row_stride) { return i % row_stride == 0 || i + 1 == m; }

void host_gemm(bool ta, bool tb, std::size_t m, std::size_t n, std::size_t k, double alpha, const std::vector<float>& a,
               std::size_t ao, std::size_t lda, const std::vector<float>& b, std::size_t bo, std::size_t ldb,
               double beta, std::vector<double>& c, std::size_t co, std::size_t ldc, std::size_t row_stride) {
  for (std::size_t i = 0; i < m; ++i)
    for (std::size_t j = 0; j < n && checked_row(i, m, row_stride); ++j) {
      double s = 0.0;
      for (std::size_t p = 0; p < k; ++p) {
        const double av = ta ? a[ao + p * lda + i] : a[ao + i * lda + p];
        const double bv = tb ? b[bo + j * ldb + p] : b[bo + p * ldb + j];
        s += av * bv;
      }
      double& cv = c[co + i * ldc + j];
      cv = alpha * s + (beta == 0.0 ? 0.0 : beta * cv);
    }
}

struct Case {
  std::size_t m, n, k;
};

void check_gemm(bool ta, bool tb, Case s, float alpha, float beta, std::uint32_t seed, std::size_t row_stride = 1) {
  Context& ctx = testing::test_context();
  INFO("m=" << s.m << " n=" << s.n << " k=" << s.k << " ta=" << ta << " tb=" << tb << " beta=" << beta);
  // Padded leading dimensions and non-zero offsets exercise CLBlast's offset/ld handling.
  const testing::PaddedGemmOperands op(ta, tb, s.m, s.n, s.k, beta, seed);
  const std::size_t lda = op.lda, ldb = op.ldb, ldc = op.ldc, ao = op.ao, bo = op.bo, co = op.co;
  const std::vector<float>&a = op.a, &b = op.b, &c0 = op.c0;
  DeviceBuffer<float> da(ctx, a, "gemm.a"), db(ctx, b, "gemm.b"), dc(ctx, c0, "gemm.c");
  gemm(ctx, ta ? Transpose::Yes : Transpose::No, tb ? Transpose::Yes : Transpose::No, s.m, s.n, s.k, alpha, da, ao, lda,
       db, bo, ldb, beta, dc, co, ldc);
  const std::vector<float> got = dc.download();
  std::vector<double> want(c0.begin(), c0.end());
  host_gemm(ta, tb, s.m, s.n, s.k, alpha, a, ao, lda, b, bo, ldb, beta, want, co, ldc, row_stride);
  // CLBlast sums each output's k products in order (an FMA or a rounded product, then an add): ≤ 2^-24·|partial sum|
  // per step, and partial sums of these zero-mean terms stay ≲ √k, so ≲ 2^-24·k^1.5 in the worst sign pattern (within
  // 1e-6·k up to k ≈ 280), ~2^-24·k/7 typical (k = 65539: ~6e-4 vs 0.066). 1e-6 absolute: alpha, beta·C roundings.
  const double tol = 1e-6 * double(s.k) + 1e-6;
  std::size_t bad = 0, touched = 0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    if (op.inside_c(i)) {
      if (checked_row((i - co) / ldc, s.m, row_stride) && !(std::fabs(got[i] - want[i]) <= tol)) ++bad;
    } else if (!(std::memcmp(&got[i], &c0[i], sizeof(float)) == 0)) {
      ++touched;  // padding, offset prefix, guard: outside C's view BLAS writes nothing, bit-identical on any device
    }
  }
  CHECK(bad == 0);
  CHECK(touched == 0);
}

}  // namespace

TEST_CASE("gemm matches a double host GEMM for every transpose combination", "[nn][gemm]") {
  const std::vector<Case> cases = {{1, 1, 1}, {7, 5, 3}, {33, 17, 65}, {257, 63, 129}};
  std::uint32_t seed = 100;
  for (const Case& s : cases)
    for (int ta = 0; ta < 2; ++ta)
      for (int tb = 0; tb < 2; ++tb) {
        check_gemm(ta, tb, s, 1.0f, 0.0f, seed++);
        check_gemm(ta, tb, s, 0.5f, 1.5f, seed++);
      }
}

TEST_CASE("gemm at the MLP's big shapes takes CLBlast's indirect path with a reused workspace", "[nn][gemm]") {
  Context& ctx = testing::test_context();
  // CLBlast switches to its indirect (padded, temp-buffer) kernel when m·n·k ≥ XGEMM_MIN_INDIRECT_SIZE³
  // (896³ on PoCL's default tuning): these are the layer shapes of a large batch (forward, dW),
  // with odd sizes; sampled rows are compared.
  // On the simulator the long side shrinks to 259 rows (CLBlast may then pick its direct kernel, and
  // the test says so): 10^9 multiply-adds would take it hours.
  const std::size_t rows = testing::lane_size(65539, 259);
  check_gemm(false, true, {rows, 67, 255}, 1.0f, 0.0f, 7, 997);  // m·n·k = 1040³ on a real device
  const std::size_t bytes = gemm_workspace_bytes(ctx);
  check_gemm(true, false, {67, 255, rows}, 1.0f, 1.0f, 8, 11);
  if (bytes == 0) {
    WARN("CLBlast used its direct kernel on this device: the workspace was not exercised");
  } else {
    const std::size_t grown = gemm_workspace_bytes(ctx);
    CHECK(grown >= bytes);
    check_gemm(false, true, {rows, 67, 255}, 0.5f, 1.0f, 9, 997);
    CHECK(gemm_workspace_bytes(ctx) == grown);  // reused, not reallocated, for a shape seen before
  }
}

TEST_CASE("gemm rejects shapes that do not fit their buffers", "[nn][gemm]") {
  Context& ctx = testing::test_context();
  DeviceBuffer<float> a(ctx, 6 * 4, "gemm.small_a"), b(ctx, 4 * 5, "gemm.small_b"), c(ctx, 6 * 5, "gemm.small_c");
  CHECK_NOTHROW(gemm(ctx, Transpose::No, Transpose::No, 6, 5, 4, 1.0f, a, 0, 4, b, 0, 5, 0.0f, c, 0, 5));
  CHECK_THROWS_WITH(gemm(ctx, Transpose::No, Transpose::No, 6, 5, 4, 1.0f, a, 1, 4, b, 0, 5, 0.0f, c, 0, 5),
                    Catch::Contains("m=6 n=5 k=4") && Catch::Contains("gemm.small_a"));
  CHECK_THROWS_WITH(gemm(ctx, Transpose::No, Transpose::No, 7, 5, 4, 1.0f, a, 0, 4, b, 0, 5, 0.0f, c, 0, 5),
                    Catch::Contains("m=7"));
  CHECK_THROWS_WITH(gemm(ctx, Transpose::No, Transpose::No, 6, 5, 4, 1.0f, a, 0, 3, b, 0, 5, 0.0f, c, 0, 5),
                    Catch::Contains("leading dimension of A"));
  CHECK_THROWS_WITH(gemm(ctx, Transpose::Yes, Transpose::No, 6, 5, 4, 1.0f, a, 0, 4, b, 0, 5, 0.0f, c, 0, 5),
                    Catch::Contains("A^T"));  // stored 4x6 needs ld >= 6
  CHECK_THROWS_WITH(gemm(ctx, Transpose::No, Transpose::No, 6, 5, 0, 1.0f, a, 0, 4, b, 0, 5, 0.0f, c, 0, 5),
                    Catch::Contains("k must be positive"));
  CHECK_NOTHROW(gemm(ctx, Transpose::No, Transpose::No, 0, 5, 4, 1.0f, a, 0, 4, b, 0, 5, 0.0f, c, 0, 5));
}

TEST_CASE("GemmShapeRecorder lists each shape once in call order", "[nn][gemm]") {
  Context& ctx = testing::test_context();
  DeviceBuffer<float> a(ctx, 64, "gemm.rec_a"), b(ctx, 64, "gemm.rec_b"), c(ctx, 64, "gemm.rec_c");
  std::vector<GemmShape> shapes;
  {
    GemmShapeRecorder recorder;
    gemm(ctx, Transpose::No, Transpose::Yes, 4, 3, 2, 1.0f, a, 0, 2, b, 0, 2, 0.0f, c, 0, 3);
    gemm(ctx, Transpose::Yes, Transpose::No, 3, 2, 4, 1.0f, a, 0, 3, b, 0, 2, 0.0f, c, 0, 2);
    gemm(ctx, Transpose::No, Transpose::Yes, 4, 3, 2, 1.0f, a, 0, 2, b, 0, 2, 1.0f, c, 0, 3);
    shapes = recorder.shapes();
    CHECK_THROWS_AS(GemmShapeRecorder(), Error);
  }
  REQUIRE(shapes.size() == 2);
  CHECK(shapes[0] == GemmShape{4, 3, 2, false, true});
  CHECK(shapes[1] == GemmShape{3, 2, 4, true, false});
}

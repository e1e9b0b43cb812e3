// Host operands of one GEMM test case as the GEMM tests lay them out: padded leading dimensions,
// non-zero offsets, a guard region after C, C poisoned with NaN when beta = 0 (which must not read
// it). Shared by the CLBlast wrapper's tests and nerfcl's CPU kernel's.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "support/test_context.h"

namespace nerfcl::testing {

struct PaddedGemmOperands {
  std::size_t m, n, k;
  bool ta, tb;
  std::size_t lda, ldb, ldc;
  static constexpr std::size_t ao = 7, bo = 2, co = 11, guard = 33;
  std::vector<float> a, b, c0;  // c0: C before the call

  PaddedGemmOperands(bool trans_a, bool trans_b, std::size_t m_, std::size_t n_, std::size_t k_, float beta,
                     std::uint32_t seed)
      : m(m_), n(n_), k(k_), ta(trans_a), tb(trans_b) {
    // Stored shapes: A is m×k or, transposed, k×m; B is k×n or n×k.
    const std::size_t a_rows = ta ? k : m, a_cols = ta ? m : k;
    const std::size_t b_rows = tb ? n : k, b_cols = tb ? k : n;
    lda = a_cols + 3;
    ldb = b_cols + 1;
    ldc = n + 5;
    a = random_floats(ao + a_rows * lda, -1, 1, seed);
    b = random_floats(bo + b_rows * ldb, -1, 1, seed + 1);
    c0 = random_floats(co + m * ldc + guard, -1, 1, seed + 2);
    if (beta == 0.0f)
      for (float& v : c0) v = std::nanf("");
  }
  double a_at(std::size_t i, std::size_t p) const { return ta ? a[ao + p * lda + i] : a[ao + i * lda + p]; }
  double b_at(std::size_t p, std::size_t j) const { return tb ? b[bo + j * ldb + p] : b[bo + p * ldb + j]; }
  // Whether storage element e of C's buffer lies in C's m×n view (else a GEMM must leave it bit for bit).
  bool inside_c(std::size_t e) const { return e >= co && e < co + m * ldc && (e - co) % ldc < n; }
};

}  // namespace nerfcl::testing

// The one GEMM entry point: row-major single-precision C = alpha·op(A)·op(B) + beta·C on the
// context's in-order queue (the queue every nerfcl kernel uses), with shape checks, run by CLBlast
// (a reusable temporary buffer per context, status codes turned into nerfcl::Error) or by nerfcl's
// own kernel for CPU devices (cl/gemm_cpu.h), as the context's GemmRouting says.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "nerfcl/cl/context.h"

namespace nerfcl {

enum class Transpose { No, Yes };

// One GEMM as CLBlast sees it (row-major): op(A) is m×k, op(B) is k×n, C is m×n. The tuner
// (clblast::OverrideParameters, per device) tunes the shapes a network lists through these.
struct GemmShape {
  std::size_t m = 0, n = 0, k = 0;
  bool trans_a = false, trans_b = false;

  bool operator==(const GemmShape& o) const {
    return m == o.m && n == o.n && k == o.k && trans_a == o.trans_a && trans_b == o.trans_b;
  }
  bool operator!=(const GemmShape& o) const { return !(*this == o); }
  bool operator<(const GemmShape& o) const;
  double flops() const { return 2.0 * double(m) * double(n) * double(k); }
  std::string to_string() const;  // "m=.. n=.. k=.. A^T? B^T?"
};

// The two implementations behind gemm().
enum class GemmEngine { Clblast, Nerfcl };
const char* gemm_engine_name(GemmEngine engine);        // "clblast", "nerfcl"
GemmEngine parse_gemm_engine(const std::string& name);  // throws Error for another name

// Which engine runs each transpose combination on a context. CLBlast everywhere until
// apply_gemm_tuning (cl/gemm_tuning.h) sets the device's record or nerfcl's shipped choice.
struct GemmRouting {
  GemmEngine engine[2][2] = {{GemmEngine::Clblast, GemmEngine::Clblast},
                             {GemmEngine::Clblast, GemmEngine::Clblast}};  // [trans_a][trans_b]
  GemmEngine at(bool trans_a, bool trans_b) const { return engine[trans_a][trans_b]; }
  static GemmRouting all(GemmEngine e) {
    GemmRouting r;
    r.engine[0][0] = r.engine[0][1] = r.engine[1][0] = r.engine[1][1] = e;
    return r;
  }
  bool operator==(const GemmRouting& o) const {
    return engine[0][0] == o.engine[0][0] && engine[0][1] == o.engine[0][1] && engine[1][0] == o.engine[1][0] &&
           engine[1][1] == o.engine[1][1];
  }
  bool operator!=(const GemmRouting& o) const { return !(*this == o); }
  std::string to_string()
      const;  // "A B nerfcl, A B^T nerfcl, A^T B nerfcl, A^T B^T clblast", "nerfcl for every product"
};
void set_gemm_routing(const Context& ctx, const GemmRouting& routing);
GemmRouting gemm_routing(const Context& ctx);

// C[c_offset + i·ldc + j] = alpha · Σ_p op(A)[i, p] · op(B)[p, j] + beta · C[...], for i < m, j < n.
// Row-major storage: A untransposed is m×k with lda ≥ k, transposed it is stored k×m with lda ≥ m
// (likewise B: k×n with ldb ≥ n, or n×k with ldb ≥ k). Offsets, leading dimensions and sizes are in
// elements. Enqueued without host synchronisation and without an event. m = 0 or n = 0 is a no-op;
// k must be positive (CLBlast rejects k = 0). Shapes are checked against the buffer sizes first;
// CLBlast failures throw Error with the shape in the message. beta = 0 overwrites C (NaN-safe: the
// old contents of C are never read, as in BLAS).
void gemm(Context& ctx, Transpose ta, Transpose tb, std::size_t m, std::size_t n, std::size_t k, float alpha,
          const DeviceBuffer<float>& a, std::size_t a_offset, std::size_t lda, const DeviceBuffer<float>& b,
          std::size_t b_offset, std::size_t ldb, float beta, DeviceBuffer<float>& c, std::size_t c_offset,
          std::size_t ldc);

// Bytes of CLBlast temporary storage currently held for ctx (grown on demand, never shrunk).
std::size_t gemm_workspace_bytes(const Context& ctx);
// Frees the temporary storage held for ctx, CLBlast's and nerfcl's kernel's (call before destroying a
// context you will not reuse, otherwise it stays allocated until the process exits).
void gemm_release_workspace(const Context& ctx);
// What a context's destructor calls: its workspace, its routing and CLBlast's caches of compiled programs (CLBlast
// keeps one cache for all contexts; another context rebuilds its entries on its next GEMM). Never throws.
void gemm_release_context(const Context& ctx) noexcept;

// While a GemmShapeRecorder is alive, every gemm() call appends its shape (first occurrence only, in
// call order). One recorder at a time per process; for tests and the tuner.
class GemmShapeRecorder {
 public:
  GemmShapeRecorder();
  ~GemmShapeRecorder();
  GemmShapeRecorder(const GemmShapeRecorder&) = delete;
  GemmShapeRecorder& operator=(const GemmShapeRecorder&) = delete;
  std::vector<GemmShape> shapes() const;
};

}  // namespace nerfcl

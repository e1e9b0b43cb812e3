// Host routine of kernels/nn/encode_sh.cl: checks the output window and launches.
#include "nerfcl/nn/encode_sh.h"

#include <limits>
#include <string>

namespace nerfcl {

void encode_sh(Context& ctx, int degree, const DeviceBuffer<float>& dirs, std::size_t n, DeviceBuffer<float>& out,
               std::size_t ld, std::size_t col) {
  const std::string routine = "encode_sh";
  require(degree >= 1 && degree <= kMaxShDegree, routine + ": degree must lie in [1, " + std::to_string(kMaxShDegree) +
                                                     "] (got " + std::to_string(degree) + ")");
  const std::size_t width = sh_output_dim(degree);
  require(col + width <= ld, routine + ": columns [" + std::to_string(col) + ", " + std::to_string(col + width) +
                                 ") exceed the leading dimension " + std::to_string(ld));
  require(dirs.size() >= n * 3, routine + ": buffer '" + dirs.name() + "' has " + std::to_string(dirs.size()) +
                                    " elements, needs " + std::to_string(n * 3));
  const std::size_t needed = n == 0 ? 0 : (n - 1) * ld + col + width;
  require(out.size() >= needed, routine + ": buffer '" + out.name() + "' has " + std::to_string(out.size()) +
                                    " elements, needs " + std::to_string(needed));
  require(needed <= std::numeric_limits<cl_uint>::max(), routine + ": output exceeds 32-bit indexing");
  if (n == 0) return;
  ctx.run(ctx.kernel("nn/encode_sh.cl", "encode_sh"), {n, ctx.default_local_size()}, dirs, static_cast<cl_uint>(n),
          static_cast<cl_uint>(degree), out, static_cast<cl_uint>(ld), static_cast<cl_uint>(col));
}

}  // namespace nerfcl

// Host routine of kernels/nn/encode_frequency.cl: checks the output window and launches.
#include "nerfcl/nn/encode_frequency.h"

#include <cstdint>
#include <string>

namespace nerfcl {

void encode_frequency(Context& context, const FrequencyEncoding& encoding, const DeviceBuffer<float>& input,
                      std::size_t n, DeviceBuffer<float>& out, std::size_t out_ld, std::size_t out_col,
                      std::size_t input_dim) {
  const std::string routine = "encode_frequency";
  require(encoding.levels >= 0 && encoding.levels <= 24,
          routine + ": levels must lie in [0, 24] (got " + std::to_string(encoding.levels) + ")");
  require(input_dim >= 1 && input_dim <= 64, routine + ": input_dim must lie in [1, 64]");
  const std::size_t out_dim = static_cast<std::size_t>(encoding.output_dim(static_cast<int>(input_dim)));
  require(out_col + out_dim <= out_ld, routine + ": columns [" + std::to_string(out_col) + ", " +
                                           std::to_string(out_col + out_dim) + ") exceed the leading dimension " +
                                           std::to_string(out_ld));
  require(n * out_dim <= UINT32_MAX && out_ld <= UINT32_MAX, routine + ": n * output_dim exceeds 32-bit indexing");
  require(input.size() >= n * input_dim, routine + ": buffer '" + input.name() + "' has " +
                                             std::to_string(input.size()) + " elements, needs " +
                                             std::to_string(n * input_dim));
  // The last row needs only out_col + out_dim elements of its ld.
  const std::size_t needed = n == 0 ? 0 : (n - 1) * out_ld + out_col + out_dim;
  require(out.size() >= needed, routine + ": buffer '" + out.name() + "' has " + std::to_string(out.size()) +
                                    " elements, needs " + std::to_string(needed));
  // One work-item per copied input value and per (level, coordinate) sin/cos pair.
  const std::size_t items = n * ((encoding.include_input ? input_dim : 0) + encoding.levels * input_dim);
  context.run(context.kernel("nn/encode_frequency.cl", "encode_frequency"), {items, context.default_local_size()},
              input, static_cast<cl_uint>(n), static_cast<cl_uint>(input_dim), static_cast<cl_uint>(encoding.levels),
              cl_int(encoding.include_input ? 1 : 0), cl_int(encoding.multiply_pi ? 1 : 0), out,
              static_cast<cl_uint>(out_ld), static_cast<cl_uint>(out_col));
}

}  // namespace nerfcl

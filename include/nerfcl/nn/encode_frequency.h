// NeRF's frequency (positional) encoding gamma(p), written straight into a wider MLP input matrix.
#pragma once

#include <cstddef>

#include "nerfcl/cl/context.h"

namespace nerfcl {

// Row layout of the seed's embedder: [p (if include_input)] then for k = 0..levels-1:
// [sin(2^k p_0) .. sin(2^k p_{D-1}), cos(2^k p_0) .. cos(2^k p_{D-1})] (times pi inside when multiply_pi).
struct FrequencyEncoding {
  int levels = 10;            // L: frequencies 2^0 .. 2^(L-1) (10 for positions, 4 for view directions)
  bool include_input = true;  // prepend the raw input (the seed does: 63 = 3 + 60 values for L = 10)
  bool multiply_pi = false;   // sin(2^k pi p) instead of sin(2^k p) (the seed omits pi)
  int output_dim(int input_dim = 3) const { return (include_input ? input_dim : 0) + 2 * levels * input_dim; }
};

// out[i*out_ld + out_col + c] = gamma(input[i*input_dim ..])[c] for i < n, c < output_dim(input_dim);
// other columns of out are untouched. Requires out_ld >= out_col + output_dim and 0 <= levels <= 24.
void encode_frequency(Context& context, const FrequencyEncoding& encoding, const DeviceBuffer<float>& input,
                      std::size_t n, DeviceBuffer<float>& out, std::size_t out_ld, std::size_t out_col,
                      std::size_t input_dim = 3);

}  // namespace nerfcl

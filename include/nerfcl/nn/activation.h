// Element-wise activations (identity, ReLU, sigmoid, softplus) with their derivatives, and the fused
// kernels a linear layer uses: bias + activation forward, and activation derivative + bias-gradient
// column sums backward (a deterministic two-pass reduction, no atomics).
#pragma once

#include <cstddef>
#include <string>

#include "nerfcl/cl/context.h"
#include "nerfcl/nn/matrix.h"

namespace nerfcl {

// Values are the codes kernels/nn/activation.cl switches on (NN_ACT_*): keep them equal.
enum class Activation : int {
  None = 0,      // y = z
  ReLU = 1,      // y = max(z, 0); NaN propagates
  Sigmoid = 2,   // y = 1 / (1 + e^-z)
  Softplus = 3,  // y = log(1 + e^z), evaluated as max(z, 0) + log1p(e^-|z|)
};

std::string activation_name(Activation activation);    // "none", "relu", "sigmoid", "softplus"
Activation parse_activation(const std::string& name);  // inverse of activation_name; throws Error

// Every derivative is written as a function of the output y (so layers can activate in place and
// keep only y): ReLU' = [y > 0], sigmoid' = y(1 - y), softplus' = sigmoid(z) = 1 - e^-y.

// y[i] = act(x[i]) for i < count (x and y may be the same buffer).
void activation_forward(Context& ctx, Activation activation, const DeviceBuffer<float>& x, DeviceBuffer<float>& y,
                        std::size_t count);
// dx[i] = dy[i] · act'(y[i]) for i < count, from the forward output y (dx may alias dy).
void activation_backward(Context& ctx, Activation activation, const DeviceBuffer<float>& y,
                         const DeviceBuffer<float>& dy, DeviceBuffer<float>& dx, std::size_t count);

// In place on a [rows, cols] view: y = act(y + bias[bias_offset + c]) (bias may be null: no bias).
void bias_activation_forward(Context& ctx, Activation activation, MutableMatrixRef y, std::size_t rows,
                             const DeviceBuffer<float>* bias, std::size_t bias_offset);

// Rows each work-item of the bias reduction sums (first pass); the partial buffer holds
// ceil(rows / kBiasRowsPerBlock) · cols values.
constexpr std::size_t kBiasRowsPerBlock = 256;
inline std::size_t bias_partial_size(std::size_t rows, std::size_t cols) {
  return (rows + kBiasRowsPerBlock - 1) / kBiasRowsPerBlock * cols;
}

// dz = dy ⊙ act'(y) over a [rows, cols] block (written into dz, which may alias dy; skipped for
// Activation::None, where dz is dy and dz may be null), and, when bias_grad is given,
//   bias_grad[bias_offset + c] (+)= Σ_r dz[r, c]
// summed in a fixed order (blocks of kBiasRowsPerBlock rows, then the blocks), so results are
// bit-reproducible for a given row count. partial: scratch of at least bias_partial_size(rows, cols).
void activation_backward_bias(Context& ctx, Activation activation, MatrixRef y, MatrixRef dy,
                              const MutableMatrixRef* dz, std::size_t rows, DeviceBuffer<float>* bias_grad,
                              std::size_t bias_offset, bool accumulate, DeviceBuffer<float>& partial);

}  // namespace nerfcl

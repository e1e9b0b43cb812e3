// A fully connected layer over a concatenated input, Y = act([X_0 | X_1 | ...] · W^T + b), as GEMMs
// on column blocks of W (no concatenation copy) plus one fused bias+activation kernel. Parameters
// live in a flat arena owned by the network; the layer only holds their offsets.
#pragma once

#include <cstddef>
#include <vector>

#include "nerfcl/cl/gemm.h"
#include "nerfcl/nn/activation.h"
#include "nerfcl/nn/matrix.h"

namespace nerfcl {

// Where dL/dX_j of one input block goes: target == nullptr skips that block's GEMM; accumulate adds
// to the target (beta = 1) instead of overwriting it (beta = 0), for inputs read by several layers.
struct InputGradient {
  MutableMatrixRef target;
  bool accumulate = false;
  bool wanted() const { return target.buffer != nullptr; }
};

class Linear {
 public:
  // What backward needs from forward (tiny-cuda-nn style): the input views and the output view
  // (post-activation; derivatives are functions of it). The buffers behind them must stay unchanged
  // until backward.
  struct ForwardContext {
    std::vector<MatrixRef> inputs;
    MatrixRef output;
    std::size_t rows = 0;
  };

  Linear() = default;
  // input_widths: widths of the concatenated input blocks (W's columns, in order); parameters W
  // [output_width, Σ input_widths] row-major (PyTorch's nn.Linear layout) then b [output_width], at
  // parameter_offset in the arena.
  Linear(std::vector<std::size_t> input_widths, std::size_t output_width, Activation activation,
         std::size_t parameter_offset);

  std::size_t input_width() const { return input_width_; }  // Σ input_widths
  const std::vector<std::size_t>& input_widths() const { return input_widths_; }
  std::size_t output_width() const { return output_width_; }
  Activation activation() const { return activation_; }
  std::size_t parameter_offset() const { return offset_; }
  std::size_t weight_offset() const { return offset_; }
  std::size_t bias_offset() const { return offset_ + output_width_ * input_width_; }
  std::size_t parameter_count() const { return output_width_ * (input_width_ + 1); }
  // First column of W that multiplies input block j.
  std::size_t column_offset(std::size_t j) const { return column_offsets_.at(j); }

  // output[rows, out] = act(Σ_j X_j · W_j^T + b): the first GEMM overwrites (beta 0), the others add.
  ForwardContext forward(Context& ctx, const DeviceBuffer<float>& params, const std::vector<MatrixRef>& inputs,
                         MutableMatrixRef output, std::size_t rows) const;

  // From dL/dY (grad_output, [rows, out]):
  //   dZ = dY ⊙ act'(Y)  into grad_pre_activation (may alias grad_output; ignored for None, dZ = dY)
  //   db = Σ_r dZ[r, :]   (deterministic reduction; partial: scratch of bias_partial_size(rows, out))
  //   dW_j = dZ^T · X_j   into grads at W's column block j (beta 0, or 1 when accumulate_parameters)
  //   dX_j = dZ · W_j     into grad_inputs[j] where wanted
  // With rows = 0 the parameter gradients become 0 (or stay, when accumulating).
  void backward(Context& ctx, const DeviceBuffer<float>& params, DeviceBuffer<float>& grads,
                const ForwardContext& saved, MatrixRef grad_output, MutableMatrixRef grad_pre_activation,
                const std::vector<InputGradient>& grad_inputs, DeviceBuffer<float>& partial,
                bool accumulate_parameters = false) const;

  // GEMMs of one forward (and, with backward, of one backward; input_grads[j] says whether dX_j is
  // computed), in call order.
  std::vector<GemmShape> forward_gemm_shapes(std::size_t rows) const;
  std::vector<GemmShape> backward_gemm_shapes(std::size_t rows, const std::vector<bool>& input_grads) const;
  double forward_flops_per_row() const { return 2.0 * double(output_width_) * double(input_width_); }
  // Device bytes per row of forward(): the GEMM reads X and writes Z once, the fused bias + activation
  // pass reads and writes Z once (weights are read once per call, negligible per row at training sizes).
  double forward_bytes_per_row() const { return 4.0 * (double(input_width_) + 3.0 * double(output_width_)); }
  // Device bytes per row of backward() with dX of dx_width input columns: the activation/bias pass reads
  // Z and dY and writes dZ, dW = dZᵀX reads dZ and X, dX = dZ·W reads dZ and writes dX.
  double backward_bytes_per_row(std::size_t dx_width) const {
    return 4.0 * (3.0 * double(output_width_) + double(output_width_) + double(input_width_) +
                  (dx_width > 0 ? double(output_width_) + double(dx_width) : 0.0));
  }

  // PyTorch nn.Linear default initialisation: W and b ~ U[-1/sqrt(fan_in), 1/sqrt(fan_in)) with
  // fan_in = input_width, from Philox (seed, NERFCL_STREAM_INIT; counter (layer, i, 0, 0)) where i
  // indexes the layer's parameter block [W row-major, b]. Writes host[parameter_offset ...].
  void initialize(std::vector<float>& host, cl_uint seed, cl_uint layer) const;

 private:
  std::vector<std::size_t> input_widths_;
  std::vector<std::size_t> column_offsets_;
  std::size_t input_width_ = 0;
  std::size_t output_width_ = 0;
  Activation activation_ = Activation::None;
  std::size_t offset_ = 0;
};

}  // namespace nerfcl

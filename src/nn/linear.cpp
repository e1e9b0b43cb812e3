// Linear layer: column-block GEMMs through the CLBlast wrapper plus the fused activation kernels.
#include "nerfcl/nn/linear.h"

#include <cmath>

#include "nerfcl/shared/philox.h"

namespace nerfcl {

Linear::Linear(std::vector<std::size_t> input_widths, std::size_t output_width, Activation activation,
               std::size_t parameter_offset)
    : input_widths_(std::move(input_widths)),
      output_width_(output_width),
      activation_(activation),
      offset_(parameter_offset) {
  require(!input_widths_.empty(), "Linear: at least one input block is needed");
  require(output_width_ > 0, "Linear: output width must be positive");
  for (std::size_t w : input_widths_) {
    require(w > 0, "Linear: input block widths must be positive");
    column_offsets_.push_back(input_width_);
    input_width_ += w;
  }
}

Linear::ForwardContext Linear::forward(Context& ctx, const DeviceBuffer<float>& params,
                                       const std::vector<MatrixRef>& inputs, MutableMatrixRef output,
                                       std::size_t rows) const {
  require(inputs.size() == input_widths_.size(), "Linear::forward: " + std::to_string(inputs.size()) +
                                                     " inputs given, " + std::to_string(input_widths_.size()) +
                                                     " expected");
  require(output.cols == output_width_, "Linear::forward: output view has " + std::to_string(output.cols) +
                                            " columns, layer has " + std::to_string(output_width_));
  require(params.size() >= offset_ + parameter_count(),
          "Linear::forward: parameter buffer '" + params.name() + "' too small");
  for (std::size_t j = 0; j < inputs.size(); ++j)
    require(
        inputs[j].buffer != nullptr && inputs[j].cols == input_widths_[j],
        "Linear::forward: input " + std::to_string(j) + " must have " + std::to_string(input_widths_[j]) + " columns");
  ForwardContext saved{inputs, output, rows};
  if (rows == 0) return saved;
  for (std::size_t j = 0; j < inputs.size(); ++j) {
    // Z += X_j · W_j^T: W_j is W's column block j, read through ldb = input_width (row stride of W).
    gemm(ctx, Transpose::No, Transpose::Yes, rows, output_width_, input_widths_[j], 1.0f, *inputs[j].buffer,
         inputs[j].offset, inputs[j].ld, params, weight_offset() + column_offsets_[j], input_width_,
         j == 0 ? 0.0f : 1.0f, *output.buffer, output.offset, output.ld);
  }
  bias_activation_forward(ctx, activation_, output, rows, &params, bias_offset());
  return saved;
}

void Linear::backward(Context& ctx, const DeviceBuffer<float>& params, DeviceBuffer<float>& grads,
                      const ForwardContext& saved, MatrixRef grad_output, MutableMatrixRef grad_pre_activation,
                      const std::vector<InputGradient>& grad_inputs, DeviceBuffer<float>& partial,
                      bool accumulate_parameters) const {
  const std::size_t rows = saved.rows;
  require(saved.inputs.size() == input_widths_.size(), "Linear::backward: context does not belong to this layer");
  require(grad_inputs.size() == input_widths_.size(), "Linear::backward: one InputGradient per input block needed");
  require(grad_output.cols == output_width_, "Linear::backward: gradient view has " + std::to_string(grad_output.cols) +
                                                 " columns, layer has " + std::to_string(output_width_));
  require(grads.size() >= offset_ + parameter_count(),
          "Linear::backward: gradient buffer '" + grads.name() + "' too small");
  if (rows == 0) {
    if (!accumulate_parameters) grads.fill(0.0f, offset_, parameter_count());
    return;
  }
  // dZ and db in one pass; for the identity dZ is dY itself.
  const bool has_derivative = activation_ != Activation::None;
  if (has_derivative)
    require(grad_pre_activation.cols == output_width_, "Linear::backward: dZ view has the wrong width");
  activation_backward_bias(ctx, activation_, saved.output, grad_output, has_derivative ? &grad_pre_activation : nullptr,
                           rows, &grads, bias_offset(), accumulate_parameters, partial);
  const MatrixRef dz = has_derivative ? MatrixRef(grad_pre_activation) : grad_output;
  const float beta_params = accumulate_parameters ? 1.0f : 0.0f;
  for (std::size_t j = 0; j < input_widths_.size(); ++j) {
    const MatrixRef& x = saved.inputs[j];
    // dW_j [out, in_j] = dZ^T [out, rows] · X_j [rows, in_j], written into W's column block j.
    gemm(ctx, Transpose::Yes, Transpose::No, output_width_, input_widths_[j], rows, 1.0f, *dz.buffer, dz.offset, dz.ld,
         *x.buffer, x.offset, x.ld, beta_params, grads, weight_offset() + column_offsets_[j], input_width_);
  }
  for (std::size_t j = 0; j < input_widths_.size(); ++j) {
    const InputGradient& g = grad_inputs[j];
    if (!g.wanted()) continue;
    require(g.target.cols == input_widths_[j], "Linear::backward: input gradient " + std::to_string(j) + " must have " +
                                                   std::to_string(input_widths_[j]) + " columns");
    // dX_j [rows, in_j] = dZ [rows, out] · W_j [out, in_j].
    gemm(ctx, Transpose::No, Transpose::No, rows, input_widths_[j], output_width_, 1.0f, *dz.buffer, dz.offset, dz.ld,
         params, weight_offset() + column_offsets_[j], input_width_, g.accumulate ? 1.0f : 0.0f, *g.target.buffer,
         g.target.offset, g.target.ld);
  }
}

std::vector<GemmShape> Linear::forward_gemm_shapes(std::size_t rows) const {
  std::vector<GemmShape> shapes;
  for (std::size_t w : input_widths_) shapes.push_back(GemmShape{rows, output_width_, w, false, true});
  return shapes;
}

std::vector<GemmShape> Linear::backward_gemm_shapes(std::size_t rows, const std::vector<bool>& input_grads) const {
  std::vector<GemmShape> shapes;
  for (std::size_t w : input_widths_) shapes.push_back(GemmShape{output_width_, w, rows, true, false});
  for (std::size_t j = 0; j < input_widths_.size(); ++j)
    if (j < input_grads.size() && input_grads[j])
      shapes.push_back(GemmShape{rows, input_widths_[j], output_width_, false, false});
  return shapes;
}

void Linear::initialize(std::vector<float>& host, cl_uint seed, cl_uint layer) const {
  require(host.size() >= offset_ + parameter_count(), "Linear::initialize: host parameter vector too small");
  const double bound = 1.0 / std::sqrt(static_cast<double>(input_width_));
  const std::size_t count = parameter_count();
  for (std::size_t i = 0; i < count; ++i) {
    const nerfcl_u32x4 r = nerfcl_random4(seed, NERFCL_STREAM_INIT, layer, static_cast<nerfcl_uint>(i), 0u, 0u);
    const double u = nerfcl_uniform01(r.x);  // [0, 1)
    host[offset_ + i] = static_cast<float>((2.0 * u - 1.0) * bound);
  }
}

}  // namespace nerfcl

// Host routines of the activation kernels: argument checks, then one launch each.
#include "nerfcl/nn/activation.h"

#include <limits>

namespace nerfcl {

namespace {
constexpr const char* kFile = "nn/activation.cl";

// Kernels index with 32-bit unsigned integers.
cl_uint to_uint(std::size_t value, const std::string& what) {
  require(value <= std::numeric_limits<cl_uint>::max(), what + " (" + std::to_string(value) + ") exceeds 2^32 - 1");
  return static_cast<cl_uint>(value);
}

void check_view(const MatrixRef& view, std::size_t rows, const std::string& what) {
  require(view.buffer != nullptr, what + ": no buffer");
  require(view.ld >= view.cols, what + " ('" + view.buffer->name() + "'): leading dimension " +
                                    std::to_string(view.ld) + " < " + std::to_string(view.cols) + " columns");
  require(view.end(rows) <= view.buffer->size(),
          what + " ('" + view.buffer->name() + "'): " + std::to_string(rows) + "x" + std::to_string(view.cols) +
              " view at offset " + std::to_string(view.offset) + " with ld " + std::to_string(view.ld) +
              " exceeds its " + std::to_string(view.buffer->size()) + " elements");
  to_uint(view.end(rows), what + " extent");
}
}  // namespace

std::string activation_name(Activation activation) {
  switch (activation) {
    case Activation::None:
      return "none";
    case Activation::ReLU:
      return "relu";
    case Activation::Sigmoid:
      return "sigmoid";
    case Activation::Softplus:
      return "softplus";
  }
  return "unknown";
}

Activation parse_activation(const std::string& name) {
  for (Activation a : {Activation::None, Activation::ReLU, Activation::Sigmoid, Activation::Softplus})
    if (activation_name(a) == name) return a;
  throw Error("unknown activation '" + name + "' (expected none, relu, sigmoid or softplus)");
}

void activation_forward(Context& ctx, Activation activation, const DeviceBuffer<float>& x, DeviceBuffer<float>& y,
                        std::size_t count) {
  require(count <= x.size() && count <= y.size(),
          "activation_forward: " + std::to_string(count) + " elements exceed '" + x.name() + "' or '" + y.name() + "'");
  if (count == 0) return;
  ctx.run(ctx.kernel(kFile, "nn_activation_forward"), {count, ctx.default_local_size()}, x, y,
          to_uint(count, "activation_forward count"), static_cast<cl_int>(activation));
}

void activation_backward(Context& ctx, Activation activation, const DeviceBuffer<float>& y,
                         const DeviceBuffer<float>& dy, DeviceBuffer<float>& dx, std::size_t count) {
  require(count <= y.size() && count <= dy.size() && count <= dx.size(),
          "activation_backward: " + std::to_string(count) + " elements exceed '" + y.name() + "', '" + dy.name() +
              "' or '" + dx.name() + "'");
  if (count == 0) return;
  ctx.run(ctx.kernel(kFile, "nn_activation_backward"), {count, ctx.default_local_size()}, y, dy, dx,
          to_uint(count, "activation_backward count"), static_cast<cl_int>(activation));
}

void bias_activation_forward(Context& ctx, Activation activation, MutableMatrixRef y, std::size_t rows,
                             const DeviceBuffer<float>* bias, std::size_t bias_offset) {
  check_view(y, rows, "bias_activation_forward output");
  if (bias)
    require(bias_offset + y.cols <= bias->size(), "bias_activation_forward: bias '" + bias->name() +
                                                      "' too small for " + std::to_string(y.cols) +
                                                      " columns at offset " + std::to_string(bias_offset));
  const std::size_t count = rows * y.cols;
  if (count == 0) return;
  if (!bias && activation == Activation::None) return;                // identity without bias: nothing to do
  const DeviceBuffer<float>& bias_buffer = bias ? *bias : *y.buffer;  // unused when use_bias = 0
  ctx.run(ctx.kernel(kFile, "nn_bias_activation_forward"), {count, ctx.default_local_size()}, *y.buffer,
          to_uint(y.offset, "offset"), to_uint(y.ld, "ld"), to_uint(rows, "rows"), to_uint(y.cols, "cols"), bias_buffer,
          to_uint(bias_offset, "bias offset"), static_cast<cl_int>(bias != nullptr), static_cast<cl_int>(activation));
}

void activation_backward_bias(Context& ctx, Activation activation, MatrixRef y, MatrixRef dy,
                              const MutableMatrixRef* dz, std::size_t rows, DeviceBuffer<float>* bias_grad,
                              std::size_t bias_offset, bool accumulate, DeviceBuffer<float>& partial) {
  const std::size_t cols = dy.cols;
  check_view(dy, rows, "activation_backward_bias dy");
  const bool write_dz = activation != Activation::None;
  if (write_dz) {
    check_view(y, rows, "activation_backward_bias y");
    require(dz != nullptr, "activation_backward_bias: " + activation_name(activation) + " needs a dz output");
    check_view(*dz, rows, "activation_backward_bias dz");
    require(y.cols == cols && dz->cols == cols, "activation_backward_bias: y, dy and dz widths differ");
  }
  if (bias_grad) {
    require(bias_offset + cols <= bias_grad->size(), "activation_backward_bias: bias gradient '" + bias_grad->name() +
                                                         "' too small at offset " + std::to_string(bias_offset));
    require(partial.size() >= bias_partial_size(rows, cols),
            "activation_backward_bias: partial-sum scratch '" + partial.name() + "' holds " +
                std::to_string(partial.size()) + " < " + std::to_string(bias_partial_size(rows, cols)));
  }
  if (rows == 0 || cols == 0) {
    // No rows: Σ over an empty set is 0 (overwrite) or leaves the gradient as is (accumulate).
    if (bias_grad && !accumulate && cols > 0) bias_grad->fill(0.0f, bias_offset, cols);
    return;
  }
  if (!write_dz && !bias_grad) return;
  const std::size_t blocks = (rows + kBiasRowsPerBlock - 1) / kBiasRowsPerBlock;
  const MatrixRef y_view = write_dz ? y : dy;  // y is not read for Activation::None
  const MutableMatrixRef dz_view = write_dz ? *dz : MutableMatrixRef{&partial, 0, cols, cols};
  ctx.run(ctx.kernel(kFile, "nn_activation_backward_partial"), {blocks * cols, ctx.default_local_size()},
          *y_view.buffer, to_uint(y_view.offset, "y offset"), to_uint(y_view.ld, "y ld"), *dy.buffer,
          to_uint(dy.offset, "dy offset"), to_uint(dy.ld, "dy ld"), *dz_view.buffer,
          to_uint(dz_view.offset, "dz offset"), to_uint(dz_view.ld, "dz ld"), to_uint(rows, "rows"),
          to_uint(cols, "cols"), static_cast<cl_int>(activation), static_cast<cl_int>(write_dz), partial,
          static_cast<cl_uint>(kBiasRowsPerBlock), static_cast<cl_int>(bias_grad != nullptr));
  if (!bias_grad) return;
  ctx.run(ctx.kernel(kFile, "nn_column_sum_finish"), {cols, ctx.default_local_size()}, partial,
          to_uint(blocks, "blocks"), to_uint(cols, "cols"), *bias_grad, to_uint(bias_offset, "bias offset"),
          static_cast<cl_int>(accumulate));
}

}  // namespace nerfcl

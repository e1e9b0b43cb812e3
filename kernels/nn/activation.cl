// Element-wise activations and the fused bias/activation kernels of linear layers.
// Matrices are row-major views: element (r, c) at buf[offset + r * ld + c]. All values are floats
// without units (network activations and their gradients).

// Activation codes: must equal nerfcl::Activation (include/nerfcl/nn/activation.h).
#define NN_ACT_NONE 0
#define NN_ACT_RELU 1
#define NN_ACT_SIGMOID 2
#define NN_ACT_SOFTPLUS 3

// y = act(z). ReLU keeps NaN (z < 0 is false for NaN); softplus = max(z, 0) + log1p(e^-|z|) never
// overflows.
static inline float nn_activate(const int act, const float z) {
  switch (act) {
    case NN_ACT_RELU: return z < 0.0f ? 0.0f : z;
    case NN_ACT_SIGMOID: return 1.0f / (1.0f + exp(-z));
    case NN_ACT_SOFTPLUS: return fmax(z, 0.0f) + log1p(exp(-fabs(z)));
    default: return z;
  }
}

// dy/dz written with the output y: ReLU' = [y > 0] (0 at the kink, like PyTorch), sigmoid' = y(1-y),
// softplus' = sigmoid(z) = 1 - e^-y = -expm1(-y) (accurate for tiny y).
static inline float nn_activation_derivative(const int act, const float y) {
  switch (act) {
    case NN_ACT_RELU: return y > 0.0f ? 1.0f : 0.0f;
    case NN_ACT_SIGMOID: return y * (1.0f - y);
    case NN_ACT_SOFTPLUS: return -expm1(-y);
    default: return 1.0f;
  }
}

// nn_activation_forward: y[i] = act(x[i]), i < count. Shapes: x, y float[count] (may alias).
__kernel void nn_activation_forward(__global const float* x, __global float* y, const uint count, const int act) {
  const uint i = get_global_id(0);
  if (i >= count) return;
  y[i] = nn_activate(act, x[i]);
}

// nn_activation_backward: dx[i] = dy[i] * act'(y[i]), i < count. Shapes: y, dy, dx float[count]; dx
// may alias dy.
__kernel void nn_activation_backward(__global const float* y, __global const float* dy, __global float* dx,
                                     const uint count, const int act) {
  const uint i = get_global_id(0);
  if (i >= count) return;
  dx[i] = dy[i] * nn_activation_derivative(act, y[i]);
}

// nn_bias_activation_forward: in place on the [rows, cols] view of y,
//   y[r, c] = act(y[r, c] + (use_bias ? bias[bias_offset + c] : 0)).
// One work-item per element, i = r * cols + c.
__kernel void nn_bias_activation_forward(__global float* y, const uint y_offset, const uint y_ld, const uint rows,
                                         const uint cols, __global const float* bias, const uint bias_offset,
                                         const int use_bias, const int act) {
  const uint i = get_global_id(0);
  if (i >= rows * cols) return;
  const uint r = i / cols, c = i - r * cols;
  const uint p = y_offset + r * y_ld + c;
  const float z = y[p] + (use_bias ? bias[bias_offset + c] : 0.0f);
  y[p] = nn_activate(act, z);
}

// nn_activation_backward_partial: first pass of the bias gradient, fused with the activation
// derivative. Work-item (b, c), i = b * cols + c, walks rows r in [b * rows_per_block, ...):
//   dz[r, c] = dy[r, c] * act'(y[r, c])        (stored when write_dz; dz may alias dy)
//   partial[b * cols + c] = Σ_r dz[r, c]       (stored when write_partial; fixed summation order)
// Shapes: views of [rows, cols]; partial float[ceil(rows / rows_per_block) * cols].
__kernel void nn_activation_backward_partial(__global const float* y, const uint y_offset, const uint y_ld,
                                             __global const float* dy, const uint dy_offset, const uint dy_ld,
                                             __global float* dz, const uint dz_offset, const uint dz_ld,
                                             const uint rows, const uint cols, const int act, const int write_dz,
                                             __global float* partial, const uint rows_per_block,
                                             const int write_partial) {
  const uint i = get_global_id(0);
  const uint blocks = (rows + rows_per_block - 1) / rows_per_block;
  if (i >= blocks * cols) return;
  const uint b = i / cols, c = i - b * cols;
  const uint r_end = min(rows, (b + 1) * rows_per_block);
  float sum = 0.0f;
  for (uint r = b * rows_per_block; r < r_end; ++r) {
    float g = dy[dy_offset + r * dy_ld + c];
    if (act != NN_ACT_NONE) g *= nn_activation_derivative(act, y[y_offset + r * y_ld + c]);
    if (write_dz) dz[dz_offset + r * dz_ld + c] = g;
    sum += g;
  }
  if (write_partial) partial[i] = sum;
}

// nn_column_sum_finish: second pass, out[out_offset + c] = (accumulate ? out[...] : 0) +
// Σ_{b < blocks} partial[b * cols + c], summed in b order. Shapes: partial float[blocks * cols].
__kernel void nn_column_sum_finish(__global const float* partial, const uint blocks, const uint cols,
                                   __global float* out, const uint out_offset, const int accumulate) {
  const uint c = get_global_id(0);
  if (c >= cols) return;
  float sum = 0.0f;
  for (uint b = 0; b < blocks; ++b) sum += partial[b * cols + c];
  out[out_offset + c] = accumulate ? out[out_offset + c] + sum : sum;
}

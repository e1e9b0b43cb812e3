// Frequency (positional) encoding of NeRF: gamma(p) = (p, sin(2^k p), cos(2^k p))_k, written into
// columns [col0, col0 + out_dim) of a row-major matrix with leading dimension ld.
//
// Row i, D = input_dim, I = D if include_input else 0, out_dim = I + 2 L D (the seed's embedder order):
//   column c < I:            p_c
//   column I + 2kD + j:      sin(2^k p_j)        (j < D)
//   column I + 2kD + D + j:  cos(2^k p_j)
// (the argument times pi when multiply_pi, via sinpi/cospi so that pi is not rounded into it).
// 2^k p is exact in fp32 (a power-of-two scaling), and sincos/sinpi/cospi of OpenCL C do full range
// reduction (never native_sin): accurate for large 2^k p. One work-item per (row, item), item q < I a copy,
// else a (k, j) pair computing sin and cos together (sincos: 2x faster than separate sin and cos on PoCL,
// measured with bench_kernels). Shapes: input [n*D], out [n*ld].

__kernel void encode_frequency(__global const float* input, const uint n, const uint input_dim, const uint levels,
                               const int include_input, const int multiply_pi, __global float* out, const uint ld,
                               const uint col0) {
  const uint lead = include_input ? input_dim : 0u;
  const uint per_row = lead + levels * input_dim;  // work-items per row
  const size_t e = get_global_id(0);
  if (e >= (size_t)n * per_row) return;
  const uint i = (uint)(e / per_row), q = (uint)(e % per_row);
  __global const float* p = input + (size_t)i * input_dim;
  __global float* row = out + (size_t)i * ld + col0;
  if (q < lead) {
    row[q] = p[q];
    return;
  }
  const uint k = (q - lead) / input_dim, j = (q - lead) % input_dim;
  const float arg = p[j] * (float)(1u << k);
  float s, c;
  if (multiply_pi) {
    s = sinpi(arg);
    c = cospi(arg);
  } else {
    s = sincos(arg, &c);
  }
  row[lead + 2u * k * input_dim + j] = s;
  row[lead + 2u * k * input_dim + input_dim + j] = c;
}

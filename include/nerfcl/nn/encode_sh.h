// Real spherical harmonics of view directions (the direction encoding of Instant-NGP / tiny-cuda-nn),
// written straight into a wider network-input matrix. Not differentiated: directions are not learned.
#pragma once

#include <cstddef>

#include "nerfcl/cl/context.h"

namespace nerfcl {

// Highest supported degree (tiny-cuda-nn's "degree" = number of bands l = 0 .. degree - 1).
constexpr int kMaxShDegree = 4;

// Values per direction: degree² (16 for degree 4).
constexpr std::size_t sh_output_dim(int degree) {
  return static_cast<std::size_t>(degree) * static_cast<std::size_t>(degree);
}

// out[i·ld + col + l² + l + m] = Y_l^m(d_i) for i < n, 0 <= l < degree, -l <= m <= l: orthonormal real
// spherical harmonics on the unit sphere (∫ Y Y' dΩ = δ), with the Condon-Shortley phase, i.e.
// Y_l^m = √2 K_l^m P_l^|m|(z) · (cos mφ for m > 0, sin |m|φ for m < 0), Y_l^0 = K_l^0 P_l(z), written
// as polynomials in (x, y, z) with tiny-cuda-nn's constants (Y_1 = (-0.4886 y, 0.4886 z, -0.4886 x)).
// dirs [n*3] must be unit vectors (they are not normalised here). Other columns are untouched.
// 1 <= degree <= kMaxShDegree.
void encode_sh(Context& ctx, int degree, const DeviceBuffer<float>& dirs, std::size_t n, DeviceBuffer<float>& out,
               std::size_t ld, std::size_t col);

}  // namespace nerfcl

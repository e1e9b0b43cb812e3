// Differentiable volume rendering over packed samples: per-ray colour, depth and opacity from
// per-sample density and colour (forward), and their gradients (backward).
#pragma once

#include <array>
#include <cstddef>
#include <string>

#include "nerfcl/render/samplers.h"

namespace nerfcl {

// sigma = activation(raw + noise): relu, softplus or exp(min(x, 15)), a truncated exp after Instant-NGP's
// (kernels/common/density.cl states each with its derivative).
enum class DensityActivation { Relu, Softplus, Exp };
constexpr float kExpDensityMax = 15.0f;  // exp's raw bound, NERFCL_EXP_DENSITY_MAX of density.cl
// The kernels' code of an activation (NERFCL_ACTIVATION_*).
cl_int density_activation_code(DensityActivation activation);
// "relu" | "softplus" | "exp" (a config's density_activation); throws Error on any other name.
DensityActivation density_activation_named(const std::string& name);
// The kernels' sigma = act(x) on the host, in float (for the mesh lattice).
float density_activation_host(float x, DensityActivation activation);

struct CompositeParams {
  DensityActivation activation = DensityActivation::Relu;  // the seed uses ReLU
  float noise_std = 0;  // std of Gaussian noise added to raw density (training only; 0 = off)
  RandomKey key;        // noise draws: (seed, NERFCL_STREAM_DENSITY_NOISE, step, ray key, sample in ray, 0)
  std::array<float, 3> background{1, 1, 1};  // colour behind the ray, weighted by 1 - acc
  // [R*3] a colour behind each ray instead of `background` (training over random backgrounds); nullptr: off
  const DeviceBuffer<float>* ray_background = nullptr;
  float termination_threshold = 0;  // samples with transmittance T < this get weight 0 (0 = off)
};

// Forward outputs; backward needs none of them (it recomputes what it uses).
struct CompositeOutputs {
  DeviceBuffer<float> rgb;      // [R*3] composited colour, background included
  DeviceBuffer<float> depth;    // [R] expected depth sum_i w_i t_i (not normalised by acc, as the seed)
  DeviceBuffer<float> acc;      // [R] opacity sum_i w_i
  DeviceBuffer<float> weights;  // [S] w_i = T_i alpha_i (for importance sampling)

  CompositeOutputs() = default;
  CompositeOutputs(Context& context, std::size_t ray_capacity, std::size_t sample_capacity,
                   const std::string& name = "composite");
};

// tau_i = sigma_i delta_i, T_i = exp(-sum_{j<i} tau_j), alpha_i = 1 - exp(-tau_i), w_i = T_i alpha_i;
// rgb = sum_i w_i c_i + (1 - acc) background, depth = sum_i w_i t_i, acc = sum_i w_i.
// Inputs per packed sample: raw_sigma, delta, t [S], rgb [S*3] (already in [0, 1]).
// Rays whose (offset, count) fall outside the sample buffers get NaN outputs.
void composite_forward(Context& context, const SampleLayout& layout, const RayBuffers& rays_in, std::size_t rays,
                       const DeviceBuffer<float>& raw_sigma, const DeviceBuffer<float>& rgb,
                       const DeviceBuffer<float>& delta, const DeviceBuffer<float>& t, const CompositeParams& params,
                       CompositeOutputs& out);

// Gradients of a loss L w.r.t. raw_sigma [S] and the sample colours [S*3], given dL/drgb [R*3] and
// optionally dL/ddepth [R], dL/dacc [R] and dL/dw [S] of a loss on the weights themselves (the distortion
// loss; nullptr = zero). Same inputs and params as the forward.
// O(samples) per ray (two passes, suffix sums; grad_raw_sigma and grad_sample_rgb double as scratch).
void composite_backward(Context& context, const SampleLayout& layout, const RayBuffers& rays_in, std::size_t rays,
                        const DeviceBuffer<float>& raw_sigma, const DeviceBuffer<float>& rgb,
                        const DeviceBuffer<float>& delta, const DeviceBuffer<float>& t, const CompositeParams& params,
                        const DeviceBuffer<float>& grad_rgb, const DeviceBuffer<float>* grad_depth,
                        const DeviceBuffer<float>* grad_acc, DeviceBuffer<float>& grad_raw_sigma,
                        DeviceBuffer<float>& grad_sample_rgb, const DeviceBuffer<float>* grad_weights = nullptr);

}  // namespace nerfcl

// Host routines of kernels/render/composite.cl: checks, parameter packing and launches.
#include "nerfcl/render/composite.h"

#include <algorithm>
#include <cmath>

#include "render_checks.h"

namespace nerfcl {

CompositeOutputs::CompositeOutputs(Context& context, std::size_t ray_capacity, std::size_t sample_capacity,
                                   const std::string& name)
    : rgb(context, ray_capacity * 3, name + ".rgb"),
      depth(context, ray_capacity, name + ".depth"),
      acc(context, ray_capacity, name + ".acc"),
      weights(context, sample_capacity, name + ".weights") {}

namespace {

void check_params(const char* routine, const CompositeParams& params) {
  require(std::isfinite(params.noise_std) && params.noise_std >= 0,
          std::string(routine) + ": noise_std must be finite and >= 0");
  require(std::isfinite(params.termination_threshold) && params.termination_threshold >= 0 &&
              params.termination_threshold <= 1,
          std::string(routine) + ": termination_threshold must lie in [0, 1]");
}

// Checks the per-ray inputs and returns how many packed samples every per-sample buffer can hold.
std::size_t check_inputs(const char* routine, const SampleLayout& layout, const RayBuffers& rays_in, std::size_t rays,
                         const DeviceBuffer<float>& raw_sigma, const DeviceBuffer<float>& rgb,
                         const DeviceBuffer<float>& delta, const DeviceBuffer<float>& t) {
  detail::to_uint(routine, "rays", rays);
  detail::require_size(routine, layout.ray_offset, rays);
  detail::require_size(routine, layout.ray_count, rays);
  detail::require_size(routine, rays_in.keys, rays);
  return std::min({raw_sigma.size(), rgb.size() / 3, delta.size(), t.size(), std::size_t(UINT32_MAX)});
}

// The per-ray background buffer, checked, or a valid never-read stand-in (flag 0) when there is none.
const DeviceBuffer<float>& ray_background_arg(const char* routine, const CompositeParams& params, std::size_t rays,
                                              const DeviceBuffer<float>& stand_in) {
  if (!params.ray_background) return stand_in;
  detail::require_size(routine, *params.ray_background, rays * 3);
  return *params.ray_background;
}

}  // namespace

cl_int density_activation_code(DensityActivation activation) {
  switch (activation) {
    case DensityActivation::Softplus:
      return 1;
    case DensityActivation::Exp:
      return 2;
    default:
      return 0;
  }
}

DensityActivation density_activation_named(const std::string& name) {
  if (name == "relu") return DensityActivation::Relu;
  if (name == "softplus") return DensityActivation::Softplus;
  if (name == "exp") return DensityActivation::Exp;
  throw Error("unknown density activation '" + name + "' (relu, softplus or exp)");
}

float density_activation_host(float x, DensityActivation activation) {
  if (std::isnan(x)) return x;
  if (activation == DensityActivation::Softplus) return std::max(x, 0.0f) + std::log1p(std::exp(-std::fabs(x)));
  if (activation == DensityActivation::Exp) return std::exp(std::min(x, kExpDensityMax));
  return std::max(x, 0.0f);
}

void composite_forward(Context& context, const SampleLayout& layout, const RayBuffers& rays_in, std::size_t rays,
                       const DeviceBuffer<float>& raw_sigma, const DeviceBuffer<float>& rgb,
                       const DeviceBuffer<float>& delta, const DeviceBuffer<float>& t, const CompositeParams& params,
                       CompositeOutputs& out) {
  const char* routine = "composite_forward";
  check_params(routine, params);
  std::size_t samples = check_inputs(routine, layout, rays_in, rays, raw_sigma, rgb, delta, t);
  samples = std::min(samples, out.weights.size());
  detail::require_size(routine, out.rgb, rays * 3);
  detail::require_size(routine, out.depth, rays);
  detail::require_size(routine, out.acc, rays);
  context.run(context.kernel("render/composite.cl", "composite_forward"), {rays, context.default_local_size()},
              layout.ray_offset, layout.ray_count, rays_in.keys, static_cast<cl_uint>(rays),
              static_cast<cl_uint>(samples), raw_sigma, rgb, delta, t, density_activation_code(params.activation),
              params.noise_std, params.key.seed, params.key.step, params.background[0], params.background[1],
              params.background[2], ray_background_arg(routine, params, rays, out.rgb),
              cl_int(params.ray_background ? 1 : 0), params.termination_threshold, out.rgb, out.depth, out.acc,
              out.weights);
}

void composite_backward(Context& context, const SampleLayout& layout, const RayBuffers& rays_in, std::size_t rays,
                        const DeviceBuffer<float>& raw_sigma, const DeviceBuffer<float>& rgb,
                        const DeviceBuffer<float>& delta, const DeviceBuffer<float>& t, const CompositeParams& params,
                        const DeviceBuffer<float>& grad_rgb, const DeviceBuffer<float>* grad_depth,
                        const DeviceBuffer<float>* grad_acc, DeviceBuffer<float>& grad_raw_sigma,
                        DeviceBuffer<float>& grad_sample_rgb, const DeviceBuffer<float>* grad_weights) {
  const char* routine = "composite_backward";
  check_params(routine, params);
  std::size_t samples = check_inputs(routine, layout, rays_in, rays, raw_sigma, rgb, delta, t);
  samples = std::min({samples, grad_raw_sigma.size(), grad_sample_rgb.size() / 3});
  detail::require_size(routine, grad_rgb, rays * 3);
  if (grad_depth) detail::require_size(routine, *grad_depth, rays);
  if (grad_acc) detail::require_size(routine, *grad_acc, rays);
  if (grad_weights) detail::require_size(routine, *grad_weights, samples);
  // Absent upstream gradients are flagged off; grad_rgb stands in as a valid, never-read buffer.
  const DeviceBuffer<float>& depth_arg = grad_depth ? *grad_depth : grad_rgb;
  const DeviceBuffer<float>& acc_arg = grad_acc ? *grad_acc : grad_rgb;
  const DeviceBuffer<float>& weights_arg = grad_weights ? *grad_weights : grad_rgb;
  context.run(context.kernel("render/composite.cl", "composite_backward"), {rays, context.default_local_size()},
              layout.ray_offset, layout.ray_count, rays_in.keys, static_cast<cl_uint>(rays),
              static_cast<cl_uint>(samples), raw_sigma, rgb, delta, t, density_activation_code(params.activation),
              params.noise_std, params.key.seed, params.key.step, params.background[0], params.background[1],
              params.background[2], ray_background_arg(routine, params, rays, grad_rgb),
              cl_int(params.ray_background ? 1 : 0), params.termination_threshold, grad_rgb, depth_arg,
              cl_int(grad_depth ? 1 : 0), acc_arg, cl_int(grad_acc ? 1 : 0), weights_arg, cl_int(grad_weights ? 1 : 0),
              grad_raw_sigma, grad_sample_rgb);
}

}  // namespace nerfcl

// Host routine of kernels/render/distortion.cl: checks, parameter packing and the launch.
#include "nerfcl/render/distortion.h"

#include <algorithm>
#include <cmath>

#include "render_checks.h"

namespace nerfcl {

void distortion_loss(Context& context, const SampleLayout& layout, const RayBuffers& rays_in, std::size_t rays,
                     const DeviceBuffer<float>& t, const DeviceBuffer<float>& delta, const DeviceBuffer<float>& weights,
                     const DistortionParams& params, DeviceBuffer<float>& grad_weights, DeviceBuffer<float>* loss) {
  const char* routine = "distortion_loss";
  require(std::isfinite(params.near) && std::isfinite(params.far) && params.near < params.far,
          "distortion_loss: needs finite bounds near < far");
  require(params.space == DistortionSpace::Linear || params.near > 0,
          "distortion_loss: the inverse space needs near > 0");
  require(std::isfinite(params.scale), "distortion_loss: the scale must be finite");
  detail::to_uint(routine, "rays", rays);
  detail::require_size(routine, layout.ray_offset, rays);
  detail::require_size(routine, layout.ray_count, rays);
  detail::require_size(routine, rays_in.directions, rays * 3);
  if (loss) detail::require_size(routine, *loss, rays);
  const std::size_t samples =
      std::min({t.size(), delta.size(), weights.size(), grad_weights.size(), std::size_t(UINT32_MAX)});
  const cl_int space = params.space == DistortionSpace::Inverse ? 1 : 0;  // NERFCL_DISTORTION_*
  context.run(context.kernel("render/distortion.cl", "distortion_loss"), {rays, context.default_local_size()},
              layout.ray_offset, layout.ray_count, static_cast<cl_uint>(rays), static_cast<cl_uint>(samples),
              rays_in.directions, t, delta, weights, space, params.near, params.far, params.scale, cl_int(loss ? 1 : 0),
              loss ? *loss : grad_weights, grad_weights);  // grad_weights: a never-written stand-in
}

}  // namespace nerfcl

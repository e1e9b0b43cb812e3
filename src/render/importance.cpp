// Host routine of kernels/render/importance.cl: checks and launch of the fused sample_pdf + merge.
#include "nerfcl/render/importance.h"

#include "render_checks.h"

namespace nerfcl {

void samples_importance(Context& context, const RayBuffers& rays_in, std::size_t rays,
                        const DeviceBuffer<float>& coarse_t, const DeviceBuffer<float>& coarse_weights,
                        std::size_t n_coarse, std::size_t n_fine, bool deterministic, RandomKey key,
                        DeviceBuffer<float>& merged_t) {
  const char* routine = "samples_importance";
  require(n_coarse >= 3,
          std::string(routine) + ": needs at least 3 coarse samples per ray (got " + std::to_string(n_coarse) + ")");
  require(n_fine >= 1, std::string(routine) + ": needs at least 1 fine sample per ray");
  const cl_uint n_rays = detail::to_uint(routine, "rays", rays);
  detail::to_uint(routine, "rays * (n_coarse + n_fine)", rays * (n_coarse + n_fine));
  detail::require_size(routine, rays_in.keys, rays);
  detail::require_size(routine, coarse_t, rays * n_coarse);
  detail::require_size(routine, coarse_weights, rays * n_coarse);
  detail::require_size(routine, merged_t, rays * (n_coarse + n_fine));
  context.run(context.kernel("render/importance.cl", "samples_importance"), {rays, context.default_local_size()},
              rays_in.keys, n_rays, coarse_t, coarse_weights, static_cast<cl_uint>(n_coarse),
              static_cast<cl_uint>(n_fine), cl_int(deterministic ? 1 : 0), key.seed, key.step, merged_t);
}

}  // namespace nerfcl

// Host routines of kernels/render/samplers.cl: the dense layout, stratified depths and sample points.
#include "nerfcl/render/samplers.h"

#include <algorithm>
#include <cmath>

#include "render_checks.h"

namespace nerfcl {

SampleLayout::SampleLayout(Context& context, std::size_t ray_capacity, const std::string& name)
    : ray_offset(context, ray_capacity, name + ".ray_offset"), ray_count(context, ray_capacity, name + ".ray_count") {}

std::size_t SampleLayout::capacity() const { return std::min(ray_offset.size(), ray_count.size()); }

void layout_dense(Context& context, std::size_t rays, std::size_t samples_per_ray, SampleLayout& out) {
  const char* routine = "layout_dense";
  const cl_uint n_rays = detail::to_uint(routine, "rays", rays);
  const cl_uint n = detail::to_uint(routine, "samples_per_ray", samples_per_ray);
  detail::to_uint(routine, "rays * samples_per_ray", rays * samples_per_ray);
  detail::require_size(routine, out.ray_offset, rays);
  detail::require_size(routine, out.ray_count, rays);
  context.run(context.kernel("render/samplers.cl", "layout_dense"), {rays, context.default_local_size()},
              out.ray_offset, out.ray_count, n_rays, n);
}

namespace {
void check_stratified(const char* routine, const RayBuffers& rays_in, std::size_t rays, std::size_t n,
                      const DeviceBuffer<float>& t) {
  require(n > 0, std::string(routine) + ": needs at least one sample per ray");
  detail::to_uint(routine, "rays * n", rays * n);
  detail::require_size(routine, rays_in.keys, rays);
  detail::require_size(routine, t, rays * n);
}
}  // namespace

void samples_stratified(Context& context, const RayBuffers& rays_in, std::size_t rays, std::size_t n, float near,
                        float far, bool jitter, RandomKey key, DeviceBuffer<float>& t) {
  const char* routine = "samples_stratified";
  check_stratified(routine, rays_in, rays, n, t);
  require(std::isfinite(near) && std::isfinite(far) && near <= far,
          std::string(routine) + ": needs finite near <= far, got near = " + std::to_string(near) +
              ", far = " + std::to_string(far));
  context.run(context.kernel("render/samplers.cl", "samples_stratified"), {rays * n, context.default_local_size()},
              rays_in.keys, static_cast<cl_uint>(rays), static_cast<cl_uint>(n), near, far, cl_int(jitter ? 1 : 0),
              key.seed, key.step, t);
}

void samples_stratified(Context& context, const RayBuffers& rays_in, std::size_t rays, std::size_t n,
                        const DeviceBuffer<float>& ray_near, const DeviceBuffer<float>& ray_far, bool jitter,
                        RandomKey key, DeviceBuffer<float>& t) {
  const char* routine = "samples_stratified";
  check_stratified(routine, rays_in, rays, n, t);
  detail::require_size(routine, ray_near, rays);
  detail::require_size(routine, ray_far, rays);
  context.run(context.kernel("render/samplers.cl", "samples_stratified_bounds"),
              {rays * n, context.default_local_size()}, rays_in.keys, ray_near, ray_far, static_cast<cl_uint>(rays),
              static_cast<cl_uint>(n), cl_int(jitter ? 1 : 0), key.seed, key.step, t);
}

void samples_points(Context& context, const RayBuffers& rays_in, const SampleLayout& layout, std::size_t rays,
                    const DeviceBuffer<float>& t, DeviceBuffer<float>& points, DeviceBuffer<float>& view_dirs,
                    DeviceBuffer<float>& delta) {
  const char* routine = "samples_points";
  const cl_uint n_rays = detail::to_uint(routine, "rays", rays);
  detail::require_size(routine, rays_in.origins, rays * 3);
  detail::require_size(routine, rays_in.directions, rays * 3);
  detail::require_size(routine, layout.ray_offset, rays);
  detail::require_size(routine, layout.ray_count, rays);
  // Samples the buffers can hold; the kernel skips rays whose samples fall past it.
  const std::size_t samples =
      std::min({t.size(), delta.size(), points.size() / 3, view_dirs.size() / 3, std::size_t(UINT32_MAX)});
  context.run(context.kernel("render/samplers.cl", "samples_points"), {rays, context.default_local_size()},
              rays_in.origins, rays_in.directions, layout.ray_offset, layout.ray_count, n_rays,
              static_cast<cl_uint>(samples), t, points, view_dirs, delta);
}

void samples_view_dirs(Context& context, const DeviceBuffer<float>& directions, const SampleLayout& layout,
                       std::size_t rays, DeviceBuffer<float>& view_dirs) {
  const char* routine = "samples_view_dirs";
  const cl_uint n_rays = detail::to_uint(routine, "rays", rays);
  detail::require_size(routine, directions, rays * 3);
  detail::require_size(routine, layout.ray_offset, rays);
  detail::require_size(routine, layout.ray_count, rays);
  const std::size_t samples = std::min(view_dirs.size() / 3, std::size_t(UINT32_MAX));
  context.run(context.kernel("render/samplers.cl", "samples_view_dirs"), {rays, context.default_local_size()},
              directions, layout.ray_offset, layout.ray_count, n_rays, static_cast<cl_uint>(samples), view_dirs);
}

}  // namespace nerfcl

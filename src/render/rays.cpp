// Host routines of kernels/render/rays.cl: shape checks and launches.
#include "nerfcl/render/rays.h"

#include <algorithm>

#include "nerfcl/render/supersample.h"
#include "render_checks.h"

namespace nerfcl {

RayBuffers::RayBuffers(Context& context, std::size_t capacity, const std::string& name)
    : origins(context, capacity * 3, name + ".origins"),
      directions(context, capacity * 3, name + ".directions"),
      keys(context, capacity, name + ".keys") {}

std::size_t RayBuffers::capacity() const { return std::min({origins.size() / 3, directions.size() / 3, keys.size()}); }

namespace {
void check_ray_outputs(const char* routine, const RayBuffers& out, std::size_t rays) {
  detail::require_size(routine, out.origins, rays * 3);
  detail::require_size(routine, out.directions, rays * 3);
  detail::require_size(routine, out.keys, rays);
}
}  // namespace

namespace {
// Both pixel launchers: one kernel, centre or jittered points.
void generate(const char* routine, Context& context, const DeviceBuffer<nerfcl_camera>& cameras,
              const DeviceBuffer<cl_uint>& pixel_ids, std::size_t rays, bool jitter, cl_uint first_ray, cl_uint seed,
              cl_uint step, RayBuffers& out) {
  const cl_uint n = detail::to_uint(routine, "rays", rays);
  require(!cameras.empty(), std::string(routine) + ": buffer '" + cameras.name() + "' holds no camera");
  detail::require_size(routine, pixel_ids, rays);
  check_ray_outputs(routine, out, rays);
  const cl_uint n_cameras = detail::to_uint(routine, "cameras", cameras.size());
  context.run(context.kernel("render/rays.cl", "rays_generate"), {rays, context.default_local_size()}, cameras,
              n_cameras, pixel_ids, n, cl_int(jitter ? 1 : 0), first_ray, seed, step, out.origins, out.directions,
              out.keys);
}
}  // namespace

void rays_generate(Context& context, const DeviceBuffer<nerfcl_camera>& cameras, const DeviceBuffer<cl_uint>& pixel_ids,
                   std::size_t rays, RayBuffers& out) {
  generate("rays_generate", context, cameras, pixel_ids, rays, false, 0, 0, 0, out);
}

void rays_generate_jittered(Context& context, const DeviceBuffer<nerfcl_camera>& cameras,
                            const DeviceBuffer<cl_uint>& pixel_ids, std::size_t rays, cl_uint first_ray, cl_uint seed,
                            cl_uint step, RayBuffers& out) {
  generate("rays_generate_jittered", context, cameras, pixel_ids, rays, true, first_ray, seed, step, out);
}

namespace {
// side^2 rays per pixel, for pixels pixels: the ray count, checked against 32-bit indices.
std::size_t subpixel_rays(const char* routine, std::size_t pixels, cl_uint side) {
  require(side >= 1 && side <= static_cast<cl_uint>(kMaxSupersample),
          std::string(routine) + ": " + std::to_string(side) + " rays per pixel side (1 to " +
              std::to_string(kMaxSupersample) + ")");
  const std::size_t rays = pixels * side * side;
  detail::to_uint(routine, "rays", rays);
  return rays;
}
}  // namespace

void rays_generate_subpixels(Context& context, const DeviceBuffer<nerfcl_camera>& cameras,
                             const DeviceBuffer<cl_uint>& pixel_ids, std::size_t pixels, cl_uint side,
                             cl_uint first_pixel, cl_uint seed, cl_uint step, RayBuffers& out, bool jitter) {
  const char* routine = "rays_generate_subpixels";
  const std::size_t rays = subpixel_rays(routine, pixels, side);
  require(!cameras.empty(), std::string(routine) + ": buffer '" + cameras.name() + "' holds no camera");
  detail::require_size(routine, pixel_ids, pixels);
  check_ray_outputs(routine, out, rays);
  const cl_uint n_cameras = detail::to_uint(routine, "cameras", cameras.size());
  context.run(context.kernel("render/rays.cl", "rays_generate_subpixels"), {rays, context.default_local_size()},
              cameras, n_cameras, pixel_ids, static_cast<cl_uint>(pixels), side, first_pixel, seed, step,
              static_cast<cl_int>(jitter ? 1 : 0), out.origins, out.directions, out.keys);
}

void rays_generate_range(Context& context, const DeviceBuffer<nerfcl_camera>& cameras, cl_uint camera_index,
                         cl_uint first_pixel, std::size_t pixels, RayBuffers& out, cl_uint side) {
  const char* routine = "rays_generate_range";
  const std::size_t rays = subpixel_rays(routine, pixels, side);
  require(camera_index < cameras.size(), std::string(routine) + ": camera " + std::to_string(camera_index) +
                                             " is past buffer '" + cameras.name() + "' of " +
                                             std::to_string(cameras.size()) + " cameras");
  check_ray_outputs(routine, out, rays);
  const cl_uint n_cameras = detail::to_uint(routine, "cameras", cameras.size());
  context.run(context.kernel("render/rays.cl", "rays_generate_range"), {rays, context.default_local_size()}, cameras,
              n_cameras, camera_index, first_pixel, static_cast<cl_uint>(pixels), side, out.origins, out.directions,
              out.keys);
}

}  // namespace nerfcl

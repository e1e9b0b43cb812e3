// Host routines of the marcher and the visibility compaction (kernels/render/march.cl): checks,
// count pass, device scan, one read of the total, write pass.
#include "nerfcl/render/ray_march.h"

#include <algorithm>
#include <cmath>

#include "nerfcl/render/aabb.h"
#include "render_checks.h"

namespace nerfcl {

PackedSamples::PackedSamples(Context& context, std::size_t ray_capacity, std::size_t sample_capacity,
                             const std::string& name)
    : layout(context, ray_capacity, name + ".layout"),
      t(context, sample_capacity, name + ".t"),
      delta(context, sample_capacity, name + ".delta"),
      points(context, sample_capacity * 3, name + ".points"),
      view_dirs(context, sample_capacity * 3, name + ".view_dirs"),
      sample_ray(context, sample_capacity, name + ".sample_ray"),
      scratch(context, ray_capacity + 1, name + ".scratch") {}

std::size_t PackedSamples::ray_capacity() const {
  return std::min(layout.capacity(), scratch.size() > 0 ? scratch.size() - 1 : 0);
}

std::size_t PackedSamples::sample_capacity() const {
  return std::min(
      {t.size(), delta.size(), points.size() / 3, view_dirs.size() / 3, sample_ray.size(), std::size_t(UINT32_MAX)});
}

float march_default_step(const Aabb& box) { return aabb_diagonal(box) / 1024.0f; }

std::size_t march_sample_limit(const MarchParams& params, const PackedSamples& out) {
  const std::size_t capacity = out.sample_capacity();
  return params.sample_limit > 0 ? std::min(params.sample_limit, capacity) : capacity;
}

namespace {

void check_packed(const char* routine, const PackedSamples& out, std::size_t rays) {
  require(out.ray_capacity() >= rays, std::string(routine) + ": packed samples hold " +
                                          std::to_string(out.ray_capacity()) + " rays, need " + std::to_string(rays));
}

}  // namespace

void ray_march(Context& context, const RayBuffers& rays_in, std::size_t rays, const DeviceBuffer<float>& t_near,
               const DeviceBuffer<float>& t_far, const OccupancyGrid& grid, const MarchParams& params,
               PackedSamples& out) {
  const char* routine = "ray_march";
  const cl_uint n = detail::to_uint(routine, "rays", rays);
  require(std::isfinite(params.dt_min) && params.dt_min > 0,
          std::string(routine) + ": dt_min must be finite and > 0 (march_default_step(box) gives the default)");
  require(std::isfinite(params.cone_angle) && params.cone_angle >= 0,
          std::string(routine) + ": cone_angle must be finite and >= 0");
  const float dt_max = params.dt_max > 0 ? params.dt_max : 1e30f;
  require(!(dt_max < params.dt_min), std::string(routine) + ": dt_max must be >= dt_min");
  require(params.max_steps > 0, std::string(routine) + ": max_steps must be > 0");
  detail::require_size(routine, rays_in.origins, rays * 3);
  detail::require_size(routine, rays_in.directions, rays * 3);
  detail::require_size(routine, rays_in.keys, rays);
  detail::require_size(routine, t_near, rays);
  detail::require_size(routine, t_far, rays);
  check_packed(routine, out, rays);
  const std::size_t capacity = march_sample_limit(params, out);
  const Aabb& b = grid.box();
  const cl_uint res = static_cast<cl_uint>(grid.resolution());
  const cl_uint coarse_res = static_cast<cl_uint>(grid.coarse_resolution());
  const cl_uint factor = static_cast<cl_uint>(kOccupancyCoarseFactor);
  const cl_int jitter = params.jitter ? 1 : 0;
  const ContractionFrame frame = params.contraction.value_or(ContractionFrame{});
  const cl_int contract = params.contraction ? 1 : 0;
  const Launch1D launch{rays, context.default_local_size()};
  if (rays > 0)
    context.run(context.kernel("render/march.cl", "march_count"), launch, rays_in.origins, rays_in.directions,
                rays_in.keys, t_near, t_far, n, grid.occupancy(), grid.coarse_occupancy(), res, coarse_res, factor,
                b.lo[0], b.lo[1], b.lo[2], b.hi[0], b.hi[1], b.hi[2], contract, frame.centre[0], frame.centre[1],
                frame.centre[2], frame.unit, params.dt_min, dt_max, params.cone_angle, jitter, params.key.seed,
                params.key.step, params.max_steps, out.scratch);
  scan_exclusive(context, out.scratch, rays, out.scratch, out.scan);
  out.requested = scan_total(out.scratch, rays);  // the one host read: sizes the MLP batch
  out.samples = std::min(out.requested, capacity);
  if (rays > 0)
    context.run(context.kernel("render/march.cl", "march_write"), launch, rays_in.origins, rays_in.directions,
                rays_in.keys, t_near, t_far, n, grid.occupancy(), grid.coarse_occupancy(), res, coarse_res, factor,
                b.lo[0], b.lo[1], b.lo[2], b.hi[0], b.hi[1], b.hi[2], contract, frame.centre[0], frame.centre[1],
                frame.centre[2], frame.unit, params.dt_min, dt_max, params.cone_angle, jitter, params.key.seed,
                params.key.step, params.max_steps, out.scratch, static_cast<cl_uint>(capacity), out.layout.ray_offset,
                out.layout.ray_count, out.t, out.delta, out.points, out.view_dirs, out.sample_ray);
}

void samples_compact_visible(Context& context, const PackedSamples& in, std::size_t rays,
                             const DeviceBuffer<float>& raw_sigma, const VisibilityParams& params, PackedSamples& out) {
  const char* routine = "samples_compact_visible";
  const cl_uint n = detail::to_uint(routine, "rays", rays);
  require(std::isfinite(params.transmittance_threshold) && params.transmittance_threshold >= 0 &&
              params.transmittance_threshold <= 1,
          std::string(routine) + ": transmittance_threshold must lie in [0, 1]");
  require(std::isfinite(params.alpha_threshold) && params.alpha_threshold >= 0 && params.alpha_threshold <= 1,
          std::string(routine) + ": alpha_threshold must lie in [0, 1]");
  require(&in != &out, std::string(routine) + ": in and out must be different PackedSamples");
  check_packed(routine, in, rays);
  check_packed(routine, out, rays);
  detail::require_size(routine, raw_sigma, in.samples);
  require(out.sample_capacity() >= in.samples, std::string(routine) + ": output holds " +
                                                   std::to_string(out.sample_capacity()) + " samples, input has " +
                                                   std::to_string(in.samples));
  const cl_uint n_samples = static_cast<cl_uint>(in.samples);
  const cl_int activation = density_activation_code(params.activation);
  const Launch1D launch{rays, context.default_local_size()};
  if (rays > 0)
    context.run(context.kernel("render/march.cl", "march_visible_count"), launch, in.layout.ray_offset,
                in.layout.ray_count, n, n_samples, raw_sigma, in.delta, activation, params.transmittance_threshold,
                params.alpha_threshold, out.scratch);
  scan_exclusive(context, out.scratch, rays, out.scratch, out.scan);
  out.requested = out.samples = scan_total(out.scratch, rays);
  if (rays > 0)
    context.run(context.kernel("render/march.cl", "march_visible_write"), launch, in.layout.ray_offset,
                in.layout.ray_count, n, n_samples, raw_sigma, in.delta, activation, params.transmittance_threshold,
                params.alpha_threshold, out.scratch, in.t, in.points, in.view_dirs, in.sample_ray,
                out.layout.ray_offset, out.layout.ray_count, out.t, out.delta, out.points, out.view_dirs,
                out.sample_ray);
}

}  // namespace nerfcl

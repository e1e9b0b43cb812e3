// Depth samplers along rays and the packed sample layout: stratified depths, sample points,
// view directions and the deltas that compositing consumes.
#pragma once

#include <cstddef>
#include <string>

#include "nerfcl/render/rays.h"

namespace nerfcl {

// Packed samples: ray r owns the flat sample indices ray_offset[r] .. ray_offset[r]+ray_count[r]-1,
// contiguous and sorted by depth t. Counts may differ per ray (and be 0).
struct SampleLayout {
  DeviceBuffer<cl_uint> ray_offset;  // [R] index of the ray's first sample
  DeviceBuffer<cl_uint> ray_count;   // [R] number of samples of the ray

  SampleLayout() = default;
  SampleLayout(Context& context, std::size_t ray_capacity, const std::string& name = "layout");
  std::size_t capacity() const;
};

// Which random numbers a kernel draws: nerfcl_random4(seed, stream, step, ray key, sample, lane).
struct RandomKey {
  cl_uint seed = 0;  // run seed
  cl_uint step = 0;  // training step (a new draw every step)
};

// The dense layout of the seed: offset = r*samples_per_ray, count = samples_per_ray.
void layout_dense(Context& context, std::size_t rays, std::size_t samples_per_ray, SampleLayout& out);

// Stratified depths, dense: t[r*n + k] lies in bin k = [near + k(far-near)/n, near + (k+1)(far-near)/n],
// at u = uniform from (seed, NERFCL_STREAM_STRATIFIED, step, keys[r], k, 0) inside the bin when jitter,
// at the bin midpoint otherwise. Sorted per ray and clamped to [near, far]. Requires near <= far.
void samples_stratified(Context& context, const RayBuffers& rays_in, std::size_t rays, std::size_t n, float near,
                        float far, bool jitter, RandomKey key, DeviceBuffer<float>& t);

// The same with per-ray bounds ray_near[R], ray_far[R] (e.g. from box clipping); far < near is
// treated as far = near (all samples at near, zero deltas).
void samples_stratified(Context& context, const RayBuffers& rays_in, std::size_t rays, std::size_t n,
                        const DeviceBuffer<float>& ray_near, const DeviceBuffer<float>& ray_far, bool jitter,
                        RandomKey key, DeviceBuffer<float>& t);

// Delta of the last sample of a ray, in units of t (multiplied by |d| like the others): the seed's 1e10.
constexpr float kLastSampleDelta = 1e10f;
// Upper bound of any delta written by samples_points, so a delta is never inf (inf * 0 gradients).
constexpr float kMaxDelta = 1e30f;

// Per packed sample s of ray r: points[s] = o + t[s] d, view_dirs[s] = d / |d| (0 when |d| = 0),
// delta[s] = (t[s+1] - t[s]) |d| inside the ray and kLastSampleDelta |d| for its last sample,
// clamped to [0, kMaxDelta]. Shapes: t, delta [S]; points, view_dirs [S*3], S = samples the layout covers.
void samples_points(Context& context, const RayBuffers& rays_in, const SampleLayout& layout, std::size_t rays,
                    const DeviceBuffer<float>& t, DeviceBuffer<float>& points, DeviceBuffer<float>& view_dirs,
                    DeviceBuffer<float>& delta);

// view_dirs of every sample of the layout's rays = the normalised `directions` of its ray (overwrites what
// samples_points wrote): an NDC scene's view directions are its world rays'. Skips rays past the buffer.
void samples_view_dirs(Context& context, const DeviceBuffer<float>& directions, const SampleLayout& layout,
                       std::size_t rays, DeviceBuffer<float>& view_dirs);

}  // namespace nerfcl

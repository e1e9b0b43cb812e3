// Ray marching through the occupancy grid into packed samples (only occupied cells emit samples,
// empty cells are jumped over), and nerfacc-style compaction of the samples that stay visible.
#pragma once

#include <cstddef>
#include <optional>
#include <string>

#include "nerfcl/render/contraction.h"
#include "nerfcl/render/occupancy_grid.h"
#include "nerfcl/render/samplers.h"
#include "nerfcl/render/scan.h"

namespace nerfcl {

// Packed samples of a batch of rays, as composite_forward / composite_backward take them: ray r owns
// samples layout.ray_offset[r] .. + layout.ray_count[r] - 1, sorted by t, contiguous, rays in order.
struct PackedSamples {
  SampleLayout layout;               // [R] per-ray offset and count
  DeviceBuffer<float> t;             // [S] depth of the sample along the unnormalised d
  DeviceBuffer<float> delta;         // [S] world-space length of its step: dt |d| (not t_{i+1} - t_i)
  DeviceBuffer<float> points;        // [S*3] o + t d
  DeviceBuffer<float> view_dirs;     // [S*3] d / |d|
  DeviceBuffer<cl_uint> sample_ray;  // [S] index of the ray that owns the sample
  DeviceBuffer<cl_uint> scratch;     // [R+1] per-ray counts, scanned in place into offsets
  ScanWorkspace scan;
  std::size_t samples = 0;    // packed samples written: min(requested, march_sample_limit())
  std::size_t requested = 0;  // samples the rays asked for (more than samples when truncated)

  PackedSamples() = default;
  PackedSamples(Context& context, std::size_t ray_capacity, std::size_t sample_capacity,
                const std::string& name = "march");
  std::size_t ray_capacity() const;
  std::size_t sample_capacity() const;
  bool truncated() const { return requested > samples; }
};

struct MarchParams {
  float dt_min = 0;              // step in t (> 0); march_default_step(box) = box diagonal / 1024
  float dt_max = 0;              // largest step when cone_angle > 0 (0 = 1e30, no limit)
  float cone_angle = 0;          // dt = clamp(t cone_angle, dt_min, dt_max) when > 0 (instant-ngp: 1/256), else dt_min
  bool jitter = false;           // random start offset u (training) instead of u = 0.5 (rendering)
  RandomKey key;                 // u from (seed, NERFCL_STREAM_STRATIFIED, step, ray key, 0, lane 1)
  cl_uint max_steps = 1u << 20;  // most steps (emitted or skipped) per ray, a guard against huge intervals
  std::size_t sample_limit = 0;  // most samples written (0: out.sample_capacity(); larger is capped by it)
  // Unbounded scenes: walk each ray in the frame's normalised space and look cells up at its contracted
  // point (the grid's box is then contracted space, kContractedHalfWidth); the step grows as
  // dt_min max(1, r^2) beyond the inner cube (at least the cone step, at most dt_max) and the samples'
  // points are contracted. Absent: world space.
  std::optional<ContractionFrame> contraction;
};

// Box diagonal / 1024 = sqrt(3) side / 1024 for a cube: the default marching step.
float march_default_step(const Aabb& box);
// The samples a march into `out` may write: out.sample_capacity(), or params.sample_limit when smaller.
std::size_t march_sample_limit(const MarchParams& params, const PackedSamples& out);

// ray_march: per ray r with bounds [t_near[r], t_far[r]) (rays_clip_box), candidate depths
//   constant step:  t_k = t_near + (k + u) dt_min,              delta_k = dt_min |d|
//   cone_angle > 0: t_0 = t_near + u dt(t_near), t_{k+1} = t_k + dt(t_k),  delta_k = dt(t_k) |d|
// for k = 0, 1, ... while t_k < t_far (and k < max_steps); u = 0.5, or uniform in [0, 1) when jitter.
// Candidate k is emitted iff o + t_k d lies in an occupied cell of grid (points outside the box, beyond
// a 1e-3-cell slack for rounding, count as empty). Empty cells, and empty coarse blocks, are crossed
// without lookups: the march resumes at the last candidate before the cell's exit, so it emits exactly
// what a lookup at every candidate would. Pass 1 counts per ray, a device scan makes offsets, pass 2
// writes t, delta, points, view_dirs, sample_ray and the layout. Samples past march_sample_limit() are
// dropped deterministically (later rays first: a ray keeps min(count, limit - offset), at least 0);
// out.requested tells (one uint read from the device). A ray with a non-finite bound, origin or
// direction gets one sample with NaN t and delta, so the error reaches the loss. Bounds should come from
// rays_clip_box: candidates outside the box are stepped over one by one, not jumped. With a contraction
// the candidates follow the recurrence with the contracted step; empty cells and blocks inside the inner
// cube are jumped as above, those beyond it (where rays bend in contracted space) stepped over one by one;
// points are contract((o + t d - centre) unit), delta stays dt |d| in world units; bounds are [near, far).
// Shapes: t_near, t_far, keys [rays].
void ray_march(Context& context, const RayBuffers& rays_in, std::size_t rays, const DeviceBuffer<float>& t_near,
               const DeviceBuffer<float>& t_far, const OccupancyGrid& grid, const MarchParams& params,
               PackedSamples& out);

// Which marched samples stay for the full model (nerfacc's render_visibility).
struct VisibilityParams {
  DensityActivation activation = DensityActivation::Relu;  // as the compositor applies it
  float transmittance_threshold = 1e-4f;                   // drop samples with T_i < this (early termination; 0 = keep)
  float alpha_threshold = 0;                               // also drop samples with alpha_i < this (0 = keep)
};

// samples_compact_visible: with sigma_i = act(raw_sigma[s_i]) over ALL samples of a ray in order,
//   T_i = exp(-sum_{j<i} sigma_j delta_j), alpha_i = 1 - exp(-sigma_i delta_i),
// keeps sample i iff T_i >= transmittance_threshold and alpha_i >= alpha_threshold, and packs the kept
// samples (t, delta, points, view_dirs, sample_ray unchanged) into out, order preserved. The weight the
// threshold drops from a ray is sum of its dropped w_i <= T at the first dropped sample < threshold.
// raw_sigma [in.samples] comes from RadianceField::density on in.points (nothing saved for backward).
// out.sample_capacity() >= in.samples is required (compaction never grows a ray); out.requested =
// out.samples = kept samples (one uint read).
void samples_compact_visible(Context& context, const PackedSamples& in, std::size_t rays,
                             const DeviceBuffer<float>& raw_sigma, const VisibilityParams& params, PackedSamples& out);

}  // namespace nerfcl

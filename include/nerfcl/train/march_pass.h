// The empty-space-skipping pass of the pipeline (one network, like nerfacc's MLP NeRF): rays clipped to
// the scene box, marched through the occupancy grid into packed samples, density at every marched
// sample, early termination, the field on the samples that stay visible, composite on their layout.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>

#include "nerfcl/nn/field.h"
#include "nerfcl/render/composite.h"
#include "nerfcl/render/distortion.h"
#include "nerfcl/render/occupancy_grid.h"
#include "nerfcl/render/ray_march.h"
#include "nerfcl/train/config.h"
#include "nerfcl/train/step_profiler.h"

namespace nerfcl {

// The scene box of a config (its resolved scene_box field; contracted space's units when contracted).
Aabb config_box(const TrainConfig& config);
// The contraction of a config whose scene_space is "contract" (its contract_frame), else none.
std::optional<ContractionFrame> config_contraction(const TrainConfig& config);
// The grid's schedule and threshold from a config (nerfacc's: decayed maximum, mean-clamped threshold,
// warm-up probing every cell); chunk is the most points one density call may take.
OccupancyConfig occupancy_config(const TrainConfig& config, std::size_t chunk);
// The marching step (t units) of training step `step`: box diagonal / march_samples, or / march_refined_samples
// from step march_refine_after on (when set).
float march_step_at(const TrainConfig& config, std::uint64_t step);

// Samples, densities and gradients of one skipping pass over up to `rays` rays of budget samples each.
class MarchPass {
 public:
  // ray_samples: the samples of one ray per pixel of a full batch (sample_capacity / rays per pixel; 0: all of
  // sample_capacity): the most points one grid-update density call takes, and a training march's room for
  // each of a pixel's rays, so supersampled buffers change nothing before a config supersamples.
  MarchPass(Context& ctx, const TrainConfig& config, std::size_t rays, std::size_t sample_capacity,
            std::size_t ray_samples = 0);

  OccupancyGrid& grid() { return grid_; }
  const OccupancyGrid& grid() const { return grid_; }
  // Marches with the step of training step `step` (march_step_at) from now on: the trainer calls it every
  // step, a loaded model at its checkpoint's step, so evaluation renders with the step it trained with
  // unless the config sets render_march_samples (render_step_size()).
  void set_step(std::uint64_t step);
  // The training march's step at the current step, and the step a render (training = false) marches with.
  float step_size() const { return training_step_; }
  float render_step_size() const { return render_step_ > 0 ? render_step_ : training_step_; }

  // Renders rays [0, n), `group` consecutive rays per pixel (n a multiple of it): returns how many of them (a
  // prefix of whole pixels, >= 1 pixel when n >= 1) had all their marched samples fit the sample capacity
  // (training: batch_samples * (n / group) / batch_rays when set, so a rank's share of the batch gets its
  // share of the target, and at most ray_samples per ray of a pixel); only those have outputs. training jitters the
  // march. A capped training march counts a prefix sized by the last one's samples per ray first, and all n only
  // when that prefix does not fill the cap: the result is a march of all n rays' bit for bit. view_directions,
  // when given, are the rays' directions the field sees as view directions (an NDC
  // scene's world rays).
  std::size_t forward(Context& ctx, const RayBuffers& rays, std::size_t n, RadianceField& field,
                      const CompositeParams& params, bool training, RandomKey key,
                      const DeviceBuffer<float>* view_directions = nullptr, std::size_t group = 1);
  // The distortion loss's weight gradients of the last forward's rays (scale: the loss weight over the step's
  // rays), which the next backward adds to grad_ray_rgb's. Distances are normalised over
  // [near, far] of the config, linearly, or in 1/t when contracted (DistortionSpace).
  void distortion(Context& ctx, const RayBuffers& rays, float scale);
  // Gradients of the last forward's rays from grad_ray_rgb (and the distortion loss, when distortion ran
  // after that forward) into the field; false when it had no samples (nothing to learn: the caller skips the
  // optimiser step).
  bool backward(Context& ctx, const RayBuffers& rays, RadianceField& field, const CompositeParams& params);

  CompositeOutputs& composite() { return composite_; }
  DeviceBuffer<float>& grad_ray_rgb() { return grad_ray_rgb_; }
  DeviceBuffer<float>& loss() { return loss_; }
  std::size_t rays_done() const { return rays_done_; }
  // Rays the last forward's march counted: n, or a capped training march's prefix (see forward).
  std::size_t rays_counted() const { return rays_counted_; }
  // Samples of the last forward: marched (each cost a density query) and kept (the full field).
  std::size_t marched_samples() const { return marched_samples_; }
  std::size_t kept_samples() const { return active_ ? active_->samples : 0; }
  // The samples the field saw in the last forward, and its outputs there.
  const PackedSamples& kept() const { return *active_; }
  // Density queries of the grid updates so far (each update probes grid().last_probed() cells).
  std::uint64_t probes() const { return probes_; }
  void count_probes(std::size_t probed) { probes_ += probed; }
  const DeviceBuffer<float>& raw_sigma() const { return raw_sigma_; }
  const DeviceBuffer<float>& sample_rgb() const { return sample_rgb_; }
  // Times the pass's phases (march, early termination, field forward, composite, their backwards);
  // nullptr turns it off.
  void set_profiler(StepProfiler* profiler) { profiler_ = profiler; }

 private:
  StepProfiler* profiler_ = nullptr;
  void mark(const char* phase) {
    if (profiler_) profiler_->mark(phase);
  }
  OccupancyGrid grid_;
  float near_, far_;
  MarchParams march_;
  VisibilityParams visibility_;
  DeviceBuffer<float> t_near_, t_far_;
  PackedSamples marched_, kept_;
  PackedSamples* active_ = nullptr;    // kept_ after early termination, marched_ without it
  DeviceBuffer<float> marched_sigma_;  // [S] raw density at each marched sample (saves nothing for backward)
  DeviceBuffer<float> raw_sigma_;      // [S] field output at the active samples
  DeviceBuffer<float> sample_rgb_;     // [S*3]
  CompositeOutputs composite_;
  DeviceBuffer<float> grad_ray_rgb_, grad_raw_sigma_, grad_sample_rgb_, loss_;
  DistortionParams distortion_;       // its space and bounds (scale set per step)
  DeviceBuffer<float> grad_weights_;  // [S] dL/dw of the last distortion() (sized only when enabled)
  bool distortion_pending_ = false;   // distortion() ran after the last forward
  std::size_t rays_done_ = 0, rays_counted_ = 0, marched_samples_ = 0;
  std::uint64_t probes_ = 0;
  // The step schedule (march_step_at's two steps and the switch) and the training sample target of the
  // global batch (batch_samples of batch_rays rays; 0: the capacity): all a forward needs of the config.
  float initial_step_ = 0, refined_step_ = 0;
  float training_step_ = 0;  // the step set_step chose
  float render_step_ = 0;    // box diagonal / render_march_samples (0: render with training_step_)
  float training_termination_ = 0, render_termination_ = 0;  // early termination's transmittance, 0: off
  std::uint64_t refine_after_ = 0;
  std::uint64_t batch_samples_ = 0, batch_rays_ = 1;
  std::size_t ray_samples_ = 0;  // see the constructor
  double samples_per_ray_ = 0;   // requested / counted rays of the last training march (0: none yet)
};

}  // namespace nerfcl

// The skipping pass (see march_pass.h): clip, march, density, compaction, field, composite.
#include "nerfcl/train/march_pass.h"

#include <algorithm>

#include "nerfcl/render/aabb.h"
#include "nerfcl/render/samplers.h"

namespace nerfcl {

Aabb config_box(const TrainConfig& config) {
  require(config.scene_box.size() == 6, "skip_empty needs a resolved scene_box (6 values)");
  Aabb box;
  for (int a = 0; a < 3; ++a) {
    box.lo[a] = config.scene_box[a];
    box.hi[a] = config.scene_box[a + 3];
  }
  validate_box(box, "skip_empty");
  return box;
}

std::optional<ContractionFrame> config_contraction(const TrainConfig& config) {
  if (config.scene_space != "contract") return std::nullopt;
  return ContractionFrame::from_values(config.contract_frame);
}

namespace {
DensityActivation activation_of(const TrainConfig& config) {
  return density_activation_named(config.density_activation);
}
// Marching step in t: box diagonal / march_samples (|d| ~ 1 for pinhole rays, so also a world step). A
// contracted box is in normalised units: the step is that length in world units, / unit, inside the
// inner cube (it grows beyond, kernels/render/march.cl).
float march_step_for(const TrainConfig& config, int samples) {
  const float step = aabb_diagonal(config_box(config)) / static_cast<float>(samples);
  const std::optional<ContractionFrame> contraction = config_contraction(config);
  return contraction ? step / contraction->unit : step;
}
float march_step(const TrainConfig& config) { return march_step_for(config, config.march_samples); }
}  // namespace

float march_step_at(const TrainConfig& config, std::uint64_t step) {
  const bool refined =
      config.march_refined_samples > 0 && step >= static_cast<std::uint64_t>(config.march_refine_after);
  return march_step_for(config, refined ? config.march_refined_samples : config.march_samples);
}

OccupancyConfig occupancy_config(const TrainConfig& config, std::size_t chunk) {
  OccupancyConfig grid;
  grid.resolution = config.occupancy_resolution;
  grid.decay = config.occupancy_decay;
  require(config.occupancy_threshold > 0,
          "occupancy_threshold is still 'by the scene' (< 0): resolve_scene_space resolves it before a grid is built");
  grid.opacity_threshold = config.occupancy_threshold;
  // The opacity threshold refers to one step of the initial march (a density threshold that a refined
  // step leaves unchanged, so refining does not empty cells).
  grid.step_size = march_step(config);
  require(config.occupancy_update_interval > 0 && config.occupancy_probe_fraction >= 0,
          "occupancy_update_interval / occupancy_probe_fraction are still 'by the scene' (-1): resolve_scene_scale "
          "resolves them before a grid is built");
  grid.update_interval = static_cast<std::uint32_t>(config.occupancy_update_interval);
  grid.probe_fraction = config.occupancy_probe_fraction;
  grid.warmup_steps = static_cast<std::uint32_t>(config.occupancy_warmup);
  grid.chunk = std::max<std::size_t>(1, std::min<std::size_t>(65536, chunk));
  grid.activation = activation_of(config);
  grid.seed = config.seed;
  grid.occupied_during_warmup = false;  // nerfacc: warm-up probes every cell, the threshold applies at once
  grid.threshold_at_mean = true;
  grid.contracted = config.scene_space == "contract";
  return grid;
}

MarchPass::MarchPass(Context& ctx, const TrainConfig& config, std::size_t rays, std::size_t sample_capacity,
                     std::size_t ray_samples)
    : grid_(ctx, config_box(config), occupancy_config(config, ray_samples > 0 ? ray_samples : sample_capacity)),
      near_(config.near_plane),
      far_(config.far_plane),
      t_near_(ctx, rays, "march.t_near"),
      t_far_(ctx, rays, "march.t_far"),
      marched_(ctx, rays, sample_capacity, "march.marched"),
      kept_(ctx, rays, std::max(config.early_termination, config.render_early_termination) > 0 ? sample_capacity : 1,
            "march.kept"),
      marched_sigma_(ctx, std::max(config.early_termination, config.render_early_termination) > 0 ? sample_capacity : 1,
                     "march.marched_sigma"),
      raw_sigma_(ctx, sample_capacity, "march.raw_sigma"),
      sample_rgb_(ctx, sample_capacity * 3, "march.sample_rgb"),
      composite_(ctx, rays, sample_capacity, "march.composite"),
      grad_ray_rgb_(ctx, rays * 3, "march.grad_ray_rgb"),
      grad_raw_sigma_(ctx, sample_capacity, "march.grad_raw_sigma"),
      grad_sample_rgb_(ctx, sample_capacity * 3, "march.grad_sample_rgb"),
      loss_(ctx, 1, "march.loss"),
      grad_weights_(ctx, config.distortion_weight > 0 ? sample_capacity : 1, "march.grad_weights"),
      initial_step_(march_step(config)),
      refined_step_(march_step_at(config, UINT64_MAX)),  // the initial step when nothing is refined
      refine_after_(static_cast<std::uint64_t>(config.march_refine_after)),
      batch_samples_(static_cast<std::uint64_t>(config.batch_samples)),
      batch_rays_(static_cast<std::uint64_t>(std::max(1, config.batch_rays))),
      ray_samples_(ray_samples > 0 ? std::min(ray_samples, sample_capacity) : sample_capacity) {
  require(config.near_plane >= 0 && config.far_plane > config.near_plane, "skip_empty needs resolved near/far bounds");
  training_step_ = march_step(config);  // forward hands the march its step (training's or rendering's)
  if (config.render_march_samples > 0) render_step_ = march_step_for(config, config.render_march_samples);
  march_.contraction = config_contraction(config);
  // One ray never emits more than the whole capacity, so a forward always completes at least one ray.
  march_.max_steps = static_cast<cl_uint>(std::min<std::size_t>(sample_capacity, UINT32_MAX));
  visibility_.activation = activation_of(config);
  training_termination_ = config.early_termination;
  render_termination_ =
      config.render_early_termination >= 0 ? config.render_early_termination : config.early_termination;
  distortion_.space = march_.contraction ? DistortionSpace::Inverse : DistortionSpace::Linear;
  distortion_.near = config.near_plane;
  distortion_.far = config.far_plane;
  require(config.distortion_weight == 0 || !march_.contraction || config.near_plane > 0,
          "distortion_weight in a contracted scene needs near > 0 (distances are normalised in 1/t)");
}

void MarchPass::set_step(std::uint64_t step) {
  training_step_ = step >= refine_after_ ? refined_step_ : initial_step_;  // = march_step_at(config, step)
}

std::size_t MarchPass::forward(Context& ctx, const RayBuffers& rays, std::size_t n, RadianceField& field,
                               const CompositeParams& params, bool training, RandomKey key,
                               const DeviceBuffer<float>* view_directions, std::size_t group) {
  require(group >= 1 && n % group == 0, "MarchPass::forward: " + std::to_string(n) + " rays are not whole pixels of " +
                                            std::to_string(group) + " rays");
  if (march_.contraction) {
    // Contracted space holds every point of every ray: the bounds are near and far themselves.
    t_near_.fill(near_, 0, n);
    t_far_.fill(far_, 0, n);
  } else {
    rays_clip_box(ctx, rays, n, grid_.box(), near_, far_, t_near_, t_far_);
  }
  march_.jitter = training;
  march_.key = key;
  march_.dt_min = training ? training_step_ : render_step_size();
  visibility_.transmittance_threshold = training ? training_termination_ : render_termination_;
  // Training: the share of the step's sample target that the n / group pixels of its batch_rays carry (all of
  // it for one rank: n / group = batch_rays), at least 1; integers, so every rank rounds the same way on any
  // device. Never more than ray_samples per ray of a pixel: the capacity a batch of single rays has, so a
  // supersampled config's larger buffers change nothing before it supersamples.
  const std::uint64_t pixels = n / group;
  const std::size_t room = ray_samples_ * group;
  march_.sample_limit =
      !training ? 0
      : batch_samples_ > 0
          ? std::min(room, static_cast<std::size_t>(std::max<std::uint64_t>(1, batch_samples_ * pixels / batch_rays_)))
          : room;
  // A capped training march trains only the prefix of the batch whose samples fit the cap, so it counts a
  // prefix first: 1.5x the rays the last capped march's samples per ray say fill the cap, whole pixels, and
  // all n rays only when that prefix did not fill it. A ray's count does not depend on the rays marched
  // with it, so the samples and the rays trained are those of a march of all n, bit for bit; only the work
  // differs (a supersampled batch of 16 384 rays fills 16 384 samples with ~2 000 of them).
  std::size_t counted = n;
  if (training && samples_per_ray_ > 0) {
    const double wanted = 1.5 * static_cast<double>(march_sample_limit(march_, marched_)) / samples_per_ray_;
    const std::size_t pixels_wanted = static_cast<std::size_t>(std::min(wanted / double(group), double(n))) + 1;
    counted = std::min(n, pixels_wanted * group);
  }
  ray_march(ctx, rays, counted, t_near_, t_far_, grid_, march_, marched_);
  if (counted < n && !marched_.truncated()) {
    counted = n;
    ray_march(ctx, rays, counted, t_near_, t_far_, grid_, march_, marched_);
  }
  if (training && counted > 0)
    samples_per_ray_ = std::max(1.0, static_cast<double>(marched_.requested)) / static_cast<double>(counted);
  rays_done_ = rays_counted_ = counted;
  if (marched_.truncated()) {
    // Rays are packed in order: keep the prefix whose samples all fit (offsets are the scanned counts,
    // scratch[r + 1] = end of ray r). One small read, only when the batch overflowed.
    std::vector<cl_uint> ends(counted + 1);
    marched_.scratch.download(ends.data(), counted + 1);
    const std::size_t limit = march_sample_limit(march_, marched_);
    rays_done_ = static_cast<std::size_t>(std::upper_bound(ends.begin() + 1, ends.end(), static_cast<cl_uint>(limit)) -
                                          (ends.begin() + 1));
    rays_done_ -= rays_done_ % group;  // whole pixels only: a pixel's colour is all its rays' mean
    if (rays_done_ == 0 && n > 0 && march_.sample_limit > 0 && ends[group] <= marched_.sample_capacity()) {
      // The first pixel alone marches more samples than the training cap: march again with room for exactly
      // its samples and train it alone, whole, never cut short. The same key gives the same counts, so ends
      // stay valid.
      march_.sample_limit = ends[group];
      ray_march(ctx, rays, counted, t_near_, t_far_, grid_, march_, marched_);
      rays_done_ = group;
    }
    require(rays_done_ > 0 || n == 0, "ray marching: the first pixel alone exceeds the sample capacity");
    marched_.samples = ends[rays_done_];  // drop the cut ray's partial samples: nothing else reads them
  }
  marched_samples_ = marched_.samples;
  active_ = &marched_;
  distortion_pending_ = false;
  mark("march");
  if (visibility_.transmittance_threshold > 0) {
    // Early termination: density alone at every marched sample, then keep those still visible.
    if (marched_.samples > 0) field.density(marched_.points, marched_.samples, marched_sigma_);
    samples_compact_visible(ctx, marched_, rays_done_, marched_sigma_, visibility_, kept_);
    active_ = &kept_;
    mark("early termination");
  }
  if (view_directions && active_->samples > 0)
    samples_view_dirs(ctx, *view_directions, active_->layout, rays_done_, active_->view_dirs);
  if (active_->samples > 0)
    field.forward(active_->points, active_->view_dirs, active_->samples, raw_sigma_, sample_rgb_);
  mark("field forward");
  composite_forward(ctx, active_->layout, rays, rays_done_, raw_sigma_, sample_rgb_, active_->delta, active_->t, params,
                    composite_);
  mark("composite");
  return rays_done_;
}

void MarchPass::distortion(Context& ctx, const RayBuffers& rays, float scale) {
  require(active_ != nullptr, "MarchPass::distortion needs a forward");
  require(grad_weights_.size() >= active_->samples,
          "MarchPass::distortion: the pass was built without distortion_weight");
  distortion_.scale = scale;
  distortion_loss(ctx, active_->layout, rays, rays_done_, active_->t, active_->delta, composite_.weights, distortion_,
                  grad_weights_);
  distortion_pending_ = true;
  mark("distortion loss");
}

bool MarchPass::backward(Context& ctx, const RayBuffers& rays, RadianceField& field, const CompositeParams& params) {
  require(active_ != nullptr, "MarchPass::backward needs a forward");
  if (active_->samples == 0) return false;
  composite_backward(ctx, active_->layout, rays, rays_done_, raw_sigma_, sample_rgb_, active_->delta, active_->t,
                     params, grad_ray_rgb_, nullptr, nullptr, grad_raw_sigma_, grad_sample_rgb_,
                     distortion_pending_ ? &grad_weights_ : nullptr);
  mark("composite backward");
  field.backward(grad_raw_sigma_, grad_sample_rgb_, active_->samples);
  mark("field backward");
  return true;
}

}  // namespace nerfcl

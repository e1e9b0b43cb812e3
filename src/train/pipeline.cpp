// The coarse + fine render pipeline on the device (see pipeline.h).
#include "nerfcl/train/pipeline.h"

#include <algorithm>

#include "nerfcl/render/importance.h"
#include "nerfcl/render/supersample.h"
#include "nerfcl/train/field_factory.h"

namespace nerfcl {

PassBuffers::PassBuffers(Context& ctx, const std::string& name, std::size_t rays, std::size_t n)
    : samples_per_ray(n),
      layout(ctx, rays, name + ".layout"),
      t(ctx, rays * n, name + ".t"),
      points(ctx, rays * n * 3, name + ".points"),
      view_dirs(ctx, rays * n * 3, name + ".view_dirs"),
      delta(ctx, rays * n, name + ".delta"),
      raw_sigma(ctx, rays * n, name + ".raw_sigma"),
      sample_rgb(ctx, rays * n * 3, name + ".sample_rgb"),
      composite(ctx, rays, rays * n, name + ".composite"),
      grad_ray_rgb(ctx, rays * 3, name + ".grad_ray_rgb"),
      grad_raw_sigma(ctx, rays * n, name + ".grad_raw_sigma"),
      grad_sample_rgb(ctx, rays * n * 3, name + ".grad_sample_rgb"),
      loss(ctx, 1, name + ".loss") {}

namespace {
// Initialisation seeds of the two networks: distinct, both functions of the run seed.
constexpr cl_uint kFineSeedSalt = 0x5bd1e995u;
// Samples per ray the first network's buffers hold: the march budget with skipping, else N_c.
std::size_t samples_per_ray_capacity(const TrainConfig& config) {
  return static_cast<std::size_t>(config.skip_empty ? config.march_budget : config.coarse_samples);
}
// The most rays a pixel is traced as: supersample^2.
std::size_t max_subpixels(const TrainConfig& config) {
  return static_cast<std::size_t>(config.supersample) * static_cast<std::size_t>(config.supersample);
}
// Size of a buffer that only supersampled pipelines use (1 element otherwise).
std::size_t when_supersampled(const TrainConfig& config, std::size_t size) {
  return max_subpixels(config) > 1 ? size : 1;
}
// Pixels the per-pixel means hold: with render_supersample, the pipeline's rays (rendering with fewer rays per
// pixel than training takes more pixels per forward, never more than its rays), else the training batch's.
std::size_t rendered_pixels(const TrainConfig& config, std::size_t capacity_pixels) {
  return config.render_supersample > 0 ? capacity_pixels * max_subpixels(config) : capacity_pixels;
}
}  // namespace

NerfPipeline::NerfPipeline(Context& ctx, const TrainConfig& config, std::size_t capacity_pixels,
                           const std::array<float, 3>& background)
    : ctx_(ctx),
      config_(config),
      capacity_(capacity_pixels * max_subpixels(config)),
      rays_(ctx, capacity_, "rays"),
      coarse_field_(make_field(ctx, config, capacity_ * samples_per_ray_capacity(config), config.seed)),
      coarse_(ctx, "coarse", capacity_, config.skip_empty ? 1 : static_cast<std::size_t>(config.coarse_samples)),
      loss_workspace_(ctx),
      ray_background_(ctx, capacity_ * 3, "ray_background"),
      pixel_background_(ctx, when_supersampled(config, capacity_pixels * 3), "pixel_background"),
      pixel_rgb_(ctx, when_supersampled(config, rendered_pixels(config, capacity_pixels) * 3), "pixel_rgb"),
      pixel_grad_(ctx, when_supersampled(config, capacity_pixels * 3), "pixel_grad"),
      pixel_depth_(ctx, when_supersampled(config, rendered_pixels(config, capacity_pixels)), "pixel_depth"),
      pixel_acc_(ctx, when_supersampled(config, rendered_pixels(config, capacity_pixels)), "pixel_acc") {
  config.validate();
  require(config.near_plane >= 0 && config.far_plane >= config.near_plane, "pipeline needs resolved near/far bounds");
  if (config.scene_space == "ndc") {
    ndc_ = NdcSpace::from_values(config.ndc_frame);
    ndc_rays_ = RayBuffers(ctx, capacity_, "ndc_rays");
  }
  composite_params_.activation = density_activation_named(config.density_activation);
  composite_params_.background = background;
  // The grid probes in chunks of one ray per pixel's samples, so supersampling leaves its updates as they were.
  if (config.skip_empty)
    march_ = std::make_unique<MarchPass>(ctx, config, capacity_, capacity_ * samples_per_ray_capacity(config),
                                         capacity_pixels * samples_per_ray_capacity(config));
  if (config.hierarchical) {
    const std::size_t n_fine = static_cast<std::size_t>(config.samples_per_ray_fine());
    fine_field_ = make_field(ctx, config, capacity_ * n_fine, config.seed ^ kFineSeedSalt);
    fine_ = std::make_unique<PassBuffers>(ctx, "fine", capacity_, n_fine);
  }
  set_step(0);
}

void NerfPipeline::set_step(std::uint64_t step) {
  const bool supersampled = config_.supersample > 1 && step >= static_cast<std::uint64_t>(config_.supersample_after);
  subpixel_side_ = static_cast<cl_uint>(supersampled ? config_.supersample : 1);
  if (march_) march_->set_step(step);
}

cl_uint NerfPipeline::render_subpixel_side() const {
  return subpixel_side_ > 1 && config_.render_supersample > 0 ? static_cast<cl_uint>(config_.render_supersample)
                                                              : subpixel_side_;
}

CompositeParams NerfPipeline::params_for(RandomKey key) const {
  CompositeParams params = composite_params_;
  params.key = key;
  params.noise_std = last_training_ ? config_.density_noise : 0.0f;
  if (last_training_ && random_background_) params.ray_background = &ray_background_;
  return params;
}

void NerfPipeline::run_pass(PassBuffers& pass, RadianceField& field, std::size_t n, RandomKey key, const char* name) {
  if (pass.layout_rays != n) {
    layout_dense(ctx_, n, pass.samples_per_ray, pass.layout);
    pass.layout_rays = n;
  }
  samples_points(ctx_, sampled_rays(), pass.layout, n, pass.t, pass.points, pass.view_dirs, pass.delta);
  // NDC samples lie on NDC rays; the field sees the world rays' directions, as nerf-pytorch's LLFF path does.
  if (ndc_) samples_view_dirs(ctx_, rays_.directions, pass.layout, n, pass.view_dirs);
  mark("sampling");
  field.forward(pass.points, pass.view_dirs, n * pass.samples_per_ray, pass.raw_sigma, pass.sample_rgb);
  mark(name);
  composite_forward(ctx_, pass.layout, sampled_rays(), n, pass.raw_sigma, pass.sample_rgb, pass.delta, pass.t,
                    params_for(key), pass.composite);
  mark("composite");
}

void NerfPipeline::update_occupancy(std::uint64_t step) {
  if (!march_) return;
  march_->set_step(step);  // the training step already set it (enqueue_train_step); direct callers need it here
  RadianceField& field = *coarse_field_;
  const bool updated =
      march_->grid().update(step, [&field](const DeviceBuffer<float>& points, std::size_t n, DeviceBuffer<float>& raw) {
        field.density(points, n, raw);
      });
  if (updated) march_->count_probes(march_->grid().last_probed());
  mark("occupancy update");
}

std::size_t NerfPipeline::forward(std::size_t n, bool training, RandomKey key) {
  require(n <= capacity_,
          "pipeline forward of " + std::to_string(n) + " rays exceeds its capacity of " + std::to_string(capacity_));
  const std::size_t per_pixel = training ? subpixels() : render_subpixels();
  require(n % per_pixel == 0, "pipeline forward of " + std::to_string(n) + " rays is not whole pixels of " +
                                  std::to_string(per_pixel) + " rays");
  last_key_ = key;
  last_training_ = training;
  last_per_pixel_ = per_pixel;
  // Each ray of a supersampled training pixel composites over the pixel's random colour.
  if (training && random_background_ && per_pixel > 1)
    subpixel_spread(ctx_, pixel_background_, n / per_pixel, per_pixel, 3, 1.0f, ray_background_);
  if (ndc_) rays_to_ndc(ctx_, rays_, n, *ndc_, ndc_rays_);  // the world rays stay as made: forward may repeat
  if (march_) {
    last_rays_ = march_->forward(ctx_, sampled_rays(), n, *coarse_field_, params_for(key), training, key,
                                 ndc_ ? &rays_.directions : nullptr, per_pixel);  // marks its phases
    return last_rays_;
  }
  last_rays_ = n;
  samples_stratified(ctx_, sampled_rays(), n, coarse_.samples_per_ray, config_.near_plane, config_.far_plane, training,
                     key, coarse_.t);
  run_pass(coarse_, *coarse_field_, n, key, "coarse field forward");
  if (fine_) {
    // Importance samples from the coarse weights; deterministic (linspace u) when not training.
    samples_importance(ctx_, sampled_rays(), n, coarse_.t, coarse_.composite.weights, coarse_.samples_per_ray,
                       static_cast<std::size_t>(config_.fine_samples), !training, key, fine_->t);
    mark("importance sampling");
    run_pass(*fine_, *fine_field_, n, key, "fine field forward");
  }
  return n;
}

void NerfPipeline::set_data_parallel(DataParallel* parallel) {
  parallel_ = parallel && !parallel->alone() ? parallel : nullptr;
  if (march_) march_->grid().set_probe_split(parallel_ ? parallel_->probe_split() : ProbeSplit{});
}

NerfPipeline::PixelValues NerfPipeline::pixel_values(std::size_t pixels) {
  CompositeOutputs& rays = final_composite();
  const std::size_t per_pixel = last_per_pixel_;
  if (per_pixel == 1) return {rays.rgb, rays.depth, rays.acc};
  subpixel_mean(ctx_, rays.rgb, pixels, per_pixel, 3, pixel_rgb_);
  subpixel_mean(ctx_, rays.depth, pixels, per_pixel, 1, pixel_depth_);
  subpixel_mean(ctx_, rays.acc, pixels, per_pixel, 1, pixel_acc_);
  return {pixel_rgb_, pixel_depth_, pixel_acc_};
}

void NerfPipeline::loss(std::size_t n, const DeviceBuffer<float>& target) {
  const std::size_t per_pixel = subpixels();
  const std::size_t pixels = std::min(n, last_rays_) / per_pixel;
  // The step's loss is the mean over all ranks' pixels: this rank's mean weighs local / total.
  float scale = loss_gradient_scale_;
  if (parallel_) {
    const std::size_t total = parallel_->total_rays(pixels);
    scale *= total > 0 ? static_cast<float>(double(pixels) / double(total)) : 0.0f;
  }
  // MSE of the pixels' colours; a supersampled pixel's colour is its rays' mean, so each ray gets 1/K of its
  // pixel's gradient (subpixel_spread, the mean's derivative).
  auto pixel_loss = [&](const DeviceBuffer<float>& ray_rgb, DeviceBuffer<float>& grad_ray_rgb,
                        DeviceBuffer<float>& loss_out) {
    if (per_pixel == 1) {
      mse_loss(ctx_, ray_rgb, target, pixels, scale, grad_ray_rgb, loss_out, 0, loss_workspace_);
      return;
    }
    subpixel_mean(ctx_, ray_rgb, pixels, per_pixel, 3, pixel_rgb_);
    mse_loss(ctx_, pixel_rgb_, target, pixels, scale, pixel_grad_, loss_out, 0, loss_workspace_);
    subpixel_spread(ctx_, pixel_grad_, pixels, per_pixel, 3, 1.0f / static_cast<float>(per_pixel), grad_ray_rgb);
  };
  if (march_) {
    pixel_loss(march_->composite().rgb, march_->grad_ray_rgb(), march_->loss());
    mark("loss");
    // The distortion loss is a mean over every rank's rays: per ray lambda / (K pixels) of this rank's share.
    if (config_.distortion_weight > 0 && pixels > 0)
      march_->distortion(ctx_, sampled_rays(),
                         scale * config_.distortion_weight / static_cast<float>(per_pixel * pixels));
    return;
  }
  pixel_loss(coarse_.composite.rgb, coarse_.grad_ray_rgb, coarse_.loss);
  if (fine_) pixel_loss(fine_->composite.rgb, fine_->grad_ray_rgb, fine_->loss);
  mark("loss");
}

void NerfPipeline::backward_pass(PassBuffers& pass, RadianceField& field, std::size_t n) {
  composite_backward(ctx_, pass.layout, sampled_rays(), n, pass.raw_sigma, pass.sample_rgb, pass.delta, pass.t,
                     params_for(last_key_), pass.grad_ray_rgb, nullptr, nullptr, pass.grad_raw_sigma,
                     pass.grad_sample_rgb);
  mark("composite backward");
  field.backward(pass.grad_raw_sigma, pass.grad_sample_rgb, n * pass.samples_per_ray);
  mark("field backward");
}

void NerfPipeline::backward_and_step(std::size_t n, std::uint64_t step) {
  require(last_training_, "backward needs a training forward");
  if (march_) {
    // No samples (every ray missed or the grid is empty): nothing to learn from this batch.
    sum_and_step(*coarse_field_, march_->backward(ctx_, sampled_rays(), *coarse_field_, params_for(last_key_)), step);
    mark("optimizer");
    return;
  }
  n = std::min(n, last_rays_);
  if (fine_) backward_pass(*fine_, *fine_field_, n);
  backward_pass(coarse_, *coarse_field_, n);
  sum_and_step(*coarse_field_, true, step);
  if (fine_field_) sum_and_step(*fine_field_, true, step);
  mark("optimizer");
}

void NerfPipeline::sum_and_step(RadianceField& field, bool has_gradient, std::uint64_t step) {
  if (parallel_) {
    ctx_.finish();  // the backward's device work is done: what follows is the sum alone
    has_gradient = parallel_->sum_gradients(field, has_gradient);
    mark("gradient allreduce");
  }
  if (has_gradient) field.optimizer_step(step);
}

std::pair<double, double> NerfPipeline::read_loss() {
  float coarse = 0, fine = 0;
  if (march_) {
    march_->loss().download(&coarse, 1);
    return {coarse, coarse};
  }
  coarse_.loss.download(&coarse, 1);
  if (!fine_) return {coarse, coarse};
  fine_->loss.download(&fine, 1);
  return {double(coarse) + double(fine), fine};
}

std::string NerfPipeline::non_finite_parameters() const {
  if (const std::string bad = coarse_field_->non_finite_parameters(); !bad.empty())
    return (fine_field_ ? "coarse field: " : "") + bad;
  if (fine_field_)
    if (const std::string bad = fine_field_->non_finite_parameters(); !bad.empty()) return "fine field: " + bad;
  return "";
}

std::unique_ptr<NerfPipeline> make_training_pipeline(Context& ctx, const TrainConfig& config, std::size_t batch_pixels,
                                                     const std::array<float, 3>& background) {
  try {
    return std::make_unique<NerfPipeline>(ctx, config, batch_pixels, background);
  } catch (const DeviceMemoryError& error) {
    std::string shrink = "lower --batch-rays (now " + std::to_string(batch_pixels) + ")";
    if (config.supersample > 1) shrink += ", --supersample (now " + std::to_string(config.supersample) + ")";
    if (config.skip_empty) shrink += " or --march-budget (now " + std::to_string(config.march_budget) + " samples/ray)";
    throw Error(std::string(error.what()) + ": a training batch does not fit this device; " + shrink);
  }
}

}  // namespace nerfcl

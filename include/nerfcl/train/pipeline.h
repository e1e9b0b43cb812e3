// The seed's render pipeline for a batch of rays, on the device: stratified samples -> coarse field
// -> composite -> importance samples -> fine field on the merged samples -> composite; and its
// backward pass. Shared by the trainer (forward + backward) and by eval/render (forward in chunks).
#pragma once

#include <array>
#include <memory>
#include <optional>
#include <string>

#include "nerfcl/distributed/data_parallel.h"
#include "nerfcl/nn/field.h"
#include "nerfcl/nn/loss.h"
#include "nerfcl/render/composite.h"
#include "nerfcl/render/ndc.h"
#include "nerfcl/render/rays.h"
#include "nerfcl/render/samplers.h"
#include "nerfcl/train/config.h"
#include "nerfcl/train/march_pass.h"
#include "nerfcl/train/step_profiler.h"

namespace nerfcl {

// Buffers of one pass (coarse or fine) over capacity rays with a fixed sample count per ray.
struct PassBuffers {
  PassBuffers(Context& ctx, const std::string& name, std::size_t rays, std::size_t samples_per_ray);
  std::size_t samples_per_ray;
  SampleLayout layout;                  // dense: offset r*n, count n
  DeviceBuffer<float> t;                // [R*n] sorted depths per ray
  DeviceBuffer<float> points;           // [R*n*3] x = o + t d
  DeviceBuffer<float> view_dirs;        // [R*n*3] unit directions
  DeviceBuffer<float> delta;            // [R*n] (t_{i+1} - t_i)|d|
  DeviceBuffer<float> raw_sigma;        // [R*n] field output before the density activation
  DeviceBuffer<float> sample_rgb;       // [R*n*3] field colour in [0, 1]
  CompositeOutputs composite;           // per-ray colour, depth, acc; per-sample weights
  DeviceBuffer<float> grad_ray_rgb;     // [R*3] dL/dcolour from the loss
  DeviceBuffer<float> grad_raw_sigma;   // [R*n]
  DeviceBuffer<float> grad_sample_rgb;  // [R*n*3]
  DeviceBuffer<float> loss;             // [1] this pass's MSE, reduced on the device
  std::size_t layout_rays = 0;          // rays the dense layout was last built for
};

class NerfPipeline {
 public:
  // config must have resolved near/far (>= 0); background is the colour behind every ray;
  // capacity_pixels is the most pixels one forward may take (a training batch, or a render chunk): its
  // buffers hold capacity_pixels * supersample^2 rays.
  NerfPipeline(Context& ctx, const TrainConfig& config, std::size_t capacity_pixels,
               const std::array<float, 3>& background);

  // The most rays one forward may take.
  std::size_t capacity_rays() const { return capacity_; }
  // The most pixels one training forward may take at the current step (capacity_rays() / subpixels()).
  std::size_t capacity_pixels() const { return capacity_ / subpixels(); }
  // Training step `step` from now on (the trainer calls it every step, a loaded model at its checkpoint's step):
  // the rays per pixel (supersample^2 from supersample_after on, else 1) and the march step (MarchPass::set_step).
  void set_step(std::uint64_t step);
  // Rays per pixel side (s) and per pixel (K = s^2) at the current step: ray K q + i belongs to pixel q.
  cl_uint subpixel_side() const { return subpixel_side_; }
  std::size_t subpixels() const { return std::size_t(subpixel_side_) * subpixel_side_; }
  // The same for rendering (a forward with training = false): render_supersample once the model trains
  // supersampled and that is set, else the training's side; and the most pixels one render forward takes.
  cl_uint render_subpixel_side() const;
  std::size_t render_subpixels() const { return std::size_t(render_subpixel_side()) * render_subpixel_side(); }
  std::size_t render_capacity_pixels() const { return capacity_ / render_subpixels(); }
  const TrainConfig& config() const { return config_; }
  bool hierarchical() const { return fine_field_ != nullptr; }
  RayBuffers& rays() { return rays_; }
  RadianceField& coarse_field() { return *coarse_field_; }
  RadianceField* fine_field() { return fine_field_.get(); }

  bool skip_empty() const { return march_ != nullptr; }
  // The skipping pass (occupancy grid, packed samples), or nullptr for the dense pipeline.
  MarchPass* march_pass() { return march_.get(); }

  // Occupancy-grid update of training step `step` (on its schedule; no-op without skipping).
  void update_occupancy(std::uint64_t step);
  // [capacity_pixels*3] a colour behind each training pixel (random-background training writes it per step;
  // a training forward hands it to each of the pixel's rays).
  DeviceBuffer<float>& pixel_background() { return subpixels() > 1 ? pixel_background_ : ray_background_; }
  // Training forwards/backwards composite over ray_background() (true) or the fixed background.
  void set_random_background(bool on) { random_background_ = on; }
  // Renders rays [0, n) of rays() (n a multiple of subpixels(), or of render_subpixels() when not training;
  // rendering marches with render_march_samples' step when set): training adds jitter and density noise and
  // keeps what backward needs. Returns how many rays were rendered: n, or with skipping a prefix of whole
  // pixels whose samples fit the capacity (>= 1 pixel when n >= 1; render the rest in another call).
  std::size_t forward(std::size_t n, bool training, RandomKey key);
  // Per-ray colour, depth and opacity of the last forward (the fine pass when hierarchical).
  CompositeOutputs& final_composite() { return march_ ? march_->composite() : final_pass().composite; }
  // Dense pass buffers (the fine pass when hierarchical, else the coarse one).
  PassBuffers& final_pass() { return fine_ ? *fine_ : coarse_; }
  PassBuffers& coarse_pass() { return coarse_; }

  // Per-pixel colour, depth and opacity of the first `pixels` pixels of the last forward: the final
  // composite's values when a pixel is one ray, else the mean of its rays (subpixel_mean; the last forward's
  // rays per pixel) in the pipeline's own buffers.
  struct PixelValues {
    const DeviceBuffer<float>& rgb;    // [pixels*3]
    const DeviceBuffer<float>& depth;  // [pixels]
    const DeviceBuffer<float>& acc;    // [pixels]
  };
  PixelValues pixel_values(std::size_t pixels);

  // Loss = MSE(coarse) + MSE(fine) of the pixels' colours (their rays' mean) against target [(n/K)*3] over the
  // rays the last forward rendered: each pass's loss buffer and grad_ray_rgb (1/K of its pixel's gradient each).
  void loss(std::size_t n, const DeviceBuffer<float>& target);
  // Backward through both passes into the fields' gradients, then one optimiser step each.
  void backward_and_step(std::size_t n, std::uint64_t step);
  // Reads the last loss values (the one host sync of a step): {total, final-pass mse}.
  std::pair<double, double> read_loss();
  // After read_loss (the queue is then empty, so this costs one tiny read per field): "" when every
  // optimiser step so far kept gradients and parameters finite, else what went wrong and where
  // ("coarse field: non-finite gradient in 'hash table'").
  std::string non_finite_parameters() const;
  // Multiplies the loss gradient (not the reported loss) by scale: loss scaling, 1 by default. Tests use
  // a huge scale to overflow the gradients the way a diverging run does.
  void set_loss_gradient_scale(float scale) { loss_gradient_scale_ = scale; }
  // Data-parallel training (nullptr: one process): the loss becomes the mean over every rank's rays and
  // the gradients are summed over ranks before each optimiser step; the occupancy probes are split.
  void set_data_parallel(DataParallel* parallel);
  // Times each phase of forward/loss/backward (synchronising the queue); nullptr turns it off.
  void set_profiler(StepProfiler* profiler) {
    profiler_ = profiler;
    if (march_) march_->set_profiler(profiler);
  }
  // Charges the work enqueued since the last mark to phase (no-op without a profiler).
  void mark(const char* phase) {
    if (profiler_) profiler_->mark(phase);
  }

 private:
  Context& ctx_;
  TrainConfig config_;
  std::size_t capacity_;  // rays
  cl_uint subpixel_side_ = 1;
  CompositeParams composite_params_;
  RayBuffers rays_;
  // A forward-facing scene's rays in NDC (render/ndc.h), made from rays_ at each forward; absent otherwise.
  std::optional<NdcSpace> ndc_;
  RayBuffers ndc_rays_;
  std::unique_ptr<RadianceField> coarse_field_, fine_field_;
  PassBuffers coarse_;
  std::unique_ptr<PassBuffers> fine_;
  std::unique_ptr<MarchPass> march_;
  LossWorkspace loss_workspace_;
  DeviceBuffer<float> ray_background_;    // [capacity*3] behind each ray
  DeviceBuffer<float> pixel_background_;  // [capacity_pixels*3] behind each pixel, when a pixel may be several rays
  // Supersampled pixels' means and the loss gradient of their colours ([pixels*3], [pixels]: the training batch's
  // pixels; the means with render_supersample set hold capacity_ pixels, which a render with fewer rays per pixel
  // than training's may take).
  DeviceBuffer<float> pixel_rgb_, pixel_grad_, pixel_depth_, pixel_acc_;
  bool random_background_ = false;
  float loss_gradient_scale_ = 1.0f;
  std::size_t last_rays_ = 0;
  std::size_t last_per_pixel_ = 1;  // rays per pixel of the last forward (training's or rendering's)
  RandomKey last_key_{};
  bool last_training_ = false;
  StepProfiler* profiler_ = nullptr;
  DataParallel* parallel_ = nullptr;

  CompositeParams params_for(RandomKey key) const;
  // The rays the samplers and the compositor use: NDC rays for an NDC scene, else the world rays.
  const RayBuffers& sampled_rays() const { return ndc_ ? ndc_rays_ : rays_; }
  void run_pass(PassBuffers& pass, RadianceField& field, std::size_t n, RandomKey key, const char* name);
  void backward_pass(PassBuffers& pass, RadianceField& field, std::size_t n);
  // Sums field's gradients over the ranks (data-parallel), then steps it if any rank had a gradient.
  void sum_and_step(RadianceField& field, bool has_gradient, std::uint64_t step);
};

// The training pipeline for batches of batch_pixels pixels; a batch the device cannot hold is an Error naming
// the buffer, its size, the device's limit and the options that shrink it (--batch-rays, --supersample, and
// with skipping --march-budget), thrown before anything is allocated for good.
std::unique_ptr<NerfPipeline> make_training_pipeline(Context& ctx, const TrainConfig& config, std::size_t batch_pixels,
                                                     const std::array<float, 3>& background);

}  // namespace nerfcl

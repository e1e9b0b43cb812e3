// TrainConfig: every knob of a training run, with defaults, validation and JSON round-trip. The
// resolved config is saved with each model so eval/render rebuild exactly the trained networks.
#pragma once

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace nerfcl {

struct TrainConfig {
  // --- data ---
  std::string data = "data/lego_100";      // scene path (Blender folder, Tiny NeRF .npz, or LLFF folder)
  int downscale = 1;                       // box-filter factor applied at load (focal / K)
  std::string background = "auto";         // "auto" (white for Blender, black otherwise), "white", "black"
  float near_plane = -1.0f;                // < 0: the scene's own near bound
  float far_plane = -1.0f;                 // < 0: the scene's own far bound
  int max_test_views = 0;                  // held-out views decoded (0 = all)
  std::string train_background = "fixed";  // RGBA scenes: "fixed" (train over `background`) or "random" (a
                                           // random colour behind each training ray; evaluation keeps `background`)
  bool pixel_jitter = false;               // training rays through a random point of their pixel, not its centre
                                           // (evaluation keeps the centres)
  int supersample = 1;                     // s: each pixel traced as s x s rays (one stratified random point per
                                           // sub-pixel cell in training, the cells' centres when rendering) whose
                                           // mean is the pixel's colour: the box filter a stored pixel is (1-4)
  std::int64_t supersample_after = 0;      // one centre ray per pixel before this training step; s x s from it on
                                           // (the model renders as it trained at its checkpoint's step)
  bool supersample_jitter = true;          // training's s x s rays: a random point of each sub-pixel cell (true)
                                           // or the cells' centres, the rays rendering traces (false)
  int render_supersample = 0;              // rendering a model that trains supersampled (at its step): s x s centre
                                           // rays per pixel (0: its training's s; 1-4; a model that traces one ray
                                           // per pixel renders one); a finer box filter costs s^2 rays per pixel

  // --- model ---
  std::string model = "vanilla";            // "vanilla": the seed's MLP; "hash": hash grid + small MLPs
  int depth = 8;                            // hidden ReLU layers of the position MLP
  int width = 256;                          // width of those layers
  int skip_layer = 4;                       // layer after which gamma(x) is concatenated again (-1: none)
  bool view_dirs = true;                    // direction branch (false: one head, like Tiny NeRF)
  int view_width = 128;                     // width of the direction layer
  int position_levels = 10;                 // L of gamma(x): 2*3*L values (+3 with the raw input)
  int direction_levels = 4;                 // L of gamma(d)
  bool include_input = true;                // put the raw input in front of gamma (63 / 27 values)
  std::string density_activation = "relu";  // "relu" (the seed), "softplus" or "exp" (truncated; for "hash")
  int hash_levels = 16;                     // hash model: resolution levels L
  int hash_log2_table_size = 19;            // hash model: log2 of entries per level T
  int hash_finest_resolution = 512;         // hash model: cells across the box at the finest level
  float hash_learning_rate = 1e-2f;         // hash model: Adam lr (decays by lr_decay_rate over lr_decay_steps)
  bool hash_sparse_update = false;          // hash model: Adam steps only the table entries each step's gradient
                                            // touched (lazy Adam, nn/hash_adam.h); false: all, every step
  std::vector<float> scene_box;             // [lo x y z, hi x y z] world box; empty: from the dataset / cameras
  // "auto" (train/scene_device.h: NDC for a forward-facing capture, contracted for a 360-degree one, else
  // world), "world", "ndc" (render/ndc.h) or "contract" (render/contraction.h); a trained model stores the
  // resolved choice, and "auto" in an older model's config means world. With ndc or contract, scene_box is
  // in that space's units.
  std::string scene_space = "auto";
  std::vector<float> ndc_frame;       // the resolved NDC frame (15 values, NdcSpace::to_values) when "ndc"
  std::vector<float> contract_frame;  // the resolved contraction (4 values, ContractionFrame) when "contract"
  float contract_inner_scale = 1.1f;  // a new frame's inner half width: this times the farthest training camera's
                                      // |offset|_inf from where they look (render/contraction.h; < 1: the
                                      // cameras in the contracted shell, the inner cube on what they see)

  // --- sampling ---
  int coarse_samples = 64;     // stratified samples per ray (N_c)
  int fine_samples = 128;      // importance samples per ray (N_f); used when hierarchical
  bool hierarchical = true;    // train a fine network on coarse + importance samples
  float density_noise = 0.0f;  // std of Gaussian noise on raw density while training

  // --- empty-space skipping (one network, nerfacc style; needs hierarchical = false) ---
  bool skip_empty = false;                 // march an occupancy grid instead of stratified samples
  int occupancy_resolution = 128;          // grid cells per axis over the scene box
  int march_samples = 512;                 // marching step = box diagonal / this (candidates across the box)
  int march_refine_after = 0;              // from this training step on, the step is box diagonal /
  int march_refined_samples = 0;           // this instead (0: never): a coarse step while the young grid is
                                           // mostly occupied, a finer one once it holds the object
  int render_march_samples = 0;            // with skipping, rendering's (eval, render, view, held-out scores)
                                           // marching step: box diagonal / this (0: the training step at the
                                           // model's step); a finer quadrature of the same density field
  int march_budget = 64;                   // samples per ray a step allocates (batch_rays * this in all); rays
                                           // whose marched samples do not fit are left for a later chunk
  int batch_samples = 0;                   // skipping: samples per training step (nerfacc's target sample
                                           // batch): a step trains the prefix of its shuffled rays whose marched
                                           // samples fit (a rank its share; a first ray above it alone, whole);
                                           // the rest are not trained this step. 0, or more than the capacity
                                           // batch_rays * march_budget: that capacity. Rendering uses the capacity.
  float early_termination = 1e-4f;         // drop samples once transmittance < this (0 = off)
  float render_early_termination = -1;     // rendering's (eval, render, view): the same, < 0: as training
  float occupancy_threshold = 0.01f;       // a cell is occupied when its opacity over one step exceeds this;
                                           // < 0: by the scene (resolve_scene_space: kContractedOccupancyThreshold
                                           // in a contracted capture, kOccupancyThreshold elsewhere)
  float occupancy_decay = 0.95f;           // decayed running maximum of each cell's density
  int occupancy_update_interval = 16;      // grid update every this many steps
  float occupancy_probe_fraction = 0.25f;  // after warm-up an update probes the occupied cells and each other cell
                                           // with this probability
  int occupancy_warmup = 256;              // steps during which every cell is probed at each update
  float distortion_weight = 0.0f;          // lambda of the distortion loss (mip-NeRF 360) on each trained ray's
                                           // weights, mean over the step's rays, in normalised distance (linear
                                           // over [near, far]; 1/t in a contracted scene); 0 = off

  // --- optimisation ---
  int batch_rays = 1024;             // rays per step
  std::string batching = "all";      // "all": shuffled across all images per epoch; "image": one image per step
  float learning_rate = 5e-4f;       // Adam lr at step 0
  float lr_decay_rate = 0.1f;        // lr(step) = lr * rate^(step / lr_decay_steps)
  float lr_decay_steps = 250000.0f;  // steps over which lr decays by lr_decay_rate
  float adam_epsilon = 1e-7f;        // Adam epsilon
  std::int64_t steps = 0;            // total steps (0: derived from epochs)
  double epochs = 1.0;               // passes over all training rays, when steps == 0
  double time_budget = 0.0;          // wall-clock limit in seconds (0: none); training stops at it
  std::uint32_t seed = 0;            // seeds initialisation, shuffles and every sample jitter

  // --- outputs ---
  std::int64_t eval_every = 0;           // held-out PSNR every N steps (0: only at the end)
  double eval_every_seconds = 60.0;      // ... and at least every this many seconds (0: off)
  int eval_views = 1;                    // held-out views used for the periodic PSNR
  int eval_pixels = 40000;               // most pixels a periodic evaluation renders per view: a fixed lattice of
                                         // each view (render_view's stride; 0: whole views); the final one is whole
  std::int64_t checkpoint_every = 1000;  // checkpoint every N steps (and at exit)
  std::int64_t log_every = 50;           // progress/metrics line every N steps
  std::string device = "";               // OpenCL device selector ("" = default)

  // Throws nerfcl::Error naming the first field whose value is out of range.
  void validate() const;
  nlohmann::json to_json() const;
  // Unknown keys are errors (a typo must not silently train something else).
  static TrainConfig from_json(const nlohmann::json& json, const TrainConfig& base);
  static TrainConfig from_json(const nlohmann::json& json) { return from_json(json, TrainConfig()); }
  static TrainConfig load(const std::string& path, const TrainConfig& base);
  static TrainConfig load(const std::string& path) { return load(path, TrainConfig()); }

  // Fields whose values differ from `other` among those that change what a run computes: every field
  // but the run's length (steps, epochs, time_budget), its outputs (eval_*, checkpoint_every,
  // log_every, max_test_views), the device and rendering's settings (render_supersample,
  // render_march_samples). A resumed run with none is the same run.
  std::vector<std::string> result_differences(const TrainConfig& other) const;

  int position_dim() const { return 3 * 2 * position_levels + (include_input ? 3 : 0); }
  int direction_dim() const { return 3 * 2 * direction_levels + (include_input ? 3 : 0); }
  int samples_per_ray_fine() const { return coarse_samples + fine_samples; }
  // A step's batch in words: "4096 rays/step", or with a sample cap "16384 samples/step from 4096 rays".
  std::string batch_description() const;
};

}  // namespace nerfcl

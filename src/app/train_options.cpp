// TrainConfig <-> command-line options.
#include "train_options.h"

#include <ctime>
#include <filesystem>

#include "nerfcl/util/error.h"

#ifndef NERFCL_SOURCE_DIR
#define NERFCL_SOURCE_DIR "."
#endif

namespace nerfcl::app {

void add_train_config_options(cxxopts::Options& options) {
  // clang-format off
  options.add_options("data")
    ("data", "scene: Blender folder, transforms.json folder, COLMAP folder, LLFF folder or Tiny NeRF .npz",
     cxxopts::value<std::string>())
    ("downscale", "box-filter the images by K at load (focal / K)", cxxopts::value<int>())
    ("background", "auto | white | black (for RGBA images)", cxxopts::value<std::string>())
    ("train-background", "RGBA images: fixed (train over --background) | random (a random colour per ray)",
     cxxopts::value<std::string>())
    ("pixel-jitter", "training rays through a random point of each pixel (evaluation keeps the centres)")
    ("no-pixel-jitter", "training rays through the pixel centres")
    ("supersample", "trace each pixel as S x S rays whose mean is its colour (1-4; 1: one ray per pixel)",
     cxxopts::value<int>())
    ("supersample-after", "one ray per pixel before this training step, S x S from it on",
     cxxopts::value<std::int64_t>())
    ("supersample-jitter", "supersampled training rays through a random point of each sub-pixel cell")
    ("no-supersample-jitter", "supersampled training rays through the sub-pixel cells' centres (as rendering)")
    ("render-supersample", "render a supersampled model as S x S centre rays per pixel (0: as it trains; 1-4)",
     cxxopts::value<int>())
    ("near", "near bound (default: the scene's)", cxxopts::value<float>())
    ("far", "far bound (default: the scene's)", cxxopts::value<float>())
    ("max-test-views", "held-out views loaded (0 = all)", cxxopts::value<int>())
    ("scene-space", "auto (NDC for a forward-facing LLFF / COLMAP capture, contract for a 360-degree "
     "capture without alpha, else world) | world | ndc (near/far become 0/1) | contract (unbounded)",
     cxxopts::value<std::string>())
    ("contract-inner-scale", "contracted space: the inner cube's half width as a multiple of the farthest "
     "training camera's distance from where the cameras look (< 1: the cameras in the contracted shell)",
     cxxopts::value<float>());
  options.add_options("model")
    ("model", "vanilla (the seed's MLP) | hash (multiresolution hash grid + small MLPs)", cxxopts::value<std::string>())
    ("hash-levels", "hash model: resolution levels", cxxopts::value<int>())
    ("hash-table-size", "hash model: log2 of entries per level", cxxopts::value<int>())
    ("hash-finest-resolution", "hash model: cells across the box at the finest level", cxxopts::value<int>())
    ("hash-lr", "hash model: Adam learning rate", cxxopts::value<float>())
    ("hash-sparse-update", "hash model: Adam steps only the table entries each step's gradient touched (lazy Adam)")
    ("no-hash-sparse-update", "hash model: Adam steps every table entry every step")
    ("depth", "hidden layers of the position MLP", cxxopts::value<int>())
    ("width", "width of those layers", cxxopts::value<int>())
    ("skip-layer", "layer after which gamma(x) is concatenated again (-1: none)", cxxopts::value<int>())
    ("no-view-dirs", "no direction branch (one head, like Tiny NeRF)")
    ("view-width", "width of the direction layer", cxxopts::value<int>())
    ("position-levels", "frequencies L of gamma(x)", cxxopts::value<int>())
    ("direction-levels", "frequencies L of gamma(d)", cxxopts::value<int>())
    ("no-include-input", "leave the raw input out of the encodings")
    ("density-activation", "relu | softplus | exp (exp(min(x, 15)))", cxxopts::value<std::string>());
  options.add_options("sampling")
    ("samples", "coarse (stratified) samples per ray", cxxopts::value<int>())
    ("fine-samples", "importance samples per ray", cxxopts::value<int>())
    ("no-hierarchical", "train the coarse network alone")
    ("hierarchical", "train coarse + fine networks")
    ("density-noise", "std of Gaussian noise on raw density while training", cxxopts::value<float>());
  options.add_options("empty-space skipping")
    ("skip-empty", "march an occupancy grid, skip empty space, stop rays early (one network; implies --no-hierarchical)")
    ("no-skip-empty", "dense stratified samples (the seed's sampling)")
    ("occupancy-resolution", "occupancy grid cells per axis", cxxopts::value<int>())
    ("march-samples", "marching step = scene box diagonal / this", cxxopts::value<int>())
    ("march-budget", "marched samples per ray a step allocates", cxxopts::value<int>())
    ("batch-samples", "samples per training step: rays past it sit the epoch out (0: rays x budget)",
     cxxopts::value<int>())
    ("march-refine-after", "from this training step on, march with --march-refined-samples", cxxopts::value<int>())
    ("march-refined-samples", "the finer step: box diagonal / this (0: keep --march-samples)", cxxopts::value<int>())
    ("render-early-termination", "rendering's early termination: drop samples once transmittance < T (0: off; "
     "< 0: as training)", cxxopts::value<float>())
    ("render-march-samples", "rendering's march step: box diagonal / this (0: the training step)",
     cxxopts::value<int>())
    ("early-termination", "stop a ray once transmittance < this (0: off)", cxxopts::value<float>())
    ("occupancy-threshold", "opacity over one step above which a cell is occupied (< 0: by the scene, 0.05 in a "
     "contracted capture, else 0.01)", cxxopts::value<float>())
    ("occupancy-update-interval", "grid update every N steps", cxxopts::value<int>())
    ("occupancy-probe-fraction", "after warm-up an update probes the occupied cells and this fraction of the others",
     cxxopts::value<float>())
    ("occupancy-warmup", "steps during which every cell is probed", cxxopts::value<int>())
    ("occupancy-decay", "each grid update keeps max(this x a cell's density, the new probe)", cxxopts::value<float>())
    ("distortion-weight", "weight of the distortion loss on each ray's weights (mip-NeRF 360; 0: off)",
     cxxopts::value<float>());
  options.add_options("optimisation")
    ("batch-rays", "rays per step", cxxopts::value<int>())
    ("batching", "all (shuffled across images) | image (one image per step)", cxxopts::value<std::string>())
    ("lr", "Adam learning rate at step 0", cxxopts::value<float>())
    ("lr-decay-rate", "lr decays by this factor ...", cxxopts::value<float>())
    ("lr-decay-steps", "... over this many steps", cxxopts::value<float>())
    ("adam-epsilon", "Adam epsilon", cxxopts::value<float>())
    ("steps", "training steps (0: from --epochs)", cxxopts::value<std::int64_t>())
    ("epochs", "passes over all training rays", cxxopts::value<double>())
    ("time-budget", "stop after this many seconds of training", cxxopts::value<double>())
    ("seed", "random seed", cxxopts::value<std::uint32_t>());
  options.add_options("output")
    ("eval-every", "held-out PSNR every N steps (0: off)", cxxopts::value<std::int64_t>())
    ("eval-every-seconds", "... and every this many seconds of training (0: off)", cxxopts::value<double>())
    ("eval-views", "held-out views scored periodically and at the end", cxxopts::value<int>())
    ("eval-pixels", "most pixels a periodic evaluation renders per view (a fixed lattice; 0: whole views)",
     cxxopts::value<int>())
    ("checkpoint-every", "checkpoint every N steps", cxxopts::value<std::int64_t>())
    ("log-every", "metrics row every N steps", cxxopts::value<std::int64_t>());
  // clang-format on
}

void apply_train_config_options(const cxxopts::ParseResult& p, TrainConfig& c) {
  auto set = [&](const char* name, auto& field) {
    if (p.count(name)) field = p[name].as<std::decay_t<decltype(field)>>();
  };
  // --x / --no-x: either sets the field, both together are refused.
  auto set_switch = [&](const std::string& name, bool& field) {
    const bool on = p.count(name) > 0, off = p.count("no-" + name) > 0;
    if (on && off) throw Error("--" + name + " and --no-" + name + " contradict each other");
    if (on || off) field = on;
  };
  set("data", c.data);
  set("downscale", c.downscale);
  set("background", c.background);
  set("train-background", c.train_background);
  set("near", c.near_plane);
  set("far", c.far_plane);
  set("max-test-views", c.max_test_views);
  set("scene-space", c.scene_space);
  set("contract-inner-scale", c.contract_inner_scale);
  set("model", c.model);
  set("hash-levels", c.hash_levels);
  set("hash-table-size", c.hash_log2_table_size);
  set("hash-finest-resolution", c.hash_finest_resolution);
  set("hash-lr", c.hash_learning_rate);
  set_switch("hash-sparse-update", c.hash_sparse_update);
  set("depth", c.depth);
  set("width", c.width);
  set("skip-layer", c.skip_layer);
  if (p.count("no-view-dirs")) c.view_dirs = false;
  set_switch("pixel-jitter", c.pixel_jitter);
  set("supersample", c.supersample);
  set("supersample-after", c.supersample_after);
  set_switch("supersample-jitter", c.supersample_jitter);
  set("render-supersample", c.render_supersample);
  set("render-march-samples", c.render_march_samples);
  set("render-early-termination", c.render_early_termination);
  set("view-width", c.view_width);
  set("position-levels", c.position_levels);
  set("direction-levels", c.direction_levels);
  if (p.count("no-include-input")) c.include_input = false;
  set("density-activation", c.density_activation);
  set("samples", c.coarse_samples);
  set("fine-samples", c.fine_samples);
  if (p.count("no-hierarchical") && p.count("hierarchical"))
    throw Error("--hierarchical and --no-hierarchical contradict each other");
  if (p.count("no-hierarchical")) c.hierarchical = false;
  if (p.count("hierarchical")) c.hierarchical = true;
  set("density-noise", c.density_noise);
  if (p.count("skip-empty") && p.count("no-skip-empty"))
    throw Error("--skip-empty and --no-skip-empty contradict each other");
  if (p.count("skip-empty")) {
    c.skip_empty = true;
    if (!p.count("hierarchical")) c.hierarchical = false;  // skipping trains one network
  }
  if (p.count("no-skip-empty")) c.skip_empty = false;
  set("occupancy-resolution", c.occupancy_resolution);
  set("march-samples", c.march_samples);
  set("march-budget", c.march_budget);
  set("batch-samples", c.batch_samples);
  set("march-refine-after", c.march_refine_after);
  set("march-refined-samples", c.march_refined_samples);
  set("early-termination", c.early_termination);
  set("occupancy-threshold", c.occupancy_threshold);
  set("occupancy-update-interval", c.occupancy_update_interval);
  set("occupancy-probe-fraction", c.occupancy_probe_fraction);
  set("occupancy-warmup", c.occupancy_warmup);
  set("occupancy-decay", c.occupancy_decay);
  set("distortion-weight", c.distortion_weight);
  set("batch-rays", c.batch_rays);
  set("batching", c.batching);
  set("lr", c.learning_rate);
  set("lr-decay-rate", c.lr_decay_rate);
  set("lr-decay-steps", c.lr_decay_steps);
  set("adam-epsilon", c.adam_epsilon);
  set("steps", c.steps);
  set("epochs", c.epochs);
  set("time-budget", c.time_budget);
  set("seed", c.seed);
  set("eval-every", c.eval_every);
  set("eval-every-seconds", c.eval_every_seconds);
  set("eval-views", c.eval_views);
  set("eval-pixels", c.eval_pixels);
  set("checkpoint-every", c.checkpoint_every);
  set("log-every", c.log_every);
  if (p.count("epochs") && !p.count("steps")) c.steps = 0;  // --epochs alone means epochs
}

void add_render_options(cxxopts::Options& options) {
  options.add_options("rendering")("render-supersample",
                                   "S x S centre rays per pixel of a supersampled model (0: as it trained)",
                                   cxxopts::value<int>())(
      "render-march-samples", "march step: box diagonal / this (0: the training step)", cxxopts::value<int>())(
      "render-early-termination", "drop samples once transmittance < T (0: off; the model's setting if absent)",
      cxxopts::value<float>());
}

RenderSettings render_settings(const cxxopts::ParseResult& parsed) {
  RenderSettings settings;
  if (parsed.count("render-supersample")) settings.supersample = parsed["render-supersample"].as<int>();
  if (parsed.count("render-march-samples")) settings.march_samples = parsed["render-march-samples"].as<int>();
  if (parsed.count("render-early-termination")) {
    settings.early_termination = parsed["render-early-termination"].as<float>();
    if (!(settings.early_termination >= 0.0f && settings.early_termination <= 0.5f))
      throw Error("--render-early-termination must be in [0, 0.5]");
  }
  // A negative value would mean "the model's own": refuse it rather than ignore it.
  if (parsed.count("render-supersample") && settings.supersample < 0)
    throw Error("--render-supersample must be in [0, 4]");
  if (parsed.count("render-march-samples") && settings.march_samples < 0)
    throw Error("--render-march-samples must be 0 or in [8, 65536]");
  return settings;
}

std::string resolve_project_path(const std::string& path) {
  namespace fs = std::filesystem;
  if (path.empty() || fs::path(path).is_absolute() || fs::exists(path)) return path;
  const fs::path in_tree = fs::path(NERFCL_SOURCE_DIR) / path;
  return fs::exists(in_tree) ? in_tree.string() : path;
}

std::string fresh_stamped_folder(const std::string& prefix) {
  const std::time_t now = std::time(nullptr);
  char stamp[32];
  std::strftime(stamp, sizeof(stamp), "%Y%m%d-%H%M%S", std::localtime(&now));
  const std::string base = prefix + stamp;
  std::string path = base;
  for (int i = 2; std::filesystem::exists(path); ++i) path = base + "-" + std::to_string(i);
  return path;
}

TrainConfig load_preset(const std::string& name_or_path) {
  namespace fs = std::filesystem;
  std::string path = name_or_path;
  if (!fs::exists(path)) path = resolve_project_path("configs/" + name_or_path + ".json");
  if (!fs::exists(path)) throw Error("no preset or config file '" + name_or_path + "' (see configs/)");
  return TrainConfig::load(path);
}

}  // namespace nerfcl::app

// A trained model on disk: DIR/config.json (the resolved TrainConfig) and DIR/checkpoint.bin (field
// weights, optimiser moments, step, elapsed time). Shared by train --resume, eval and render.
#pragma once

#include <array>
#include <memory>
#include <string>

#include "nerfcl/data/scene.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/config.h"
#include "nerfcl/train/pipeline.h"

namespace nerfcl {

constexpr const char* kCheckpointFile = "checkpoint.bin";
constexpr const char* kConfigFile = "config.json";
constexpr const char* kMetricsFile = "metrics.csv";

struct TrainingProgress {
  std::int64_t step = 0;         // steps completed
  double elapsed_seconds = 0.0;  // training time so far (evaluation excluded)
};

// Arrays are named "<coarse|fine>.<field array>" (e.g. "coarse.parameters", "fine.adam").
Checkpoint make_checkpoint(NerfPipeline& pipeline, const TrainConfig& config, const TrainingProgress& progress,
                           bool with_optimizer);
// Loads weights (and optimiser state when with_optimizer) into the pipeline; throws on a model or
// shape mismatch.
TrainingProgress restore_checkpoint(const Checkpoint& checkpoint, NerfPipeline& pipeline, bool with_optimizer);

// How a config loads its scene (downscale, background) for the given splits.
LoadOptions scene_load_options(const TrainConfig& config, std::vector<std::string> splits);

// Reads DIR/config.json and DIR/checkpoint.bin (clear errors when either is missing or corrupt).
TrainConfig read_model_config(const std::string& model_dir);
Checkpoint read_model_checkpoint(const std::string& model_dir);

// A pipeline rebuilt from a saved model (weights only) for eval and render. capacity_rays of 0 uses
// the training batch size, so rendering never needs more memory than a training step; where the device
// cannot hold that much (DeviceMemoryError), the chunk is halved until it fits.
struct LoadedModel {
  TrainConfig config;
  TrainingProgress progress;
  std::unique_ptr<NerfPipeline> pipeline;
  bool chunk_reduced = false;  // the chunk is smaller than asked, for the device's memory limits
};
// Rendering settings that replace a saved model's own (its config's render_supersample, render_march_samples)
// where >= 0; 0 renders as the model trained. eval, render and view take them as --render-supersample and
// --render-march-samples, to trade a model's render quality for speed or the other way.
struct RenderSettings {
  int supersample = -1;
  int march_samples = -1;
  float early_termination = -1;  // render_early_termination (< 0: the model's)
  // config with these settings in place, validated (throws Error naming the field).
  TrainConfig applied_to(TrainConfig config) const;
};
// render replaces the model's rendering settings (model.config holds them as applied).
LoadedModel load_model(Context& ctx, const std::string& model_dir, const std::array<float, 3>& background,
                       std::size_t capacity_rays = 0, const RenderSettings& render = {});

}  // namespace nerfcl

// Saving and restoring pipeline weights and optimiser state; loading a model folder.
#include "nerfcl/train/model_io.h"

#include <algorithm>
#include <filesystem>
#include <iostream>

namespace nerfcl {
namespace {
constexpr int kFormatVersion = 1;
constexpr const char* kOccupancyArray = "occupancy_grid";  // byte array: OccupancyGrid::serialize()

void save_field(Checkpoint& checkpoint, const std::string& prefix, const RadianceField& field, bool with_optimizer) {
  for (auto& [name, values] : field.state(with_optimizer)) checkpoint.arrays[prefix + "." + name] = std::move(values);
  if (with_optimizer)
    for (const auto& [name, steps] : field.optimizer_steps())
      checkpoint.meta["optimizer_steps"][prefix + "." + name] = steps;
}

void restore_field(const Checkpoint& checkpoint, const std::string& prefix, RadianceField& field, bool with_optimizer) {
  std::map<std::string, std::vector<float>> arrays;
  const std::string head = prefix + ".";
  for (const auto& [name, values] : checkpoint.arrays)
    if (name.compare(0, head.size(), head) == 0) arrays[name.substr(head.size())] = values;
  std::map<std::string, std::uint64_t> steps;
  if (with_optimizer && checkpoint.meta.contains("optimizer_steps"))
    for (const auto& item : checkpoint.meta.at("optimizer_steps").items())
      if (item.key().compare(0, head.size(), head) == 0) steps[item.key().substr(head.size())] = item.value();
  try {
    field.load_state(arrays, steps, with_optimizer);
  } catch (const Error& error) {
    throw Error("checkpoint " + prefix + " network: " + error.what());
  }
}
}  // namespace

Checkpoint make_checkpoint(NerfPipeline& pipeline, const TrainConfig& config, const TrainingProgress& progress,
                           bool with_optimizer) {
  Checkpoint checkpoint;
  checkpoint.meta["format_version"] = kFormatVersion;
  checkpoint.meta["model"] = pipeline.coarse_field().type();
  checkpoint.meta["step"] = progress.step;
  checkpoint.meta["elapsed_seconds"] = progress.elapsed_seconds;
  checkpoint.meta["config"] = config.to_json();
  save_field(checkpoint, "coarse", pipeline.coarse_field(), with_optimizer);
  if (pipeline.fine_field()) save_field(checkpoint, "fine", *pipeline.fine_field(), with_optimizer);
  if (pipeline.march_pass()) checkpoint.bytes[kOccupancyArray] = pipeline.march_pass()->grid().serialize();
  return checkpoint;
}

TrainingProgress restore_checkpoint(const Checkpoint& checkpoint, NerfPipeline& pipeline, bool with_optimizer) {
  try {
    require(checkpoint.meta.value("format_version", 0) == kFormatVersion, "unsupported checkpoint format version");
    const std::string model = checkpoint.meta.value("model", std::string("?"));
    require(model == pipeline.coarse_field().type(),
            "checkpoint holds a '" + model + "' model, the config a '" + pipeline.coarse_field().type() + "' model");
    restore_field(checkpoint, "coarse", pipeline.coarse_field(), with_optimizer);
    if (pipeline.fine_field()) restore_field(checkpoint, "fine", *pipeline.fine_field(), with_optimizer);
    if (pipeline.march_pass()) {
      const auto grid = checkpoint.bytes.find(kOccupancyArray);
      require(grid != checkpoint.bytes.end(), "checkpoint has no occupancy grid, but the config skips empty space");
      pipeline.march_pass()->grid().deserialize(grid->second);
    }
    TrainingProgress progress;
    progress.step = checkpoint.meta.at("step").get<std::int64_t>();
    // The step a model was last trained (and evaluated) at is progress.step - 1: progress counts steps done.
    pipeline.set_step(static_cast<std::uint64_t>(std::max<std::int64_t>(progress.step, 1) - 1));
    progress.elapsed_seconds = checkpoint.meta.at("elapsed_seconds").get<double>();
    return progress;
  } catch (const nlohmann::json::exception& error) {
    throw Error(std::string("checkpoint metadata is incomplete: ") + error.what());
  }
}

LoadOptions scene_load_options(const TrainConfig& config, std::vector<std::string> splits) {
  LoadOptions options;
  options.downscale = config.downscale;
  if (config.background == "white") options.background = std::array<float, 3>{1, 1, 1};
  if (config.background == "black") options.background = std::array<float, 3>{0, 0, 0};
  options.splits = std::move(splits);
  return options;
}

TrainConfig read_model_config(const std::string& model_dir) {
  const std::string path = model_dir + "/" + kConfigFile;
  require(std::filesystem::is_directory(model_dir), "model folder '" + model_dir + "' does not exist");
  require(std::filesystem::exists(path), "model folder '" + model_dir + "' has no " + kConfigFile);
  TrainConfig config = TrainConfig::load(path);
  config.validate();
  return config;
}

Checkpoint read_model_checkpoint(const std::string& model_dir) {
  return load_checkpoint_or_previous(model_dir + "/" + kCheckpointFile, &std::cerr);
}

TrainConfig RenderSettings::applied_to(TrainConfig config) const {
  if (supersample >= 0) config.render_supersample = supersample;
  if (march_samples >= 0) config.render_march_samples = march_samples;
  if (early_termination >= 0) config.render_early_termination = early_termination;
  config.validate();
  return config;
}

LoadedModel load_model(Context& ctx, const std::string& model_dir, const std::array<float, 3>& background,
                       std::size_t capacity_rays, const RenderSettings& render) {
  LoadedModel model;
  model.config = render.applied_to(read_model_config(model_dir));
  const Checkpoint checkpoint = read_model_checkpoint(model_dir);
  require(model.config.near_plane >= 0 && model.config.far_plane > model.config.near_plane,
          "model config in '" + model_dir + "' has no resolved near/far bounds");
  // Rendering works in chunks of the pipeline's capacity: where the device cannot hold the training
  // batch's buffers (a model trained on a bigger device), halve the chunk until they fit.
  std::size_t capacity = capacity_rays > 0 ? capacity_rays : static_cast<std::size_t>(model.config.batch_rays);
  for (;;) {
    try {
      model.pipeline = std::make_unique<NerfPipeline>(ctx, model.config, capacity, background);
      break;
    } catch (const DeviceMemoryError& error) {
      if (capacity == 1)
        throw Error(std::string(error.what()) + ": the model does not fit this device even one ray at a time");
      capacity = (capacity + 1) / 2;
      model.chunk_reduced = true;
    }
  }
  model.progress = restore_checkpoint(checkpoint, *model.pipeline, false);
  return model;
}

}  // namespace nerfcl

// Writing a run's first training steps for an independent re-computation (see step_dump.h).
#include "step_dump.h"

#include <filesystem>
#include <nlohmann/json.hpp>

#include "nerfcl/nn/vanilla_field.h"
#include "nerfcl/train/checkpoint.h"

namespace nerfcl::bench {

namespace {

void write_floats(const std::filesystem::path& path, const std::vector<float>& values) {
  write_file_atomic(path.string(), std::string(reinterpret_cast<const char*>(values.data()), values.size() * 4));
}

std::vector<float> head(std::vector<float> values, std::size_t count) {
  values.resize(count);
  return values;
}

}  // namespace

void dump_training_steps(Context& ctx, NerfPipeline& pipeline, const DeviceSplit& split, BatchSource& batches,
                         TrainStepBuffers& buffers, int steps, const std::string& dir) {
  const TrainConfig& config = pipeline.config();
  require(config.model == "vanilla" && !config.hierarchical && !config.skip_empty,
          "--dump takes a dense single-network vanilla config (e.g. --preset seed-no-hierarchical)");
  auto* field = dynamic_cast<VanillaField*>(&pipeline.coarse_field());
  require(field != nullptr, "--dump: the field is not the vanilla network");
  namespace fs = std::filesystem;
  fs::create_directories(dir);
  const std::size_t rays = batches.batch(), samples = static_cast<std::size_t>(config.coarse_samples);
  nlohmann::json manifest;
  manifest["config"] = config.to_json();
  manifest["rays"] = rays;
  manifest["samples"] = samples;
  manifest["background"] = split.background;
  manifest["parameter_count"] = field->parameter_count();
  const NerfMlp& mlp = field->mlp();
  for (std::size_t k = 0; k < mlp.layers().size(); ++k) {
    const Linear& layer = mlp.layers()[k];
    manifest["layers"].push_back({{"name", mlp.layer_names()[k]},
                                  {"in", layer.input_width()},
                                  {"out", layer.output_width()},
                                  {"weight_offset", layer.weight_offset()},
                                  {"bias_offset", layer.bias_offset()}});
  }
  PassBuffers& pass = pipeline.coarse_pass();
  for (int k = 0; k < steps; ++k) {
    const std::string prefix = "step" + std::to_string(k) + "_";
    write_floats(fs::path(dir) / (prefix + "params.f32"), mlp.download_parameters());
    enqueue_train_step(ctx, pipeline, split, batches, buffers, k, static_cast<std::uint32_t>(config.seed));
    const auto [loss, mse] = pipeline.read_loss();
    manifest["losses"].push_back(loss);
    write_floats(fs::path(dir) / (prefix + "grads.f32"),
                 head(field->mlp().gradients().download(), field->parameter_count()));
    write_floats(fs::path(dir) / (prefix + "origins.f32"), head(pipeline.rays().origins.download(), rays * 3));
    write_floats(fs::path(dir) / (prefix + "directions.f32"), head(pipeline.rays().directions.download(), rays * 3));
    write_floats(fs::path(dir) / (prefix + "t.f32"), head(pass.t.download(), rays * samples));
    write_floats(fs::path(dir) / (prefix + "raw_sigma.f32"), head(pass.raw_sigma.download(), rays * samples));
    write_floats(fs::path(dir) / (prefix + "target.f32"), head(buffers.target.download(), rays * 3));
    write_floats(fs::path(dir) / (prefix + "rgb.f32"), head(pass.composite.rgb.download(), rays * 3));
  }
  write_file_atomic((fs::path(dir) / "manifest.json").string(), manifest.dump(1) + "\n");
}

}  // namespace nerfcl::bench

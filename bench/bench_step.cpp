// bench_step: time of one training step split by phase (sampling, coarse field, composite,
// importance sampling, fine field, loss, backward, optimiser), so the slowest phase is visible.
// Usage: bench_step [--preset cpu|seed|FILE] [--batch-rays N] [--steps N] [--warmup N] [--device SEL] [--json FILE]
#include <cstdio>
#include <cstring>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "nerfcl/cl/gemm_tuning.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/train_step.h"

#ifndef NERFCL_SOURCE_DIR
#define NERFCL_SOURCE_DIR "."
#endif

namespace {
const char* arg_value(int& i, int argc, char** argv) {
  if (i + 1 >= argc) throw nerfcl::Error(std::string("option ") + argv[i] + " needs a value");
  return argv[++i];
}
}  // namespace

int main(int argc, char** argv) {
  try {
    std::string preset = "cpu", device, json_path;
    int steps = 5, warmup = 2, batch_rays = 0;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--preset")
        preset = arg_value(i, argc, argv);
      else if (a == "--batch-rays")
        batch_rays = std::stoi(arg_value(i, argc, argv));
      else if (a == "--steps")
        steps = std::stoi(arg_value(i, argc, argv));
      else if (a == "--warmup")
        warmup = std::stoi(arg_value(i, argc, argv));
      else if (a == "--device")
        device = arg_value(i, argc, argv);
      else if (a == "--json")
        json_path = arg_value(i, argc, argv);
      else
        throw nerfcl::Error("unknown option '" + a + "'");
    }
    if (steps < 1 || warmup < 0) throw nerfcl::Error("--steps must be >= 1 and --warmup >= 0");
    const std::string preset_path = preset.find('/') != std::string::npos || preset.find(".json") != std::string::npos
                                        ? preset
                                        : std::string(NERFCL_SOURCE_DIR) + "/configs/" + preset + ".json";
    nerfcl::TrainConfig config = nerfcl::TrainConfig::load(preset_path);
    if (batch_rays > 0) config.batch_rays = batch_rays;
    if (config.data.rfind('/', 0) != 0) config.data = std::string(NERFCL_SOURCE_DIR) + "/" + config.data;
    nerfcl::Scene scene = nerfcl::load_scene(config.data, nerfcl::scene_load_options(config, {"train"}));
    if (config.near_plane < 0) config.near_plane = scene.near_plane;
    if (config.far_plane < 0) config.far_plane = scene.far_plane;
    if (config.scene_box.empty()) config.scene_box = nerfcl::resolve_scene_box(scene, config.near_plane);
    config.validate();

    auto ctx = nerfcl::Context::open(device);
    const bool tuned = nerfcl::apply_gemm_tuning(*ctx) == nerfcl::GemmTuningStatus::Applied;
    nerfcl::DeviceSplit split(*ctx, scene.train, "train", true);
    nerfcl::NerfPipeline pipeline(*ctx, config, static_cast<std::size_t>(config.batch_rays), scene.background);
    nerfcl::BatchSource batches(*ctx, split, config);
    nerfcl::TrainStepBuffers buffers(*ctx, batches.batch());
    for (int s = 0; s < warmup; ++s) {  // program builds and CLBlast kernel compiles happen here
      nerfcl::enqueue_train_step(*ctx, pipeline, split, batches, buffers, s, config.seed);
      pipeline.read_loss();
    }
    nerfcl::StepProfiler profiler(*ctx);
    pipeline.set_profiler(&profiler);
    profiler.start();
    for (int s = 0; s < steps; ++s) {
      nerfcl::enqueue_train_step(*ctx, pipeline, split, batches, buffers, warmup + s, config.seed);
      pipeline.read_loss();
    }
    const double total = profiler.total_seconds() / steps;
    const double samples =
        double(config.batch_rays) * (config.coarse_samples + (config.hierarchical ? config.samples_per_ray_fine() : 0));
    std::printf("device: %s (%s), CLBlast %s\npreset: %s, %d rays/step, %d+%d samples/ray, %s\n",
                ctx->info().device_name.c_str(), ctx->info().driver_version.c_str(), tuned ? "tuned" : "untuned",
                preset.c_str(), config.batch_rays, config.coarse_samples, config.hierarchical ? config.fine_samples : 0,
                config.hierarchical ? "coarse + fine" : "coarse only");
    std::printf("%-24s %10s %7s\n", "phase", "ms/step", "share");
    nlohmann::json json;
    json["device"] = ctx->info().device_name;
    json["driver"] = ctx->info().driver_version;
    json["preset"] = preset;
    json["batch_rays"] = config.batch_rays;
    json["gemm_tuned"] = tuned;
    for (const std::string& phase : profiler.phases()) {
      const double ms = profiler.seconds(phase) / steps * 1e3;
      std::printf("%-24s %10.2f %6.1f%%\n", phase.c_str(), ms, 100.0 * ms / (total * 1e3));
      json["phases_ms"][phase] = ms;
    }
    std::printf("%-24s %10.2f\n%.0f rays/s, %.0f samples/s\n", "step", total * 1e3, config.batch_rays / total,
                samples / total);
    json["step_ms"] = total * 1e3;
    json["rays_per_second"] = config.batch_rays / total;
    if (!json_path.empty()) nerfcl::write_file_atomic(json_path, json.dump(2) + "\n");
    return 0;
  } catch (const std::exception& error) {
    std::cerr << "bench_step: error: " << error.what() << "\n";
    return 1;
  }
}

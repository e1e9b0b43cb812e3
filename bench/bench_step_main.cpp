// Time of one training step split by phase (sampling, coarse field, composite, importance sampling,
// fine field, loss, backward, optimiser), so the slowest phase is visible; --compare-untuned times
// the same steps with CLBlast's default GEMM parameters and with the tuning `nerfcl tune` saved.
#include "bench_step_main.h"

#include <cstdio>
#include <cxxopts.hpp>
#include <filesystem>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "../src/app/bench_metadata.h"
#include "nerfcl/cl/gemm_tuning.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/scene_scale.h"
#include "nerfcl/train/step_profiler.h"
#include "nerfcl/train/train_step.h"
#include "step_dump.h"
#include "step_roofline.h"

#ifndef NERFCL_SOURCE_DIR
#define NERFCL_SOURCE_DIR "."
#endif

namespace nerfcl::bench {

namespace {

// A path as given when it exists, else inside the source tree (configs/ and data/ from anywhere).
std::string in_project(const std::string& path) {
  namespace fs = std::filesystem;
  if (path.empty() || fs::path(path).is_absolute() || fs::exists(path)) return path;
  const fs::path in_tree = fs::path(NERFCL_SOURCE_DIR) / path;
  return fs::exists(in_tree) ? in_tree.string() : path;
}

// Per-phase milliseconds of one step, averaged over the timed steps, and what the steps rendered.
struct StepTiming {
  std::vector<std::string> phases;  // first-seen order
  std::map<std::string, double> ms;
  double step_ms = 0.0;
  StepCounts counts;  // per-step means

  nlohmann::json to_json() const {
    nlohmann::json json;
    for (const std::string& phase : phases) json["phases_ms"][phase] = ms.at(phase);
    json["step_ms"] = step_ms;
    json["rays_per_second"] = counts.rays / (step_ms * 1e-3);  // rays trained (a sample cap trains fewer)
    json["rays_per_step"] = counts.rays;
    return json;
  }
};

// Everything one step needs, built once; time() runs warm-up steps (program builds, CLBlast kernel
// compiles for the current GEMM parameters) and then the profiled steps.
struct StepBench {
  StepBench(Context& ctx, const Scene& scene, const TrainConfig& config)
      : ctx(ctx),
        config(config),
        split(ctx, scene.train, "train", true, scene.background),
        pipeline(ctx, config, static_cast<std::size_t>(config.batch_rays), scene.background),
        batches(ctx, split, config),
        buffers(ctx, batches.batch()) {}

  StepTiming time(int warmup, int steps) {
    pipeline.set_profiler(nullptr);
    for (int s = 0; s < warmup; ++s) run_step();
    StepProfiler profiler(ctx);
    pipeline.set_profiler(&profiler);
    profiler.start();
    StepTiming timing;
    for (int s = 0; s < steps; ++s) {
      const std::uint64_t probes_before = pipeline.march_pass() ? pipeline.march_pass()->probes() : 0;
      run_step();
      count(timing.counts, probes_before, 1.0 / steps);
    }
    pipeline.set_profiler(nullptr);
    timing.phases = profiler.phases();
    for (const std::string& phase : timing.phases) timing.ms[phase] = profiler.seconds(phase) / steps * 1e3;
    timing.step_ms = profiler.total_seconds() / steps * 1e3;
    return timing;
  }

  void run_step() {
    enqueue_train_step(ctx, pipeline, split, batches, buffers, next_step++, config.seed);
    pipeline.read_loss();
  }

  // Adds weight × this step's rays, samples and grid probes to counts.
  void count(StepCounts& counts, std::uint64_t probes_before, double weight) {
    const MarchPass* march = pipeline.march_pass();
    counts.rays += weight * (march ? double(march->rays_done()) : double(config.batch_rays));
    if (!march) return;
    counts.marched_samples += weight * double(march->marched_samples());
    counts.field_samples += weight * double(march->kept_samples());
    const double probed = double(march->probes() - probes_before);
    counts.probes += weight * probed;
    counts.grid_updates += probed > 0 ? weight : 0.0;
  }

  Context& ctx;
  const TrainConfig& config;
  DeviceSplit split;
  NerfPipeline pipeline;
  BatchSource batches;
  TrainStepBuffers buffers;
  std::int64_t next_step = 0;
};

void print_single(const StepTiming& t) {
  std::printf("%-24s %10s %7s\n", "phase", "ms/step", "share");
  for (const std::string& phase : t.phases)
    std::printf("%-24s %10.2f %6.1f%%\n", phase.c_str(), t.ms.at(phase), 100.0 * t.ms.at(phase) / t.step_ms);
  std::printf("%-24s %10.2f\n", "step", t.step_ms);
}

void print_comparison(const StepTiming& untuned, const StepTiming& tuned) {
  std::printf("%-24s %12s %12s %9s\n", "phase (ms/step)", "untuned", "tuned", "speed-up");
  std::vector<std::string> phases = untuned.phases;
  for (const std::string& phase : tuned.phases)
    if (!untuned.ms.count(phase)) phases.push_back(phase);
  auto ms = [](const StepTiming& t, const std::string& phase) { return t.ms.count(phase) ? t.ms.at(phase) : 0.0; };
  for (const std::string& phase : phases) {
    const double a = ms(untuned, phase), b = ms(tuned, phase);
    std::printf("%-24s %12.2f %12.2f %8.2fx\n", phase.c_str(), a, b, b > 0 ? a / b : 0.0);
  }
  std::printf("%-24s %12.2f %12.2f %8.2fx\n", "step", untuned.step_ms, tuned.step_ms, untuned.step_ms / tuned.step_ms);
}

}  // namespace

int bench_step_main(int argc, char** argv) {
  const std::string program = argc > 0 ? argv[0] : "bench_step";
  try {
    cxxopts::Options options(program,
                             "Time of one training step by phase, each phase's FLOPs and bytes against the "
                             "device's measured limits");
    options.add_options()("preset", "configs/<NAME>.json or a config file",
                          cxxopts::value<std::string>()->default_value("cpu"))(
        "model",
        "time the steps of a trained model instead (its config, weights, Adam state and occupancy grid, from its "
        "step on): a skipping preset's step as it runs after warm-up, its grid mostly empty",
        cxxopts::value<std::string>()->default_value(""))("batch-rays", "rays per step (0: the preset's)",
                                                          cxxopts::value<int>()->default_value("0"))(
        "steps", "timed steps", cxxopts::value<int>()->default_value("5"))("warmup", "untimed steps before them",
                                                                           cxxopts::value<int>()->default_value("2"))(
        "compare-untuned", "time the steps with CLBlast's default GEMM parameters and with the saved tuning")(
        "gemm-engine", "clblast | nerfcl: run every GEMM through that engine (default: the tuning's routing)",
        cxxopts::value<std::string>())("device", "OpenCL device: index or name substring",
                                       cxxopts::value<std::string>()->default_value(""))(
        "json", "also write the results (with device, driver, CLBlast, PoCL, git, date)",
        cxxopts::value<std::string>()->default_value(""))(
        "dump",
        "instead of timing, run the first --steps steps from the initialisation and write their inputs, losses and "
        "gradients (bench/step_dump.h) for bench/torch_first_steps.py",
        cxxopts::value<std::string>()->default_value(""))("h,help", "show this help");
    const cxxopts::ParseResult parsed = options.parse(argc, argv);
    if (parsed.count("help")) {
      std::cout << options.help() << "\n";
      return 0;
    }
    if (!parsed.unmatched().empty()) throw Error("unexpected argument '" + parsed.unmatched().front() + "'");
    std::string preset = parsed["preset"].as<std::string>();
    const std::string model_dir = parsed["model"].as<std::string>(), device = parsed["device"].as<std::string>();
    const std::string json_path = parsed["json"].as<std::string>(), dump_dir = parsed["dump"].as<std::string>();
    const int steps = parsed["steps"].as<int>(), warmup = parsed["warmup"].as<int>();
    const int batch_rays = parsed["batch-rays"].as<int>();
    const bool compare_untuned = parsed.count("compare-untuned") > 0;
    std::optional<GemmEngine> engine;
    if (parsed.count("gemm-engine")) engine = parse_gemm_engine(parsed["gemm-engine"].as<std::string>());
    if (steps < 1 || warmup < 0 || batch_rays < 0)
      throw Error("--steps must be >= 1, --warmup >= 0 and --batch-rays >= 0");
    const std::string preset_path = std::filesystem::exists(preset) ? preset
                                    : preset.find('/') != std::string::npos || preset.find(".json") != std::string::npos
                                        ? in_project(preset)
                                        : in_project("configs/" + preset + ".json");
    if (model_dir.empty() && !std::filesystem::exists(preset_path))
      throw Error("no preset or config file '" + preset + "' (see configs/)");
    TrainConfig config = model_dir.empty() ? TrainConfig::load(preset_path) : read_model_config(model_dir);
    if (!model_dir.empty()) preset = "model " + model_dir;
    if (batch_rays > 0 && !model_dir.empty()) throw Error("--batch-rays: a trained model's batch is part of its state");
    if (batch_rays > 0) config.batch_rays = batch_rays;
    config.data = in_project(config.data);
    Scene scene = load_scene(config.data, scene_load_options(config, {"train"}));
    resolve_config_from_scene(config, scene);  // as train does: a forward-facing scene's step is an NDC step

    auto ctx = Context::open(device);
    const app::BenchMetadata meta = app::bench_metadata(ctx->info());
    const GemmTuningStatus tuning = apply_gemm_tuning(*ctx);
    const bool have_tuning = tuning == GemmTuningStatus::Applied;
    if (engine) set_gemm_routing(*ctx, GemmRouting::all(*engine));
    StepBench bench(*ctx, scene, config);
    if (!dump_dir.empty()) {
      if (!model_dir.empty()) throw Error("--dump starts from the initialisation: give a --preset, not --model");
      dump_training_steps(*ctx, bench.pipeline, bench.split, bench.batches, bench.buffers, steps, dump_dir);
      std::printf("wrote %d steps of %s (%d rays) to %s\n", steps, preset.c_str(), config.batch_rays, dump_dir.c_str());
      return 0;
    }
    if (!model_dir.empty())
      bench.next_step = restore_checkpoint(read_model_checkpoint(model_dir), bench.pipeline, true).step;
    if (config.skip_empty)
      std::printf(
          "device: %s (driver %s, CLBlast %s)\npreset: %s, %s, empty-space skipping (%d^3 grid, "
          "budget %d samples/ray), from step %lld\n",
          meta.device.c_str(), meta.driver.c_str(), meta.clblast.c_str(), preset.c_str(),
          config.batch_description().c_str(), config.occupancy_resolution, config.march_budget,
          static_cast<long long>(bench.next_step));
    else
      std::printf("device: %s (driver %s, CLBlast %s)\npreset: %s, %d rays/step, %d+%d samples/ray, %s\n",
                  meta.device.c_str(), meta.driver.c_str(), meta.clblast.c_str(), preset.c_str(), config.batch_rays,
                  config.coarse_samples, config.hierarchical ? config.fine_samples : 0,
                  config.hierarchical ? "coarse + fine" : "coarse only");

    nlohmann::json json = meta.to_json();
    json["preset"] = preset;
    json["batch_rays"] = config.batch_rays;
    json["coarse_samples"] = config.coarse_samples;
    json["fine_samples"] = config.hierarchical ? config.fine_samples : 0;
    json["steps"] = steps;
    StepTiming last;
    if (compare_untuned) {
      // The untuned steps first: CLBlast rebuilds its GEMM kernels for each parameter set in the
      // warm-up steps, so each measurement excludes those builds.
      restore_default_gemm_parameters(*ctx);
      set_gemm_routing(*ctx, GemmRouting{});  // CLBlast's defaults for every GEMM
      const StepTiming untuned = bench.time(warmup, steps);
      json["runs"].push_back(untuned.to_json());
      json["runs"].back()["gemm"] = "untuned";
      last = untuned;
      if (have_tuning) {
        apply_gemm_tuning(*ctx, nullptr);
        if (engine) set_gemm_routing(*ctx, GemmRouting::all(*engine));
        const StepTiming tuned = bench.time(warmup, steps);
        json["runs"].push_back(tuned.to_json());
        json["runs"].back()["gemm"] = "tuned";
        json["speedup"] = untuned.step_ms / tuned.step_ms;
        print_comparison(untuned, tuned);
        std::printf("tuned GEMMs: %.2fx faster steps (%.0f -> %.0f rays/s)\n", untuned.step_ms / tuned.step_ms,
                    config.batch_rays / (untuned.step_ms * 1e-3), config.batch_rays / (tuned.step_ms * 1e-3));
        last = tuned;
      } else {
        json["speedup"] = nullptr;
        std::printf("CLBlast defaults (no tuning saved for this device: run `nerfcl tune` to compare)\n");
        print_single(untuned);
      }
    } else {
      last = bench.time(warmup, steps);
      // A fresh machine's shipped parameters are neither this device's tuning nor CLBlast's defaults.
      const char* gemm = have_tuning                           ? "tuned"
                         : tuning == GemmTuningStatus::Shipped ? "with nerfcl's shipped parameters"
                                                               : "untuned";
      std::printf("CLBlast %s; engines %s\n", gemm, gemm_routing(*ctx).to_string().c_str());
      json["gemm"] = gemm;
      json["gemm_engines"] = gemm_routing(*ctx).to_string();
      print_single(last);
    }
    const double samples =
        config.skip_empty ? last.counts.field_samples
                          : double(config.batch_rays) *
                                (config.coarse_samples + (config.hierarchical ? config.samples_per_ray_fine() : 0));
    std::printf("%.0f rays/s, %.0f samples/s", last.counts.rays / (last.step_ms * 1e-3),
                samples / (last.step_ms * 1e-3));
    if (config.skip_empty)
      std::printf(" (%.1f marched, %.1f evaluated samples/ray; %.0f grid probes/step)",
                  last.counts.marched_samples / last.counts.rays, last.counts.field_samples / last.counts.rays,
                  last.counts.probes);
    std::printf("\n\n");
    // The roofline of the last configuration timed: each phase's work against the device's limits.
    const DeviceLimits limits = measure_device_limits(*ctx);
    const std::vector<RooflineRow> rows =
        roofline(last.phases, last.ms, phase_work(config, bench.pipeline, last.counts), limits);
    print_roofline(rows, limits, last.step_ms);
    json["roofline"] = roofline_json(rows, limits);
    // Top level: the last configuration timed (the saved tuning where there is one).
    json["gemm_tuned"] = have_tuning && (!compare_untuned || json["runs"].size() == 2);
    json.update(last.to_json());
    if (!json_path.empty()) {
      write_file_atomic(json_path, json.dump(2) + "\n");
      std::printf("wrote %s\n", json_path.c_str());
    }
    return 0;
  } catch (const std::exception& error) {
    std::cerr << program << ": error: " << error.what() << "\n";
    return 1;
  }
}

}  // namespace nerfcl::bench

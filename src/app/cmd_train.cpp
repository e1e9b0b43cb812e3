// nerfcl train: trains a model on a scene (default: the bundled lego with the CPU preset).
#include <chrono>
#include <csignal>
#include <ctime>
#include <cxxopts.hpp>
#include <filesystem>
#include <iostream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/trainer.h"
#include "session.h"
#include "train_options.h"

namespace {

std::string fresh_run_folder() { return nerfcl::app::fresh_stamped_folder("runs/"); }

int run_train(int argc, char** argv) {
  // The default preset is the fastest measured way to a good model on a CPU (README: "Measured").
  cxxopts::Options options(argv[0], "Train a NeRF on a scene (the seed's coarse + fine networks, or the hash grid)");
  options.add_options()("h,help", "show this help")(
      "preset",
      "configs/<NAME>.json to start from: cpu-hash-skip (default), cpu-hash, cpu-skip, cpu, seed, "
      "seed-no-hierarchical",
      cxxopts::value<std::string>()->default_value("cpu-hash-skip"))("config", "JSON config applied over the preset",
                                                                     cxxopts::value<std::string>())(
      "out", "model folder to write (default: a fresh runs/<date-time>)", cxxopts::value<std::string>())(
      "resume",
      "continue the model in --out from its last checkpoint: the same run (with --steps/--time-budget it is "
      "extended; for a step-counted run the final weights equal an uninterrupted run's)")(
      "resume-override", "with --resume: accept options that change the result (learning rate, batch, model ...)")(
      "device", "OpenCL device: index or name substring (see `nerfcl devices`)", cxxopts::value<std::string>())(
      "no-progress", "plain log lines even on a terminal");
  nerfcl::app::add_train_config_options(options);
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;

  nerfcl::TrainOptions train_options;
  train_options.resume = parsed.count("resume") > 0;
  train_options.resume_override = parsed.count("resume-override") > 0;
  if (train_options.resume_override && !train_options.resume)
    throw nerfcl::Error("--resume-override goes with --resume");
  train_options.progress_bar = parsed.count("no-progress") == 0;
  if (train_options.resume && !parsed.count("out"))
    throw nerfcl::Error("--resume needs --out DIR (the model to continue)");
  train_options.out_dir = parsed.count("out") ? parsed["out"].as<std::string>() : fresh_run_folder();

  nerfcl::TrainConfig config;
  if (train_options.resume) {
    config = nerfcl::read_model_config(train_options.out_dir);
  } else {
    config = nerfcl::app::load_preset(parsed["preset"].as<std::string>());
    if (parsed.count("config")) config = nerfcl::TrainConfig::load(parsed["config"].as<std::string>(), config);
  }
  nerfcl::app::apply_train_config_options(parsed, config);
  if (parsed.count("device")) config.device = parsed["device"].as<std::string>();
  config.data = nerfcl::app::resolve_project_path(config.data);
  config.validate();

  auto ctx = nerfcl::app::open_device(config.device);
  std::cerr << "training '" << config.data << "' into " << train_options.out_dir << " (" << config.model << ", ";
  if (config.skip_empty)
    std::cerr << "empty-space skipping: " << config.occupancy_resolution << "^3 grid, step = box diagonal / "
              << config.march_samples << ", budget " << config.march_budget << " samples/ray, ";
  else
    std::cerr << (config.hierarchical ? "coarse + fine, " : "coarse only, ") << config.coarse_samples
              << (config.hierarchical ? "+" + std::to_string(config.fine_samples) : std::string()) << " samples/ray, ";
  std::cerr << config.batch_rays << " rays/step)\n";
  const nerfcl::TrainResult result = nerfcl::train(*ctx, config, train_options);
  std::cerr << result.message << "\n";
  switch (result.status) {
    case nerfcl::TrainStatus::Finished:
      std::cout << "model: " << train_options.out_dir << "\n";
      return 0;
    case nerfcl::TrainStatus::Interrupted:
      return 128 + (result.stop_signal > 0 ? result.stop_signal : SIGINT);  // 130 SIGINT, 143 SIGTERM
    case nerfcl::TrainStatus::NonFinite:
      return 3;
  }
  return 1;
}

const nerfcl::app::CommandRegistrar registrar("train", "train a model on a scene", run_train);
}  // namespace

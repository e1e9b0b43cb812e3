// nerfcl train: trains a model on a scene (default: the bundled lego with the CPU preset).
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <ctime>
#include <cxxopts.hpp>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/train/model_io.h"
#include "nerfcl/train/trainer.h"
#include "nerfcl/util/test_hooks.h"
#include "session.h"
#include "train_options.h"

namespace {

std::string fresh_run_folder() { return nerfcl::app::fresh_stamped_folder("runs/"); }

// What `bench scale` reads back: the run's pace and what its ranks spent keeping in step.
nlohmann::json run_stats_json(const nerfcl::TrainResult& result, const nerfcl::TrainConfig& config) {
  return {{"steps", result.steps},
          {"seconds", result.elapsed_seconds},
          {"steps_per_second", result.elapsed_seconds > 0 ? double(result.steps) / result.elapsed_seconds : 0.0},
          {"ranks", result.ranks},
          {"batch_rays", config.batch_rays},
          {"sync_seconds", result.sync_seconds},
          {"wait_seconds", result.wait_seconds},
          {"sync_share", result.elapsed_seconds > 0 ? result.sync_seconds / result.elapsed_seconds : 0.0},
          {"gradient_bytes_per_step", result.gradient_bytes_per_step},
          {"batch_weights", result.batch_weights},
          {"replica_repairs", result.replica_repairs},
          {"test_psnr", std::isfinite(result.test_psnr) ? result.test_psnr : -1.0}};
}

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
      "device",
      "OpenCL device: index or name substring (see `nerfcl devices`); under mpirun a comma-separated list, one "
      "per rank",
      cxxopts::value<std::string>())("no-progress", "plain log lines even on a terminal")(
      "balance-speed",
      "under mpirun: split each batch by the ranks' measured speed (devices of different speed), not equally")(
      "replica-check-every", "under mpirun: compare the ranks' weights every N steps too (debug; 0 = at checkpoints)",
      cxxopts::value<long long>()->default_value("0"))(
      "run-stats", "write this run's steps, times and data-parallel costs as JSON to FILE (benchmarks)",
      cxxopts::value<std::string>());
  nerfcl::app::add_train_config_options(options);
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;

  nerfcl::TrainOptions train_options;
  // Test hooks (nerfcl/util/test_hooks.h), checked before anything is written: a replica made to drift
  // before a step; a kill inside a checkpoint save (read again by each save).
  train_options.inject_drift_at = nerfcl::drift_step_from_environment();
  (void)nerfcl::fault_injection_from_environment();
  train_options.resume = parsed.count("resume") > 0;
  train_options.resume_override = parsed.count("resume-override") > 0;
  if (train_options.resume_override && !train_options.resume)
    throw nerfcl::Error("--resume-override goes with --resume");
  train_options.progress_bar = parsed.count("no-progress") == 0;
  if (train_options.resume && !parsed.count("out"))
    throw nerfcl::Error("--resume needs --out DIR (the model to continue)");
  nerfcl::Communicator& ranks = nerfcl::app::process_ranks();
  train_options.out_dir = parsed.count("out") ? parsed["out"].as<std::string>() : fresh_run_folder();
  if (!parsed.count("out") && ranks.size() > 1) {  // the folder rank 0 picked, on every rank
    std::vector<std::uint8_t> name(train_options.out_dir.begin(), train_options.out_dir.end());
    ranks.broadcast(name, 0);
    train_options.out_dir.assign(name.begin(), name.end());
  }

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

  train_options.comm = &ranks;
  train_options.balance_by_speed = parsed.count("balance-speed") > 0;
  train_options.replica_check_every = parsed["replica-check-every"].as<long long>();
  if (train_options.replica_check_every < 0) throw nerfcl::Error("--replica-check-every must be >= 0");
  auto ctx = nerfcl::app::open_rank_device(config.device, ranks);
  // Rank 0 alone speaks for the run (every rank returns the same exit code).
  std::ostringstream head;
  std::ostream& say = ranks.writer() ? std::cerr : head;
  if (ranks.size() > 1) say << "data-parallel: " << ranks.size() << " ranks (" << ranks.describe() << ")\n";
  // The start line, once the trainer has resolved the config from the scene (its scale, space and box).
  train_options.on_start = [&](const std::string& settings) {
    say << "training '" << config.data << "' into " << train_options.out_dir << " (" << settings << ")\n";
  };
  const nerfcl::TrainResult result = nerfcl::train(*ctx, config, train_options);
  say << result.message << "\n";
  if (parsed.count("run-stats") && ranks.writer())
    nerfcl::write_file_atomic(parsed["run-stats"].as<std::string>(), run_stats_json(result, config).dump(2) + "\n");
  switch (result.status) {
    case nerfcl::TrainStatus::Finished:
      if (ranks.writer()) std::cout << "model: " << train_options.out_dir << "\n";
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

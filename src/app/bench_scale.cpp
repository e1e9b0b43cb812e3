// nerfcl bench scale: steps per second of data-parallel training for 1, 2, ... ranks (mpirun), for the
// seed's 8×256 network and the hash model, with the share of each step spent keeping the ranks in step
// (gradient sums with their host staging, ray totals, occupancy-probe sharing) and the gradient bytes
// each rank sends; then what a bandwidth model predicts for N devices.
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <cxxopts.hpp>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bench_registry.h"
#include "command_line.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/util/error.h"
#include "nerfcl/util/parse_number.h"
#include "quality_study.h"
#include "train_options.h"

#ifndef NERFCL_MPIRUN
#define NERFCL_MPIRUN "mpirun"
#endif

namespace {
namespace fs = std::filesystem;

// The workloads: the seed's network at a batch this CPU steps through in seconds, and the default
// preset (hash grid + skipping) at its own batch.
struct Workload {
  std::string name, args;
  int steps;
};
const std::vector<Workload> kWorkloads = {
    {"seed", "--preset seed --batch-rays 256", 6},
    {"hash", "--preset cpu-hash-skip", 120},
};

std::string self_path() {
  std::error_code error;
  const fs::path exe = fs::read_symlink("/proc/self/exe", error);
  return error ? std::string("nerfcl") : exe.string();
}

// Runs one training and returns its --run-stats JSON.
nlohmann::json run_one(const Workload& w, int ranks, int steps, const fs::path& dir, const std::string& extra) {
  const fs::path out = dir / (w.name + "_" + std::to_string(ranks));
  fs::remove_all(out);
  const fs::path stats = dir / (w.name + "_" + std::to_string(ranks) + ".json");
  std::string launch = "'" + self_path() + "'";
  if (ranks > 1)
    launch = std::string("OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 ") + NERFCL_MPIRUN +
             " --oversubscribe --bind-to none -np " + std::to_string(ranks) + " " + launch;
  const std::string command = launch + " train " + w.args + " --steps " + std::to_string(steps) +
                              " --time-budget 0 --eval-views 0 --eval-every 0 --eval-every-seconds 0 "
                              "--checkpoint-every 1000000 --no-progress " +
                              extra + " --out '" + out.string() + "' --run-stats '" + stats.string() + "' > '" +
                              out.string() + ".log' 2>&1";
  std::cerr << "  " << w.name << ", " << ranks << " rank(s): " << steps << " steps ...\n";
  if (std::system(command.c_str()) != 0)
    throw nerfcl::Error("bench scale: the run failed (" + command + "); see " + out.string() + ".log");
  std::ifstream in(stats);
  return nlohmann::json::parse(in);
}

int run_bench_scale(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Data-parallel scaling: steps/s for each rank count (mpirun on this machine's OpenCL "
                           "devices), the share of a step spent in collectives and staging, gradient bytes");
  options.add_options()("ranks", "comma-separated rank counts", cxxopts::value<std::string>()->default_value("1,2"))(
      "workloads", "comma-separated: seed (8x256, 256 rays), hash (the default preset)",
      cxxopts::value<std::string>()->default_value("seed,hash"))("steps-factor", "multiply every workload's step count",
                                                                 cxxopts::value<double>()->default_value("1"))(
      "train-args", "extra `nerfcl train` options for every run (e.g. --device 0,1)",
      cxxopts::value<std::string>()->default_value(""))(
      "out", "folder for the runs and scale.json (default: a fresh runs/scale-<date-time>)",
      cxxopts::value<std::string>())("h,help", "show this help");
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  std::vector<int> rank_counts;
  for (const std::string& r : nerfcl::app::split_list(parsed["ranks"].as<std::string>(), "--ranks")) {
    rank_counts.push_back(static_cast<int>(nerfcl::parse_integer_in(r, 1, 64, "--ranks (a rank count)")));
  }
  std::vector<Workload> workloads;
  for (const std::string& name : nerfcl::app::split_list(parsed["workloads"].as<std::string>(), "--workloads")) {
    auto it = std::find_if(kWorkloads.begin(), kWorkloads.end(), [&](const Workload& w) { return w.name == name; });
    nerfcl::require(it != kWorkloads.end(), "--workloads: unknown workload '" + name + "' (seed, hash)");
    workloads.push_back(*it);
  }
  const double factor = parsed["steps-factor"].as<double>();
  nerfcl::require(factor > 0 && factor < 1e4, "--steps-factor must be positive");
  const fs::path dir = parsed.count("out") ? fs::path(parsed["out"].as<std::string>())
                                           : fs::path(nerfcl::app::fresh_stamped_folder("runs/scale-"));
  fs::create_directories(dir);

  nlohmann::json rows = nlohmann::json::array();
  std::ostringstream table;
  table << "| workload | ranks | steps/s | speed-up | ms/step | moving gradients ms/step | waiting for the slowest "
           "rank ms/step | moving share | gradient MB sent/step |\n"
        << "|---|---|---|---|---|---|---|---|---|\n";
  for (const Workload& w : workloads) {
    double single = 0;
    for (int ranks : rank_counts) {
      const int steps = std::max(2, static_cast<int>(w.steps * factor));
      nlohmann::json s = run_one(w, ranks, steps, dir, parsed["train-args"].as<std::string>());
      const double rate = s.at("steps_per_second").get<double>();
      if (ranks == 1 || single == 0) single = rate / ranks;  // per-rank baseline when 1 is not measured
      const double per_step = 1e3 / rate, n = std::max(1.0, s.at("steps").get<double>());
      // Collective time = waiting (the first, one-number collective of each sum: the slowest rank's
      // backward) + moving (host staging, the rank-ordered allreduce, ray totals, probe sharing).
      const double wait_ms = 1e3 * s.at("wait_seconds").get<double>() / n;
      const double move_ms = 1e3 * s.at("sync_seconds").get<double>() / n - wait_ms;
      const double mb = s.at("gradient_bytes_per_step").get<double>() / 1e6;
      char line[256];
      std::snprintf(line, sizeof(line), "| %s | %d | %.3f | %.2fx | %.1f | %.2f | %.2f | %.1f%% | %.2f |\n",
                    w.name.c_str(), ranks, rate, rate / single, per_step, move_ms, wait_ms, 100.0 * move_ms / per_step,
                    mb);
      table << line;
      s["workload"] = w.name;
      s["speedup"] = rate / single;
      s["moving_ms_per_step"] = move_ms;
      s["waiting_ms_per_step"] = wait_ms;
      rows.push_back(s);
    }
  }
  std::cout << table.str();
  nlohmann::json report{{"rows", rows}, {"train_args", parsed["train-args"].as<std::string>()}};
  nerfcl::write_file_atomic((dir / "scale.json").string(), report.dump(2) + "\n");
  std::cout << "wrote " << (dir / "scale.json").string() << "\n";
  return 0;
}

const nerfcl::app::BenchRegistrar scale_bench("scale", "data-parallel steps/s over 1, 2, ... MPI ranks",
                                              run_bench_scale);

}  // namespace

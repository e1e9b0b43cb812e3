// nerfcl bench all: one command for a device's row of the cross-vendor table. For each selected device
// it runs, in this process, `bench gemm`, `bench kernels`, `bench step` (the default preset) and a short
// `bench quality` run (the default preset on the lego), tuning first with `nerfcl tune` when --tune is
// given and the device has no tuning record, and writes DIR/<device>.json: the metadata block and each
// benchmark's own JSON. `nerfcl bench merge FILE... [--out TABLE.md]` turns such files (from any
// machines) into the README's cross-vendor table.
#include <cmath>
#include <cstdio>
#include <cxxopts.hpp>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "bench_metadata.h"
#include "bench_registry.h"
#include "command.h"
#include "command_line.h"
#include "nerfcl/cl/gemm_tuning.h"
#include "nerfcl/train/checkpoint.h"

namespace {
namespace fs = std::filesystem;

// Runs a registered benchmark (or command) with argv = {name, args...}; its exit code.
int run_in_process(const nerfcl::app::BenchFn& run, const std::string& name, const std::vector<std::string>& args) {
  std::vector<std::string> words = {name};
  words.insert(words.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  return run(static_cast<int>(words.size()), argv.data());
}

nlohmann::json read_json(const fs::path& path) {
  std::ifstream file(path);
  if (!file) throw nerfcl::Error("benchmark result '" + path.string() + "' was not written");
  return nlohmann::json::parse(file);
}

// A file name from a device name: letters, digits and '-' kept, everything else '_'.
std::string file_stem(const std::string& device) {
  std::string stem;
  for (char c : device) stem += std::isalnum(static_cast<unsigned char>(c)) || c == '-' ? c : '_';
  return stem.empty() ? "device" : stem;
}

int run_bench_all(int argc, char** argv) {
  cxxopts::Options options(argv[0], "every benchmark for one row per device of the cross-vendor table");
  options.add_options()("device", "device index or name substring (default: every device)",
                        cxxopts::value<std::string>())("json-dir", "folder for the per-device files",
                                                       cxxopts::value<std::string>()->default_value("runs/bench-all"))(
      "tune", "run `nerfcl tune` first on a device without a tuning record (~3 minutes on a CPU)")(
      "quality-seconds", "training budget of the quality run", cxxopts::value<double>()->default_value("60"))(
      "h,help", "show this help");
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  const double quality_seconds = parsed["quality-seconds"].as<double>();
  nerfcl::require(quality_seconds > 0, "--quality-seconds must be positive");
  const fs::path dir(parsed["json-dir"].as<std::string>());
  fs::create_directories(dir);

  std::vector<nerfcl::DeviceInfo> devices;
  if (parsed.count("device"))
    devices.push_back(nerfcl::select_device(parsed["device"].as<std::string>()));
  else
    devices = nerfcl::list_devices();
  auto& benches = nerfcl::app::bench_table();
  int failures = 0;
  for (const nerfcl::DeviceInfo& device : devices) {
    const std::string index = std::to_string(device.index);
    std::printf("== device %s: %s (%s)\n", index.c_str(), device.device_name.c_str(), device.platform_name.c_str());
    std::fflush(stdout);
    const fs::path scratch = dir / (file_stem(device.device_name) + ".parts");
    fs::create_directories(scratch);
    nlohmann::json result = nerfcl::app::bench_metadata(device).to_json();
    result["platform"] = device.platform_name;
    result["type"] = device.type_name();
    result["compute_units"] = device.compute_units;
    result["global_memory_mib"] = device.global_memory >> 20;
    if (parsed.count("tune")) {
      auto ctx = nerfcl::Context::open(index);
      if (nerfcl::apply_gemm_tuning(*ctx) != nerfcl::GemmTuningStatus::Applied) {
        const int status =
            run_in_process(nerfcl::app::command_table().at("tune").run, "nerfcl tune", {"--device", index});
        result["tuned_here"] = status == 0;
      }
    }
    const std::vector<std::pair<std::string, std::vector<std::string>>> steps = {
        {"gemm", {"--device", index, "--json", (scratch / "gemm.json").string()}},
        {"kernels", {"--device", index, "--json", (scratch / "kernels.json").string()}},
        {"step", {"--preset", "cpu-hash-skip", "--device", index, "--json", (scratch / "step.json").string()}},
        {"quality",
         {"--configs", "cpu-hash-skip", "--budgets", std::to_string(quality_seconds), "--device", index, "--out",
          (scratch / "quality").string()}}};
    for (const auto& [name, args] : steps) {
      std::printf("-- bench %s\n", name.c_str());
      std::fflush(stdout);
      const int status = run_in_process(benches.at(name).run, "nerfcl bench " + name, args);
      if (status != 0) {
        std::fprintf(stderr, "bench all: `bench %s` failed on device %s (exit %d)\n", name.c_str(), index.c_str(),
                     status);
        result[name] = {{"failed", status}};
        ++failures;
        continue;
      }
      result[name] = read_json(name == "quality" ? scratch / "quality" / "quality.json" : scratch / (name + ".json"));
    }
    const fs::path file = dir / (file_stem(device.device_name) + ".json");
    nerfcl::write_file_atomic(file.string(), result.dump(2) + "\n");
    std::printf("wrote %s\n", file.string().c_str());
  }
  return failures == 0 ? 0 : 1;
}

// Step-weighted GEMM rate of a `bench gemm` result: Σ count·flops / Σ count·time over its shapes
// (tuned rows where there are), and the same for its OpenBLAS column.
std::pair<double, double> weighted_gemm(const nlohmann::json& gemm) {
  double flops = 0, ours = 0, blas = 0;
  bool any_tuned = false;
  for (const auto& row : gemm.value("rows", nlohmann::json::array()))
    any_tuned = any_tuned || row.value("tuned", false);
  for (const auto& row : gemm.value("rows", nlohmann::json::array())) {
    if (row.value("tuned", false) != any_tuned) continue;
    const double f = 2.0 * row.value("m", 0.0) * row.value("n", 0.0) * row.value("k", 0.0) * row.value("count", 1.0);
    flops += f;
    ours += f / (row.value("gflops", 0.0) * 1e9);
    if (row.contains("openblas_gflops") && row["openblas_gflops"].is_number())
      blas += f / (row["openblas_gflops"].get<double>() * 1e9);
  }
  return {ours > 0 ? flops / ours * 1e-9 : NAN, blas > 0 ? flops / blas * 1e-9 : NAN};
}

std::string number(double v, int digits) {
  if (!std::isfinite(v)) return "-";
  char text[32];
  std::snprintf(text, sizeof(text), "%.*f", digits, v);
  return text;
}

// The benchmark bundle's runs (bench/bundle/run.sh) in a file: "main_job", each budget's held-out PSNR over
// every test view (`nerfcl eval`'s mean; "-" where a run failed), and "seed", milliseconds per training step.
std::string main_job_column(const nlohmann::json& r) {
  std::string text;
  for (const auto& job : r.value("main_job", nlohmann::json::array())) {
    const nlohmann::json eval = job.value("eval", nlohmann::json::object());
    const double psnr = eval.is_object() && eval.contains("psnr_mean") && eval["psnr_mean"].is_number()
                            ? eval["psnr_mean"].get<double>()
                            : NAN;
    text += (text.empty() ? "" : " · ") + number(psnr, 2) + " (" + number(job.value("budget_s", NAN), 0) + " s)";
  }
  return text.empty() ? "-" : text;
}

std::string seed_column(const nlohmann::json& r) {
  const nlohmann::json seed = r.value("seed", nlohmann::json::object());
  const nlohmann::json run = seed.value("run", nlohmann::json::object());
  if (!run.is_object() || run.value("steps", 0.0) <= 0) return "-";
  return number(1000.0 * run.value("seconds", NAN) / run.value("steps", 0.0), 0) + " (" +
         number(run.value("steps", 0.0), 0) + " steps)";
}

int run_bench_merge(int argc, char** argv) {
  cxxopts::Options options(argv[0], "merge `bench all` files into the cross-vendor markdown table");
  options.add_options()("out", "write the table to FILE (default: print it)", cxxopts::value<std::string>())(
      "files", "bench all JSON files", cxxopts::value<std::vector<std::string>>())("h,help", "show this help");
  options.parse_positional({"files"});
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, argc, argv);
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  nerfcl::require(parsed.count("files") > 0, "bench merge needs at least one `bench all` JSON file");
  std::ostringstream table;
  table << "| device | driver | CLBlast | SGEMM 2048³ GFLOP/s | copy GB/s | step-weighted GEMM GFLOP/s (OpenBLAS) "
           "| default step ms (fresh) | rays/s | held-out PSNR (budget) | git, date | main job PSNR, all test views "
           "(budget) | seed ms/step |\n";
  table << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const std::string& name : parsed["files"].as<std::vector<std::string>>()) {
    const nlohmann::json r = read_json(name);
    const nlohmann::json step = r.value("step", nlohmann::json::object());
    const nlohmann::json roof = step.value("roofline", nlohmann::json::object());
    const auto [ours, blas] = weighted_gemm(r.value("gemm", nlohmann::json::object()));
    std::string quality = "-";
    for (const auto& row : r.value("quality", nlohmann::json::object()).value("rows", nlohmann::json::array()))
      quality = number(row.value("psnr_db", NAN), 2) + " (" + number(row.value("budget_s", NAN), 0) + " s)";
    table << "| " << r.value("device", "?") << " | " << r.value("driver", "?") << " | " << r.value("clblast", "?")
          << " | " << number(roof.value("gemm_gflops", NAN), 1) << " | " << number(roof.value("bandwidth_gbs", NAN), 1)
          << " | " << number(ours, 1) << " (" << number(blas, 1) << ") | " << number(step.value("step_ms", NAN), 1)
          << " | " << number(step.value("rays_per_second", NAN), 0) << " | " << quality << " | "
          << r.value("git_revision", "?") << ", " << r.value("date", "?").substr(0, 10) << " | " << main_job_column(r)
          << " | " << seed_column(r) << " |\n";
  }
  if (parsed.count("out")) {
    nerfcl::write_file_atomic(parsed["out"].as<std::string>(), table.str());
    std::printf("wrote %s\n", parsed["out"].as<std::string>().c_str());
  } else {
    std::cout << table.str();
  }
  return 0;
}

const nerfcl::app::BenchRegistrar all_bench("all", "every benchmark, one JSON file per device (bench merge: the table)",
                                            run_bench_all);
const nerfcl::app::BenchRegistrar merge_bench("merge", "the cross-vendor table from `bench all` files",
                                              run_bench_merge);
}  // namespace

// nerfcl tune: searches CLBlast's GEMM parameters for one device, picks CLBlast or nerfcl's CPU kernel for
// each product, and saves both in the per-device cache every nerfcl command applies (apply_gemm_tuning);
// --show and --reset manage the cache.
#include <unistd.h>

#include <cstdio>
#include <cxxopts.hpp>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "command.h"
#include "command_line.h"
#include "nerfcl/cl/gemm_tuning.h"
#include "nerfcl/util/error.h"

namespace {

// A progress bar on a terminal (redrawn in place under the log lines), plain lines otherwise.
class ProgressPrinter {
 public:
  ProgressPrinter() : tty_(isatty(STDERR_FILENO) != 0) {}
  ~ProgressPrinter() {
    if (tty_ && drawn_) std::cerr << "\r\033[K" << std::flush;
  }
  void operator()(const nerfcl::GemmTuneProgress& p) {
    std::ostringstream head;
    head << "[" << std::setw(11) << std::left << p.stage << std::right << " " << std::setw(2) << p.done << "/"
         << std::setw(2) << std::left << p.total << std::right << " " << std::setw(4) << static_cast<int>(p.elapsed_s)
         << "s]";
    if (!tty_) {
      std::cerr << head.str() << " " << p.message << "\n";
      return;
    }
    const double fraction = p.limit_s > 0 ? std::min(1.0, p.elapsed_s / p.limit_s) : 0.0;
    const int width = 30, filled = static_cast<int>(fraction * width);
    std::ostringstream bar;
    bar << "[" << std::string(filled, '#') << std::string(width - filled, '.') << "] " << static_cast<int>(p.elapsed_s)
        << "/" << static_cast<int>(p.limit_s) << " s  " << p.stage << " " << p.done << "/" << p.total << "  best "
        << std::fixed << std::setprecision(1) << p.best_gflops << " GFLOP/s";
    std::cerr << "\r\033[K" << head.str() << " " << p.message << "\n" << bar.str() << std::flush;
    drawn_ = true;
  }

 private:
  bool tty_;
  bool drawn_ = false;
};

void print_record(std::ostream& out, const nerfcl::GemmTuning& t) {
  out << "device:     " << t.device_key << "\n"
      << "tuned:      " << t.date << " with CLBlast " << t.clblast_version << ", " << t.rows << " rows, " << std::fixed
      << std::setprecision(0) << t.tuning_seconds << " s, " << t.candidates << " candidates (" << t.rejected
      << " rejected)\n"
      << std::setprecision(1) << "GEMMs of one training step: " << t.gflops_before << " -> " << t.gflops_after
      << " GFLOP/s (wall clock)";
  if (t.cost_gflops_after > 0 && t.cost_gflops_after != t.gflops_after)
    out << "; from CPU time (idle-machine estimate): " << t.cost_gflops_before << " -> " << t.cost_gflops_after;
  out << "\n";
  if (t.parameters.empty()) out << "parameters: CLBlast's defaults were best\n";
  out << "  engines      " << t.routing.to_string() << "\n";
  for (const auto& [kernel, values] : t.parameters)
    out << "  " << std::left << std::setw(13) << kernel << std::right << nerfcl::format_parameters(values) << "\n";
  if (t.shapes.empty()) return;
  const bool costs = t.cost_gflops_after > 0 && t.cost_gflops_after != t.gflops_after;
  out << "  " << std::left << std::setw(32) << "shape" << std::right << std::setw(6) << "calls" << std::setw(10)
      << "before" << std::setw(10) << "after" << (costs ? "  (CPU time:    before     after)" : "") << "  GFLOP/s\n";
  auto rate = [](double flops, double seconds) { return seconds > 0 ? flops / seconds * 1e-9 : 0.0; };
  for (const nerfcl::GemmShapeTiming& s : t.shapes) {
    const double f = s.shape.shape.flops();
    out << "  " << std::left << std::setw(32) << s.shape.shape.to_string() << std::right << std::setw(6)
        << s.shape.count << std::setw(10) << rate(f, s.seconds_before) << std::setw(10) << rate(f, s.seconds_after);
    if (costs) out << std::setw(22) << rate(f, s.cost_before) << std::setw(10) << rate(f, s.cost_after);
    out << "\n";
  }
}

int run_tune(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Tune CLBlast's GEMM kernels for one OpenCL device, weigh nerfcl's own GEMM kernel against "
                           "them, and save the result per device");
  options.add_options()("device", "OpenCL device (index or name substring)",
                        cxxopts::value<std::string>()->default_value(""))(
      "rows", "rows of the network's GEMMs to tune for (rays·samples)",
      cxxopts::value<std::size_t>()->default_value("65536"))("time-limit", "stop starting new candidates after SECONDS",
                                                             cxxopts::value<double>()->default_value("300"))(
      "show", "print the saved tuning of the device and the parameters CLBlast uses")(
      "reset", "delete the saved tuning of the device (CLBlast's defaults return)")("h,help", "show this help");
  const auto parsed_or_help = nerfcl::app::parse_command_line(
      options, argc, argv,
      std::string("The tuning is saved in ") + nerfcl::gemm_tuning_path() + "\n($" + nerfcl::kTuningFileEnvVar +
          " overrides; else $XDG_CACHE_HOME/nerfcl or ~/.cache/nerfcl)\n");
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  const std::string path = nerfcl::gemm_tuning_path();
  auto ctx = nerfcl::Context::open(parsed["device"].as<std::string>());
  const nerfcl::DeviceInfo& info = ctx->info();

  if (parsed.count("reset")) {
    const bool removed = nerfcl::remove_gemm_tuning(info.cache_key(), path);
    std::cout << (removed ? "removed the GEMM tuning of " : "no GEMM tuning saved for ") << info.device_name << " in "
              << path << "\n";
    if (!parsed.count("show")) return 0;
  }
  if (parsed.count("show")) {
    std::cout << "tuning file: " << path << "\n";
    const nerfcl::GemmTuningStatus status = nerfcl::apply_gemm_tuning(*ctx, &std::cout);
    if (status == nerfcl::GemmTuningStatus::Applied) print_record(std::cout, *nerfcl::find_gemm_tuning(info, path));
    std::cout << "GEMM engines on " << info.device_name << ": " << nerfcl::gemm_routing(*ctx).to_string() << "\n";
    std::cout << "CLBlast GEMM parameters in use on " << info.device_name << ":\n";
    for (const auto& [kernel, values] : nerfcl::current_gemm_parameters(*ctx))
      std::cout << "  " << std::left << std::setw(13) << kernel << std::right << nerfcl::format_parameters(values)
                << "\n";
    return 0;
  }

  nerfcl::GemmTuneOptions tune;
  tune.rows = parsed["rows"].as<std::size_t>();
  tune.time_limit_s = parsed["time-limit"].as<double>();
  nerfcl::require(tune.rows >= 1, "--rows must be positive");
  nerfcl::require(tune.time_limit_s > 0, "--time-limit must be positive");
  std::cerr << "tuning CLBlast GEMM on " << info.device_name << " (" << info.type_name() << ", " << info.platform_name
            << ") for " << tune.rows << " rows, time limit " << tune.time_limit_s << " s\n";
  nerfcl::GemmTuning result;
  {
    ProgressPrinter printer;
    tune.progress = [&printer](const nerfcl::GemmTuneProgress& p) { printer(p); };
    result = nerfcl::tune_gemm(*ctx, tune);
  }
  nerfcl::save_gemm_tuning(result, path);
  print_record(std::cout, result);
  std::cout << "saved to " << path << "\n";
  return 0;
}

const nerfcl::app::CommandRegistrar registrar(
    "tune", "tune the GEMMs for a device: CLBlast's parameters, and CLBlast or nerfcl's kernel per product (saved)",
    run_tune);

}  // namespace

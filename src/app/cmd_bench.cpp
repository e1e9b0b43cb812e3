// nerfcl bench <name>: runs one of the registered benchmarks (bench_registry.h); this file also
// registers `gemm`, GFLOP/s of every GEMM of a training step, untuned / tuned / OpenBLAS.
#include <cxxopts.hpp>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "bench_registry.h"
#include "command.h"
#include "command_line.h"
#include "nerfcl/cl/gemm_tuning.h"
#include "nerfcl/util/error.h"

namespace nerfcl::app {
std::map<std::string, Bench>& bench_table() {
  static std::map<std::string, Bench> table;
  return table;
}
}  // namespace nerfcl::app

namespace {

void print_benches(std::ostream& out) {
  out << "benchmarks:\n";
  for (const auto& [name, bench] : nerfcl::app::bench_table())
    out << "  " << name << std::string(name.size() < 10 ? 10 - name.size() : 1, ' ') << bench.summary << "\n";
  out << "\n`nerfcl bench <name> --help` describes each benchmark's options.\n";
}

int run_bench(int argc, char** argv) {
  auto& table = nerfcl::app::bench_table();
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    std::cout << "usage: nerfcl bench <name> [options]\n\n";
    print_benches(std::cout);
    return argc < 2 ? 1 : 0;
  }
  const std::string name = argv[1];
  auto it = table.find(name);
  if (it == table.end()) {
    std::cerr << "nerfcl bench: unknown benchmark '" << name << "'\n";
    print_benches(std::cerr);
    return 1;
  }
  std::string program = std::string(argv[0]) + " " + name;
  argv[1] = program.data();
  return it->second.run(argc - 1, argv + 1);
}

int run_bench_gemm(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "GFLOP/s of every GEMM of a training step: CLBlast defaults, the tuning "
                           "`nerfcl tune` saved for this device, and OpenBLAS where available");
  options.add_options()("device", "OpenCL device (index or name substring)",
                        cxxopts::value<std::string>()->default_value(""))(
      "rows", "rows of the network's GEMMs (rays·samples)", cxxopts::value<std::size_t>()->default_value("65536"))(
      "m", "benchmark one shape instead: rows of C", cxxopts::value<std::size_t>())("n", "one shape: columns of C",
                                                                                    cxxopts::value<std::size_t>())(
      "k", "one shape: inner dimension", cxxopts::value<std::size_t>())("trans-a", "one shape: A is transposed")(
      "trans-b", "one shape: B is transposed")("target-time", "seconds of timing per shape and configuration",
                                               cxxopts::value<double>()->default_value("0.3"))(
      "no-untuned", "skip CLBlast's default parameters")("no-openblas", "skip OpenBLAS")(
      "json", "also write the results to FILE", cxxopts::value<std::string>())("h,help", "show this help");
  // cxxopts reads one-letter names as short options only: accept --m/--n/--k (and --m=V) as -m/-n/-k.
  std::vector<std::string> words(argv, argv + argc);
  for (std::string& w : words)
    if (w.size() >= 3 && w[0] == '-' && w[1] == '-' && std::string("mnk").find(w[2]) != std::string::npos &&
        (w.size() == 3 || w[3] == '='))
      w = w.size() == 3 ? w.substr(1) : "-" + w.substr(2, 1) + w.substr(4);
  std::vector<char*> args;
  for (std::string& w : words) args.push_back(w.data());
  const auto parsed_or_help = nerfcl::app::parse_command_line(options, static_cast<int>(args.size()), args.data());
  if (!parsed_or_help) return 0;
  const cxxopts::ParseResult& parsed = *parsed_or_help;
  nerfcl::GemmBenchOptions bench;
  bench.rows = parsed["rows"].as<std::size_t>();
  bench.target_s = parsed["target-time"].as<double>();
  bench.untuned = !parsed.count("no-untuned");
  bench.openblas = !parsed.count("no-openblas");
  const bool one = parsed.count("m") || parsed.count("n") || parsed.count("k");
  if (one) {
    nerfcl::require(parsed.count("m") && parsed.count("n") && parsed.count("k"), "--m, --n and --k go together");
    bench.shapes = {
        {nerfcl::GemmShape{parsed["m"].as<std::size_t>(), parsed["n"].as<std::size_t>(), parsed["k"].as<std::size_t>(),
                           parsed.count("trans-a") > 0, parsed.count("trans-b") > 0},
         1.0}};
  }
  bench.progress = [](const std::string& line) { std::cerr << "  " << line << "\n"; };
  auto ctx = nerfcl::Context::open(parsed["device"].as<std::string>());
  const nerfcl::GemmBenchReport report = nerfcl::run_gemm_bench(*ctx, bench);
  if (!report.have_tuning)
    std::cerr << "no tuning saved for this device in " << nerfcl::gemm_tuning_path() << " (run `nerfcl tune`)\n";
  std::cout << report.format_table();
  if (parsed.count("json")) {
    const std::string path = parsed["json"].as<std::string>();
    std::ofstream out(path);
    out << report.to_json().dump(2) << "\n";
    if (!out) throw nerfcl::Error("cannot write " + path);
    std::cout << "wrote " << path << "\n";
  }
  return 0;
}

const nerfcl::app::CommandRegistrar command("bench", "run a benchmark (`nerfcl bench` lists them)", run_bench);
const nerfcl::app::BenchRegistrar gemm_bench("gemm", "GFLOP/s of the training step's GEMMs, untuned/tuned/OpenBLAS",
                                             run_bench_gemm);

}  // namespace

// bench_gemm: GFLOP/s of every GEMM of a training step on one device, with CLBlast's defaults, with
// the saved `nerfcl tune` parameters and through OpenBLAS (the same report as `nerfcl bench gemm`).
// usage: bench_gemm [--device SEL] [--rows N] [--target-time S] [--json FILE]
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <string>

#include "nerfcl/cl/gemm_tuning.h"

int main(int argc, char** argv) {
  try {
    std::string device, json;
    nerfcl::GemmBenchOptions options;
    for (int i = 1; i < argc; ++i) {
      const std::string arg = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw nerfcl::Error(arg + " needs a value");
        return argv[++i];
      };
      if (arg == "--device")
        device = value();
      else if (arg == "--rows")
        options.rows = std::stoul(value());
      else if (arg == "--target-time")
        options.target_s = std::stod(value());
      else if (arg == "--json")
        json = value();
      else if (arg == "--help" || arg == "-h") {
        std::cout << "usage: bench_gemm [--device SEL] [--rows N] [--target-time SECONDS] [--json FILE]\n"
                     "(`nerfcl bench gemm --help` has the single-shape options)\n";
        return 0;
      } else {
        throw nerfcl::Error("unknown argument '" + arg + "'");
      }
    }
    options.progress = [](const std::string& line) { std::cerr << "  " << line << "\n"; };
    auto ctx = nerfcl::Context::open(device);
    const nerfcl::GemmBenchReport report = nerfcl::run_gemm_bench(*ctx, options);
    std::cout << report.format_table();
    if (!json.empty()) {
      std::ofstream out(json);
      out << report.to_json().dump(2) << "\n";
      if (!out) throw nerfcl::Error("cannot write " + json);
    }
    return 0;
  } catch (const std::exception& error) {
    std::cerr << "bench_gemm: error: " << error.what() << "\n";
    return 1;
  }
}

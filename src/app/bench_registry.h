// Benchmarks of `nerfcl bench <name>` register themselves here (one file per benchmark, like
// command.h does for commands), so adding one never touches cmd_bench.cpp.
#pragma once

#include <functional>
#include <map>
#include <string>

namespace nerfcl::app {

// A benchmark receives its own arguments (argv[0] is "nerfcl bench <name>") and returns the exit code.
using BenchFn = std::function<int(int argc, char** argv)>;

struct Bench {
  std::string summary;
  BenchFn run;
};

std::map<std::string, Bench>& bench_table();

struct BenchRegistrar {
  BenchRegistrar(const std::string& name, const std::string& summary, BenchFn run) {
    bench_table()[name] = Bench{summary, std::move(run)};
  }
};

}  // namespace nerfcl::app

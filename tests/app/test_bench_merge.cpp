// `nerfcl bench merge`: the cross-vendor table from `bench all` files, its step-weighted GEMM rate
// computed from the shapes (Σ count·flops / Σ count·time) against a hand calculation.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "support/test_context.h"

namespace fs = std::filesystem;
using namespace nerfcl;

TEST_CASE("bench merge turns bench all files into one table row per device", "[bench][merge]") {
  const fs::path dir = fs::temp_directory_path() / "nerfcl_bench_merge";
  fs::remove_all(dir);
  fs::create_directories(dir);
  // Two shapes: 2·64·64·64 flops at 10 GFLOP/s, twice, and 2·128·64·64 at 40 GFLOP/s, once:
  // total 2·(2·262144) + 1048576 = 2097152 flops in 2·52.4288 µs + 26.2144 µs = 131.072 µs -> 16 GFLOP/s.
  // OpenBLAS at 20 and 80 GFLOP/s: twice as fast everywhere -> 32 GFLOP/s.
  nlohmann::json file = {{"device", "Test GPU"},
                         {"driver", "1.0"},
                         {"clblast", "1.5.3"},
                         {"git_revision", "abc1234"},
                         {"date", "2026-12-15T00:00:00Z"}};
  file["gemm"]["rows"] = {
      {{"m", 64}, {"n", 64}, {"k", 64}, {"count", 2}, {"gflops", 10.0}, {"openblas_gflops", 20.0}, {"tuned", true}},
      {{"m", 128}, {"n", 64}, {"k", 64}, {"count", 1}, {"gflops", 40.0}, {"openblas_gflops", 80.0}, {"tuned", true}},
      {{"m", 128}, {"n", 64}, {"k", 64}, {"count", 1}, {"gflops", 1.0}, {"tuned", false}}};  // untuned: ignored
  file["step"] = {
      {"step_ms", 72.5}, {"rays_per_second", 28225.0}, {"roofline", {{"gemm_gflops", 82.7}, {"bandwidth_gbs", 30.4}}}};
  file["quality"]["rows"] = {{{"budget_s", 60.0}, {"psnr_db", 24.5}}};
  std::ofstream(dir / "gpu.json") << file.dump();
  const testing::CommandResult merged = testing::run_nerfcl("bench merge '" + (dir / "gpu.json").string() +
                                                            "' --out '" + (dir / "table.md").string() + "'");
  INFO(merged.output);
  REQUIRE(merged.exit_code == 0);
  std::ifstream table_file(dir / "table.md");
  const std::string table((std::istreambuf_iterator<char>(table_file)), std::istreambuf_iterator<char>());
  CHECK_THAT(table,
             Catch::Contains("| Test GPU | 1.0 | 1.5.3 | 82.7 | 30.4 | 16.0 (32.0) | 72.5 | 28225 | 24.50 (60 s) | "
                             "abc1234, 2026-12-15 |"));
  // A benchmark bundle's file (bench/bundle/run.sh) adds the main job's evaluations and the seed's steps:
  // 5 s / 20 steps = 250 ms per step; a failed run (no eval) shows "-".
  file["main_job"] = {{{"budget_s", 120}, {"eval", {{"psnr_mean", 32.604}}}},
                      {{"budget_s", 600}, {"eval", {{"psnr_mean", 35.0}}}},
                      {{"budget_s", 900}, {"eval", nullptr}}};
  file["seed"] = {{"steps", 20}, {"run", {{"steps", 20}, {"seconds", 5.0}}}};
  std::ofstream(dir / "bundle.json") << file.dump();
  const testing::CommandResult bundle = testing::run_nerfcl("bench merge '" + (dir / "bundle.json").string() + "'");
  INFO(bundle.output);
  REQUIRE(bundle.exit_code == 0);
  CHECK_THAT(bundle.output, Catch::Contains("| abc1234, 2026-12-15 | 32.60 (120 s) · 35.00 (600 s) · - (900 s) | "
                                            "250 (20 steps) |"));
  CHECK_THAT(table, Catch::Contains("| abc1234, 2026-12-15 | - | - |"));  // a plain `bench all` file
  // A missing file is an error naming it.
  const testing::CommandResult missing = testing::run_nerfcl("bench merge '" + (dir / "none.json").string() + "'");
  CHECK(missing.exit_code != 0);
  CHECK_THAT(missing.output, Catch::Contains("none.json"));
}

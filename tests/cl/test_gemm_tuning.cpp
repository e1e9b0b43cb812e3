// GEMM tuning: the cache file (round trip, corrupt files ignored), applying a record (checked with
// clblast::RetrieveParameters), tuned GEMMs against a host double reference, the parameter
// constraints, a tiny time-limited search, the network's GEMM list and the benchmark report.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "nerfcl/cl/gemm_tuning.h"
#include "nerfcl/nn/mlp.h"
#include "support/test_context.h"

using namespace nerfcl;

namespace {

// Sets an environment variable for one scope, restoring the previous value.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const char* value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old;
    if (value)
      setenv(name, value, 1);
    else
      unsetenv(name);
  }
  ~ScopedEnv() {
    if (old_)
      setenv(name_.c_str(), old_->c_str(), 1);
    else
      unsetenv(name_.c_str());
  }

 private:
  std::string name_;
  std::optional<std::string> old_;
};

// A fresh temporary folder, removed with its contents at the end of the scope.
class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "nerfcl_tune_XXXXXX").string();
    require(mkdtemp(pattern.data()) != nullptr, "mkdtemp failed");
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

// A valid non-default parameter set for the indirect kernel on either kind of device.
ClblastParameters tuned_xgemm(const DeviceInfo& device) {
  if (device.is_cpu())  // GEMMK=1, square 64 tiles, 16×8 register tile per work-item
    return {{"GEMMK", 1}, {"MWG", 64}, {"NWG", 64}, {"KWG", 1},  {"MDIMC", 4}, {"NDIMC", 8}, {"MDIMA", 4}, {"NDIMB", 8},
            {"KWI", 1},   {"VWM", 16}, {"VWN", 8},  {"STRM", 0}, {"STRN", 0},  {"SA", 0},    {"SB", 0},    {"KREG", 8}};
  return {{"GEMMK", 0},  {"MWG", 64},   {"NWG", 64}, {"KWG", 16}, {"MDIMC", 16}, {"NDIMC", 16},
          {"MDIMA", 16}, {"NDIMB", 16}, {"KWI", 2},  {"VWM", 2},  {"VWN", 2},    {"STRM", 0},
          {"STRN", 0},   {"SA", 1},     {"SB", 1},   {"KREG", 1}};
}

GemmTuning sample_record(const Context& ctx) {
  GemmTuning t;
  t.device_key = ctx.info().cache_key();
  t.device_name = ctx.info().device_name;
  t.platform = ctx.info().platform_name;
  t.driver = ctx.info().driver_version;
  t.clblast_version = clblast_version_string();
  t.date = utc_timestamp();
  t.rows = 4096;
  t.tuning_seconds = 12.5;
  t.gflops_before = 10.0;
  t.gflops_after = 100.0;
  t.candidates = 7;
  t.rejected = 1;
  t.parameters["Xgemm"] = tuned_xgemm(ctx.info());
  t.parameters["GemmRoutine"] = {{"XGEMM_MIN_INDIRECT_SIZE", 123}};
  t.routing.engine[1][0] = GemmEngine::Nerfcl;  // A^T B through nerfcl's kernel, the rest CLBlast
  t.shapes.push_back(GemmShapeTiming{WeightedGemmShape{GemmShape{4096, 256, 63, false, true}, 2.0}, 0.5, 0.05});
  return t;
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

// C = alpha·op(A)·op(B) + beta·C in double, row-major with leading dimensions (the test's own reference).
std::vector<double> reference_gemm(const GemmShape& s, const std::vector<float>& a, std::size_t lda,
                                   const std::vector<float>& b, std::size_t ldb, const std::vector<float>& c0,
                                   std::size_t ldc, double alpha, double beta) {
  std::vector<double> c(c0.begin(), c0.end());
  for (std::size_t i = 0; i < s.m; ++i)
    for (std::size_t j = 0; j < s.n; ++j) {
      double sum = 0.0;
      for (std::size_t p = 0; p < s.k; ++p) {
        const double x = s.trans_a ? a[p * lda + i] : a[i * lda + p];
        const double y = s.trans_b ? b[j * ldb + p] : b[p * ldb + j];
        sum += x * y;
      }
      c[i * ldc + j] = alpha * sum + (beta == 0.0 ? 0.0 : beta * c[i * ldc + j]);
    }
  return c;
}

// Runs one GEMM through nerfcl::gemm with padded leading dimensions and a guard region after C;
// returns the largest |c - ref| / (Σ|a·b| + |beta·c0|) and checks the guard and padding.
double gemm_error(Context& ctx, const GemmShape& s, float alpha, float beta, std::uint32_t seed) {
  const std::size_t lda = (s.trans_a ? s.m : s.k) + 3, ldb = (s.trans_b ? s.k : s.n) + 1, ldc = s.n + 2;
  const std::vector<float> a = testing::random_floats((s.trans_a ? s.k : s.m) * lda, -1.0f, 1.0f, seed);
  const std::vector<float> b = testing::random_floats((s.trans_b ? s.n : s.k) * ldb, -1.0f, 1.0f, seed + 1);
  constexpr std::size_t kGuard = 9;
  std::vector<float> c0 = testing::random_floats(s.m * ldc + kGuard, -1.0f, 1.0f, seed + 2);
  if (beta == 0.0f)
    for (std::size_t i = 0; i < s.m; ++i)
      for (std::size_t j = 0; j < s.n; ++j) c0[i * ldc + j] = testing::kPoison;
  DeviceBuffer<float> da(ctx, a, "test.a"), db(ctx, b, "test.b"), dc(ctx, c0, "test.c");
  gemm(ctx, s.trans_a ? Transpose::Yes : Transpose::No, s.trans_b ? Transpose::Yes : Transpose::No, s.m, s.n, s.k,
       alpha, da, 0, lda, db, 0, ldb, beta, dc, 0, ldc);
  const std::vector<float> c = dc.download();
  const std::vector<double> ref = reference_gemm(s, a, lda, b, ldb, c0, ldc, alpha, beta);
  // Σ|a·b| per entry, the scale fp32 rounding is relative to.
  double worst = 0.0;
  for (std::size_t index = 0; index < c.size(); ++index) {
    const std::size_t i = index / ldc, j = index % ldc;
    if (i >= s.m || j >= s.n) {
      // Bit-exact on every device: padding and guard are never written, so they must hold the uploaded bits.
      if (c[index] != c0[index]) return std::numeric_limits<double>::infinity();  // padding or guard written
      continue;
    }
    double magnitude = 0.0;
    for (std::size_t p = 0; p < s.k; ++p) {
      const double x = s.trans_a ? a[p * lda + i] : a[i * lda + p];
      const double y = s.trans_b ? b[j * ldb + p] : b[p * ldb + j];
      magnitude += std::fabs(x * y);
    }
    const double scale = std::fabs(alpha) * magnitude + (beta == 0.0f ? 0.0 : std::fabs(beta * c0[index])) + 1e-30;
    const double error = std::fabs(double(c[index]) - ref[index]) / scale;
    if (!(error <= 1e300)) return std::numeric_limits<double>::infinity();  // NaN never passes
    worst = std::max(worst, error);
  }
  return worst;
}

}  // namespace

TEST_CASE("GEMM tuning records round-trip through the cache file", "[tune][cache]") {
  Context& ctx = testing::test_context();
  TempDir dir;
  const std::string path = dir.file("sub/gemm_tuning.json");  // the folder is created on write
  const GemmTuning record = sample_record(ctx);
  save_gemm_tuning(record, path);
  GemmTuning other = record;
  other.device_key = "Other platform | other device | 1.0";
  save_gemm_tuning(other, path);

  const std::map<std::string, GemmTuning> read = read_gemm_tuning_file(path);
  REQUIRE(read.size() == 2);
  const GemmTuning& back = read.at(record.device_key);
  // Exact: strings, integers and doubles (12.5, 0.05, ...) survive the JSON text; nlohmann writes round-trip digits.
  CHECK(back.to_json() == record.to_json());
  CHECK(back.parameters == record.parameters);
  CHECK(back.routing == record.routing);
  CHECK(back.rows == 4096);
  REQUIRE(back.shapes.size() == 1);
  CHECK(back.shapes[0].shape.shape == GemmShape{4096, 256, 63, false, true});
  CHECK(back.shapes[0].shape.count == 2.0);
  REQUIRE(find_gemm_tuning(ctx.info(), path));
  CHECK(find_gemm_tuning(ctx.info(), path)->parameters == record.parameters);
  // No temporary file is left next to it.
  std::size_t files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.file("sub"))) files += entry.is_regular_file();
  CHECK(files == 1);

  CHECK(remove_gemm_tuning(record.device_key, path));
  CHECK_FALSE(remove_gemm_tuning(record.device_key, path));
  CHECK_FALSE(find_gemm_tuning(ctx.info(), path));
  CHECK(read_gemm_tuning_file(path).size() == 1);
  CHECK(read_gemm_tuning_file(dir.file("missing.json")).empty());

  write_text(path, "{\"format\": \"nerfcl-gemm-tuning\", \"version\": 1, \"devices\": {\"x\": 3}}");
  CHECK_THROWS_WITH(read_gemm_tuning_file(path), Catch::Contains("corrupt"));
  // Engines: a record without them (older files) routes everything to CLBlast; bad names are errors.
  nlohmann::json old_record = record.to_json();
  old_record.erase("engines");
  CHECK(GemmTuning::from_json(old_record).routing == GemmRouting{});
  nlohmann::json bad_engine = record.to_json();
  bad_engine["engines"]["A B"] = "cublas";
  CHECK_THROWS_WITH(GemmTuning::from_json(bad_engine), Catch::Contains("expected clblast or nerfcl"));
  bad_engine["engines"] = {{"A^T^T", "nerfcl"}};
  CHECK_THROWS_WITH(GemmTuning::from_json(bad_engine), Catch::Contains("unknown transpose combination"));
  write_text(path, "{ not json");
  CHECK_THROWS_WITH(read_gemm_tuning_file(path), Catch::Contains("not valid JSON"));
  save_gemm_tuning(record, path);  // replaces the corrupt file
  CHECK(read_gemm_tuning_file(path).size() == 1);
}

TEST_CASE("the tuning file follows NERFCL_TUNING_FILE, then XDG_CACHE_HOME, then HOME", "[tune][cache]") {
  {
    ScopedEnv file(kTuningFileEnvVar, "/some/where/tuning.json");
    CHECK(gemm_tuning_path() == "/some/where/tuning.json");
  }
  ScopedEnv file(kTuningFileEnvVar, nullptr);
  ScopedEnv home("HOME", "/home/tester");
  {
    ScopedEnv xdg("XDG_CACHE_HOME", "/xdg/cache");
    CHECK(gemm_tuning_path() == "/xdg/cache/nerfcl/gemm_tuning.json");
  }
  {
    ScopedEnv xdg("XDG_CACHE_HOME", "relative/cache");  // not absolute: ignored, as the spec says
    CHECK(gemm_tuning_path() == "/home/tester/.cache/nerfcl/gemm_tuning.json");
  }
  ScopedEnv xdg("XDG_CACHE_HOME", nullptr);
  CHECK(gemm_tuning_path() == "/home/tester/.cache/nerfcl/gemm_tuning.json");
}

TEST_CASE("apply_gemm_tuning overrides CLBlast's parameters and ignores corrupt files", "[tune][cache]") {
  Context& ctx = testing::test_context();
  GemmParameterGuard guard(ctx);
  TempDir dir;
  const std::string path = dir.file("gemm_tuning.json");
  ScopedEnv env(kTuningFileEnvVar, path.c_str());
  const GemmParameters defaults = default_gemm_parameters(ctx);
  REQUIRE(defaults.size() == gemm_parameter_kernels().size());
  REQUIRE(defaults.at("Xgemm") != tuned_xgemm(ctx.info()));
  CHECK(gemm_parameters_problem(defaults, ctx.info()).empty());

  SECTION("a record is applied (RetrieveParameters sees it) and absence restores the defaults") {
    const GemmTuning record = sample_record(ctx);
    save_gemm_tuning(record, path);
    std::ostringstream log;
    CHECK(apply_gemm_tuning(ctx, &log) == GemmTuningStatus::Applied);
    CHECK(log.str().empty());
    const GemmParameters now = current_gemm_parameters(ctx);
    CHECK(now.at("Xgemm") == tuned_xgemm(ctx.info()));
    CHECK(now.at("GemmRoutine").at("XGEMM_MIN_INDIRECT_SIZE") == 123);
    CHECK(now.at("XgemmDirect") == defaults.at("XgemmDirect"));  // not in the record: default
    CHECK(default_gemm_parameters(ctx) == defaults);             // the captured defaults stay
    CHECK(gemm_routing(ctx) == record.routing);                  // and its engines

    remove_gemm_tuning(record.device_key, path);
    std::ostringstream hint;
    // Without a record: the shipped set of the device's class where nerfcl has one, else the defaults.
    const std::optional<ShippedGemmTuning> shipped = shipped_gemm_tuning(ctx.info(), clblast_version_string());
    const GemmTuningStatus expected = shipped ? GemmTuningStatus::Shipped : GemmTuningStatus::Untuned;
    CHECK(apply_gemm_tuning(ctx, &hint) == expected);
    CHECK(apply_gemm_tuning(ctx, &hint) == expected);
    // At most one hint line per process (an earlier test may have printed it already).
    const std::string text = hint.str();
    CHECK(std::count(text.begin(), text.end(), '\n') <= 1);
    if (!text.empty()) CHECK(text.find("nerfcl tune") != std::string::npos);
    if (shipped) {
      const GemmParameters now = current_gemm_parameters(ctx);
      CHECK(now.at("Xgemm") == shipped->parameters.at("Xgemm"));
      CHECK(now.at("XgemmDirect") == defaults.at("XgemmDirect"));  // not in the shipped set: default
      CHECK(gemm_routing(ctx) == shipped->routing);
      restore_default_gemm_parameters(ctx);
    } else {
      CHECK(gemm_routing(ctx) == GemmRouting{});  // no class: CLBlast runs every GEMM
    }
    CHECK(current_gemm_parameters(ctx) == defaults);
  }
  SECTION("every shipped set passes CLBlast's constraints on the device it matches") {
    const std::optional<ShippedGemmTuning> shipped = shipped_gemm_tuning(ctx.info(), clblast_version_string());
    if (shipped) {
      GemmParameters merged = defaults;
      for (const auto& [kernel, values] : shipped->parameters)
        for (const auto& [name, value] : values) merged.at(kernel).at(name) = value;
      CHECK(gemm_parameters_problem(merged, ctx.info()).empty());
      CHECK(verify_gemm_small_shapes(ctx).empty());  // still under the defaults: the check itself
      override_gemm_parameters(ctx, merged);
      CHECK(verify_gemm_small_shapes(ctx).empty());  // the shipped set computes correct products
      set_gemm_routing(ctx, shipped->routing);
      CHECK(verify_gemm_small_shapes(ctx).empty());  // and so do the engines it routes to
      set_gemm_routing(ctx, GemmRouting{});
      restore_default_gemm_parameters(ctx);
    }
    DeviceInfo gpu = ctx.info();
    gpu.type = CL_DEVICE_TYPE_GPU;
    gpu.platform_name = "NVIDIA CUDA";
    CHECK_FALSE(shipped_gemm_tuning(gpu, clblast_version_string()).has_value());  // no class: defaults
    CHECK_FALSE(shipped_gemm_tuning(ctx.info(), "0.0.1").has_value());            // other CLBlast: defaults
  }
  SECTION("corrupt files and records warn and leave the defaults") {
    const std::vector<std::string> bad_files = {
        "{ this is not json",
        "[1, 2, 3]",
        "{\"format\": \"nerfcl-gemm-tuning\", \"version\": 99, \"devices\": {}}",
        "{\"format\": \"nerfcl-gemm-tuning\", \"version\": 1, \"devices\": {\"" + ctx.info().cache_key() +
            "\": {\"device_key\": \"" + ctx.info().cache_key() + "\", \"clblast\": \"" + clblast_version_string() +
            "\", \"parameters\": {\"Xgemm\": \"fast\"}}}}",
    };
    for (const std::string& text : bad_files) {
      INFO(text);
      override_gemm_parameters(ctx, {{"Xgemm", tuned_xgemm(ctx.info())}});  // something to undo
      write_text(path, text);
      std::ostringstream log;
      CHECK(apply_gemm_tuning(ctx, &log) == GemmTuningStatus::Corrupt);
      CHECK(log.str().find("warning") != std::string::npos);
      CHECK(current_gemm_parameters(ctx) == defaults);
      CHECK(gemm_routing(ctx) == GemmRouting{});
    }
    // Valid JSON, but parameters CLBlast does not have or that break its constraints.
    std::vector<GemmTuning> bad_records(3, sample_record(ctx));
    bad_records[0].parameters["Xgemm"]["NOT_A_PARAMETER"] = 1;
    bad_records[1].parameters["Xgemm"]["MWG"] = 0;
    bad_records[2].parameters["NoSuchKernel"] = {{"X", 1}};
    for (const GemmTuning& record : bad_records) {
      std::filesystem::remove(path);
      save_gemm_tuning(record, path);
      std::ostringstream log;
      CHECK(apply_gemm_tuning(ctx, &log) == GemmTuningStatus::Corrupt);
      CHECK(log.str().find("warning") != std::string::npos);
      CHECK(current_gemm_parameters(ctx) == defaults);
    }
    GemmTuning other_version = sample_record(ctx);
    other_version.clblast_version = "0.0.1";
    save_gemm_tuning(other_version, path);
    std::ostringstream log;
    CHECK(apply_gemm_tuning(ctx, &log) == GemmTuningStatus::VersionMismatch);
    CHECK(current_gemm_parameters(ctx) == defaults);
    CHECK(gemm_routing(ctx) == GemmRouting{});
  }
}

TEST_CASE("parameter constraints reject what CLBlast's kernels cannot run", "[tune]") {
  const DeviceInfo& device = testing::test_context().info();
  GemmParameters p = {{"Xgemm", tuned_xgemm(device)}};
  CHECK(gemm_parameters_problem(p, device).empty());
  GemmParameters bad = p;
  bad["Xgemm"]["VWM"] = 3;
  CHECK_THAT(gemm_parameters_problem(bad, device), Catch::Contains("VWM"));
  bad = p;
  bad["Xgemm"]["MWG"] = 48;  // not a multiple of MDIMC·VWM
  CHECK_FALSE(gemm_parameters_problem(bad, device).empty());
  bad = p;
  bad["Xgemm"].erase("KREG");
  CHECK_THAT(gemm_parameters_problem(bad, device), Catch::Contains("KREG"));
  GemmParameters direct = {{"XgemmDirect",
                            {{"WGD", 32},
                             {"MDIMCD", 8},
                             {"NDIMCD", 8},
                             {"MDIMAD", 8},
                             {"NDIMBD", 8},
                             {"KWID", 2},
                             {"VWMD", 4},
                             {"VWND", 4},
                             {"PADA", 0},
                             {"PADB", 0}}}};
  CHECK(gemm_parameters_problem(direct, device).empty());
  direct["XgemmDirect"]["VWMD"] = 8;  // 8 work-items × 8 wide > 32
  CHECK_FALSE(gemm_parameters_problem(direct, device).empty());
  CHECK_FALSE(gemm_parameters_problem(
                  {{"Transpose", {{"TRA_DIM", 0}, {"TRA_WPT", 1}, {"TRA_PAD", 0}, {"TRA_SHUFFLE", 0}}}}, device)
                  .empty());
}

TEST_CASE("tuned GEMMs match a host double reference", "[tune][gemm]") {
  Context& ctx = testing::test_context();
  GemmParameterGuard guard(ctx);
  // Dimensions that are not multiples of any tile, all three transpose cases of the network, k = 1
  // and n = 1 (the density head), alpha != 1 and accumulation.
  const std::vector<std::pair<GemmShape, std::pair<float, float>>> shapes = {
      {{257, 130, 67, false, true}, {1.0f, 0.0f}},  {{130, 63, 256, false, false}, {0.5f, 1.0f}},
      {{256, 63, 300, true, false}, {1.0f, 0.25f}}, {{1, 1, 1, false, true}, {1.0f, 0.0f}},
      {{191, 1, 256, false, true}, {1.0f, 0.0f}},   {{97, 256, 1, false, false}, {-2.0f, 0.0f}},
  };
  const ClblastParameters direct = {{"WGD", 32}, {"MDIMCD", 8}, {"NDIMCD", 8}, {"MDIMAD", 8}, {"NDIMBD", 8},
                                    {"KWID", 2}, {"VWMD", 2},   {"VWND", 2},   {"PADA", 0},   {"PADB", 0}};
  // The indirect kernel with tuned tiles for every size, then the direct kernel for every size.
  const std::vector<std::pair<std::string, GemmParameters>> configurations = {
      {"tuned Xgemm", {{"Xgemm", tuned_xgemm(ctx.info())}, {"GemmRoutine", {{"XGEMM_MIN_INDIRECT_SIZE", 0}}}}},
      {"tuned XgemmDirect", {{"XgemmDirect", direct}, {"GemmRoutine", {{"XGEMM_MIN_INDIRECT_SIZE", 1u << 20}}}}},
  };
  std::uint32_t seed = 100;
  for (const auto& [name, parameters] : configurations) {
    restore_default_gemm_parameters(ctx);
    override_gemm_parameters(ctx, parameters);
    for (const auto& [shape, scalars] : shapes) {
      INFO(name << ": " << shape.to_string() << " alpha " << scalars.first << " beta " << scalars.second);
      // Error relative to Σ|a·b| + |beta·c0|: k products and partial sums plus alpha/beta, one rounding each
      // (2^-24). Worst case (k + 2)·2^-24 = 1.8e-5 at k = 300 needs same-sign terms all rounding one way; these
      // random signed operands typically give ~sqrt(k)·2^-24 ≤ 1.1e-6 in any summation order, with or without FMA
      // (which only removes roundings). 1e-5 leaves ≥ 9×; a wrong kernel gives O(1).
      CHECK(gemm_error(ctx, shape, scalars.first, scalars.second, seed++) < 1e-5);
    }
    CHECK(verify_gemm_small_shapes(ctx) == "");
  }
}

TEST_CASE("the checks notice results that are wrong", "[tune][gemm]") {
  Context& ctx = testing::test_context();
  // Sampled and full checks of GemmOperands pass for the product it ran and fail for another one
  // (same C size, other transposition: as if a kernel had swapped operands).
  const GemmShape ran{48, 40, 33, false, true}, other{48, 40, 33, true, false};
  GemmOperands operands(ctx, {ran, other});
  operands.run(ran);
  // k = 33: even the worst case (33 + 2)·2^-24 = 2.1e-6 of Σ|a·b| is under 1e-5; NaN/Inf give +Inf (fail).
  CHECK(operands.max_error(ran, 0) < 1e-5);
  CHECK(operands.max_error(ran, 16) < 1e-5);
  // The other product differs by ~N(0, 2k/9) ≈ ±2.7 per entry against Σ|a·b| ≈ k/4 ≈ 8: ~0.3 normalised, so
  // every one of the 20 sampled entries falling under 1e-2 has odds ~0.02^20.
  CHECK(operands.max_error(other, 0) > 1e-2);
  CHECK(operands.max_error(other, 16) > 1e-2);
  // The test's own reference agrees with gemm() (same k = 33 bound) and rejects a wrong alpha.
  CHECK(gemm_error(ctx, ran, 1.0f, 0.0f, 5) < 1e-5);
  const std::vector<float> a = testing::random_floats(48 * 33, -1, 1, 3), b = testing::random_floats(40 * 33, -1, 1, 4);
  DeviceBuffer<float> da(ctx, a, "test.a"), db(ctx, b, "test.b"), dc(ctx, 48 * 40, "test.c");
  gemm(ctx, Transpose::No, Transpose::Yes, 48, 40, 33, 2.0f, da, 0, 33, db, 0, 33, 0.0f, dc, 0, 40);
  const std::vector<float> c = dc.download();
  const std::vector<double> ref = reference_gemm(ran, a, 33, b, 33, std::vector<float>(48 * 40, 0.0f), 40, 1.0, 0.0);
  double worst = 0;
  for (std::size_t i = 0; i < c.size(); ++i) worst = std::max(worst, std::fabs(c[i] - ref[i]));
  // alpha 2 against alpha 1: the difference is |C| itself, ~N(0, 33/9) per entry; the largest of 1 920 is ≫ 0.1.
  CHECK(worst > 0.1);
}

TEST_CASE("a tiny time-limited search returns a valid, verified parameter set", "[tune][search]") {
  Context& ctx = testing::test_context();
  GemmParameterGuard guard(ctx);
  GemmTuneOptions options;
  options.rows = 512;
  options.measure_s = 0.002;
  options.time_limit_s = 20.0;
  options.max_candidates_per_stage = 1;  // one candidate per stage (the first one is built by an earlier test)
  options.tune_helpers = false;
  options.tune_direct = false;
  std::vector<std::string> stages;
  options.progress = [&](const GemmTuneProgress& p) {
    if (stages.empty() || stages.back() != p.stage) stages.push_back(p.stage);
  };
  const GemmTuning result = tune_gemm(ctx, options);
  CHECK(stages == std::vector<std::string>{"baseline", "Xgemm", "XgemmDirect", "threshold", "engines", "final"});
  CHECK(result.device_key == ctx.info().cache_key());
  CHECK(result.clblast_version == clblast_version_string());
  CHECK(result.candidates >= 2);    // one indirect, one direct
  CHECK(result.gflops_before > 0);  // rates: only "measured and positive" (NaN fails), no device figure
  CHECK(result.gflops_after > 0);
  // The 20 s limit stops new candidates; builds can overrun it. 120 s is slack for kernel builds on a loaded
  // machine (margin not measured); a search that ignored the limit would run for minutes.
  CHECK(result.tuning_seconds < 120.0);
  CHECK(result.shapes.size() == vanilla_gemm_shapes(512).size());
  // What the search leaves applied is its result over CLBlast's defaults, and it is correct.
  GemmParameters expected = default_gemm_parameters(ctx);
  for (const auto& [kernel, values] : result.parameters)
    for (const auto& [name, value] : values) expected[kernel][name] = value;
  CHECK(current_gemm_parameters(ctx) == expected);
  CHECK(gemm_routing(ctx) == result.routing);  // and its engines (whichever was faster per combination)
  CHECK(gemm_parameters_problem(expected, ctx.info()).empty());
  CHECK(verify_gemm_small_shapes(ctx) == "");
  // Bound as in "tuned GEMMs match ...": k = 63 (worst case 3.9e-6) and k = 512 (random ~1.4e-6, worst 3e-5).
  CHECK(gemm_error(ctx, GemmShape{512, 256, 63, false, true}, 1.0f, 0.0f, 77) < 1e-5);
  CHECK(gemm_error(ctx, GemmShape{256, 63, 512, true, false}, 1.0f, 0.0f, 78) < 1e-5);
  // The record survives the cache file.
  TempDir dir;
  save_gemm_tuning(result, dir.file("t.json"));
  CHECK(read_gemm_tuning_file(dir.file("t.json")).at(result.device_key).parameters == result.parameters);
  CHECK(read_gemm_tuning_file(dir.file("t.json")).at(result.device_key).routing == result.routing);
}

TEST_CASE("the GEMM benchmark says once that it ignores a corrupt tuning file, naming it", "[tune][bench]") {
  Context& ctx = testing::test_context();
  TempDir dir;
  const std::string path = dir.file("corrupt.json");
  std::ofstream(path) << "{ this is not json";
  ScopedEnv env(kTuningFileEnvVar, path.c_str());
  GemmBenchOptions options;
  options.shapes = {{GemmShape{16, 32, 64, true, false}, 1.0}};
  options.target_s = 0.001;
  options.openblas = false;
  std::ostringstream said;
  std::streambuf* const stderr_buffer = std::cerr.rdbuf(said.rdbuf());
  GemmBenchReport report;
  try {
    report = run_gemm_bench(ctx, options);
  } catch (...) {
    std::cerr.rdbuf(stderr_buffer);
    throw;
  }
  std::cerr.rdbuf(stderr_buffer);
  INFO(said.str());
  const std::string text = said.str();
  CHECK(text.find("warning: ignoring the GEMM tuning in " + path) != std::string::npos);
  CHECK(text.find("is not valid JSON") != std::string::npos);
  CHECK(text.find("warning", text.find("warning") + 1) == std::string::npos);  // once
  // It goes on as a device without a record: the shipped choice, where there is one, is the tuned column.
  const bool shipped = shipped_gemm_tuning(ctx.info(), clblast_version_string()).has_value();
  CHECK(report.have_tuning == shipped);
  if (shipped) CHECK(report.tuning.find("shipped") != std::string::npos);
  CHECK(report.rows.size() == (shipped ? 2u : 1u));
}

TEST_CASE("vanilla_gemm_calls lists the GEMMs NerfMlp runs in one training step", "[tune]") {
  Context& ctx = testing::test_context();
  const NerfMlp net(ctx, MlpConfig{}, 1, 1);
  for (std::size_t rows : {1u, 4096u, 65536u}) {
    std::vector<GemmShape> calls = net.forward_gemm_calls(rows);
    for (const GemmShape& s : net.backward_gemm_calls(rows)) calls.push_back(s);
    CHECK(vanilla_gemm_calls(rows) == calls);
  }
  const std::vector<WeightedGemmShape> shapes = vanilla_gemm_shapes(1024);
  double calls = 0;
  for (const WeightedGemmShape& s : shapes) calls += s.count;
  CHECK(calls == vanilla_gemm_calls(1024).size());  // a sum of small integer counts: exact in double
  CHECK(shapes.front().shape == GemmShape{1024, 256, 63, false, true});
  CHECK(shapes[1].shape == GemmShape{1024, 256, 256, false, true});
  CHECK(shapes[1].count == 8);  // trunk 1-4, 6, 7, the h block of trunk 5, feature
}

TEST_CASE("the GEMM benchmark reports every shape with device and build facts", "[tune][bench]") {
  Context& ctx = testing::test_context();
  TempDir dir;
  ScopedEnv env(kTuningFileEnvVar, dir.file("none.json").c_str());  // no record: the shipped set, if any, is tuned
  GemmBenchOptions options;
  options.shapes = {{GemmShape{64, 32, 16, false, true}, 2.0}, {GemmShape{16, 32, 64, true, false}, 1.0}};
  options.target_s = 0.001;
  const GemmBenchReport report = run_gemm_bench(ctx, options);
  const bool shipped = shipped_gemm_tuning(ctx.info(), clblast_version_string()).has_value();
  CHECK(report.have_tuning == shipped);
  REQUIRE(report.rows.size() == (shipped ? 4u : 2u));
  if (shipped) CHECK(report.tuning.find("shipped") != std::string::npos);
  const nlohmann::json json = report.to_json();
  for (const char* key : {"device", "driver", "clblast", "pocl", "git_revision", "date", "rows"})
    CHECK(json.contains(key));
  CHECK(json["clblast"] == clblast_version_string());
  CHECK(json["device"] == ctx.info().device_name);
  const nlohmann::json& row = json["rows"][0];
  CHECK(row["m"] == 64);
  CHECK(row["n"] == 32);
  CHECK(row["k"] == 16);
  CHECK(row["trans_a"] == false);
  CHECK(row["trans_b"] == true);
  CHECK(row["tuned"] == shipped);          // the tuned rows come first
  CHECK(row["gflops"].get<double>() > 0);  // a measured rate, only required positive (NaN fails)
  CHECK(row.contains("openblas_gflops"));
  if (have_openblas()) CHECK(row["openblas_gflops"].get<double>() > 0);
  CHECK(report.format_table().find("m=64 n=32 k=16") != std::string::npos);
}

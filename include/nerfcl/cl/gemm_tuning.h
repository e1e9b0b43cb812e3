// Per-device CLBlast GEMM tuning: the kernel parameters CLBlast's GEMM uses (read, override,
// restore), the network's GEMM shapes, GEMM timing and verification, the parameter search behind
// `nerfcl tune`, the per-device cache file that apply_gemm_tuning() loads, and the GEMM benchmark.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <iosfwd>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "nerfcl/cl/context.h"
#include "nerfcl/cl/gemm.h"

namespace nerfcl {

// ---------------------------------------------------------------------------------------------
// CLBlast parameters

// One CLBlast parameter set ("MWG" -> 64, ...), ordered for stable files and messages.
using ClblastParameters = std::map<std::string, std::size_t>;
// Parameter sets by CLBlast kernel name ("Xgemm" -> {...}).
using GemmParameters = std::map<std::string, ClblastParameters>;

// The CLBlast parameter sets single-precision GEMM reads: the indirect kernel "Xgemm", its helpers
// "Copy", "Pad", "Transpose", "Padtranspose" (copying/padding/transposing operands into the layout
// Xgemm wants), the direct kernel "XgemmDirect", and "GemmRoutine" (XGEMM_MIN_INDIRECT_SIZE: the
// direct kernel runs when m·n·k < XGEMM_MIN_INDIRECT_SIZE³).
const std::vector<std::string>& gemm_parameter_kernels();

// What CLBlast uses now on ctx's device (clblast::RetrieveParameters; overrides included).
GemmParameters current_gemm_parameters(const Context& ctx);
// CLBlast's built-in database values for ctx's device, captured the first time this process asks
// (before any override made through this header, which always captures them first).
GemmParameters default_gemm_parameters(const Context& ctx);
// clblast::OverrideParameters for each listed kernel; parameters not given keep their current value
// and names the installed CLBlast does not know throw Error. CLBlast rebuilds the GEMM program
// (seconds on PoCL) the next time a GEMM runs with a parameter set it has not built yet.
void override_gemm_parameters(const Context& ctx, const GemmParameters& parameters);
// Puts every kernel of gemm_parameter_kernels() back to default_gemm_parameters().
void restore_default_gemm_parameters(const Context& ctx);

// Saves the current parameters and routing (cl/gemm.h) and puts them back on destruction (tests,
// benchmarks).
class GemmParameterGuard {
 public:
  explicit GemmParameterGuard(const Context& ctx);
  ~GemmParameterGuard();
  GemmParameterGuard(const GemmParameterGuard&) = delete;
  GemmParameterGuard& operator=(const GemmParameterGuard&) = delete;

 private:
  const Context& ctx_;
  GemmParameters saved_;
  GemmRouting saved_routing_;
};

// A routing as the tuning record stores it: {"A B": "nerfcl", "A B^T": "nerfcl", "A^T B": ..., "A^T B^T": ...}
// (a missing entry is CLBlast: records older than nerfcl's kernel route everything to CLBlast).
nlohmann::json routing_to_json(const GemmRouting& routing);
GemmRouting routing_from_json(const nlohmann::json& json);  // throws Error for a bad name

// "" when the parameter sets are usable (CLBlast's constraints: integer work per work-item and
// per load, vector widths dividing the tiles, work-group sizes and local memory within the
// device's limits, GEMMK=1 tiles square where the installed CLBlast needs it), else the first
// problem found. Kernels not listed are not checked.
std::string gemm_parameters_problem(const GemmParameters& parameters, const DeviceInfo& device);

// "MWG=64 NWG=64 ..." for messages.
std::string format_parameters(const ClblastParameters& parameters);

// ---------------------------------------------------------------------------------------------
// The network's GEMMs

// A shape and how many times one training step calls it.
struct WeightedGemmShape {
  GemmShape shape;
  double count = 1.0;
};

// Every GEMM call of one training step (forward + backward, no input gradients) of the vanilla NeRF
// MLP (MlpConfig defaults: 8×256 trunk with gamma(x) (63) re-entering after layer 4, density head,
// feature 256, view layer [feature, gamma(d) (27)] -> 128, rgb 3), rows = rays·samples. Mirrors
// NerfMlp::forward_gemm_calls + backward_gemm_calls (a [tune] test checks they agree).
std::vector<GemmShape> vanilla_gemm_calls(std::size_t rows);
// Distinct shapes with their call counts, in first-call order.
std::vector<WeightedGemmShape> count_gemm_shapes(const std::vector<GemmShape>& calls);
inline std::vector<WeightedGemmShape> vanilla_gemm_shapes(std::size_t rows) {
  return count_gemm_shapes(vanilla_gemm_calls(rows));
}

// ---------------------------------------------------------------------------------------------
// Timing and verification

// Device operands big enough for a list of shapes (packed: lda = k or m, ldb = n or k, ldc = n),
// filled with seeded uniform values in [-1, 1), with host copies for verification.
class GemmOperands {
 public:
  GemmOperands(Context& ctx, const std::vector<GemmShape>& shapes, std::uint32_t seed = 1);
  Context& context() { return ctx_; }
  // Enqueues C = 1·op(A)·op(B) + 0·C through nerfcl::gemm (no synchronisation).
  void run(const GemmShape& shape);
  // Downloads C and compares `samples` entries (all when 0) with a host double-precision product.
  // Returns the largest |c - ref| / (Σ_p |a_ip·b_pj| + 1e-30); NaN or Inf gives +Inf.
  double max_error(const GemmShape& shape, std::size_t samples, std::uint32_t seed = 7);

 private:
  Context& ctx_;
  std::vector<float> host_a_, host_b_;
  DeviceBuffer<float> a_, b_, c_;
};

// Minimum and median seconds of one synchronised call (wall clock around gemm + finish), and the
// smallest process CPU time of a call (all threads: on a CPU device that is the kernels' work,
// which, unlike wall time, hardly grows when other processes compete for the cores).
struct GemmTiming {
  double min_s = 0.0;
  double median_s = 0.0;
  double cpu_min_s = 0.0;
  int repetitions = 0;
};
// One warm-up call (kernel builds excluded from the timing), then repetitions calibrated so they
// take about target_seconds (at least min_reps, at most max_reps).
GemmTiming time_gemm(GemmOperands& operands, const GemmShape& shape, double target_seconds, int min_reps = 3,
                     int max_reps = 1000);

// Normalised-error bound a correct fp32 GEMM meets (see GemmOperands::max_error): fp32 rounding of
// k products and partial sums stays below ~sqrt(k)·2^-24 relative to Σ|a·b| for random data; this
// bound is far above that and far below the O(1) errors of a kernel that computes the wrong thing.
constexpr double kGemmCheckTolerance = 1e-4;

// Small GEMMs with dimensions that are not multiples of any tile size, offsets, padded leading
// dimensions, alpha != 1 and beta != 0, in all transpose combinations the network uses, each
// compared in full with a host double reference. Returns "" when all pass, else what failed.
std::string verify_gemm_small_shapes(Context& ctx, std::uint32_t seed = 11);

// ---------------------------------------------------------------------------------------------
// The parameter search

struct GemmTuneProgress {
  std::string stage;      // "baseline", "Xgemm", "helpers", "XgemmDirect", "threshold", "final"
  std::size_t done = 0;   // candidates finished in this stage
  std::size_t total = 0;  // candidates planned in this stage
  double elapsed_s = 0.0;
  double limit_s = 0.0;
  double best_gflops = 0.0;  // weighted over the tuning shapes, best so far
  std::string message;       // what just happened, one line
};

struct GemmTuneOptions {
  std::vector<WeightedGemmShape> shapes;                  // what to optimise; empty: vanilla_gemm_shapes(rows)
  std::size_t rows = 65536;                               // rows for the default shapes (1024 rays · 64 samples)
  double time_limit_s = 300.0;                            // the search stops starting candidates after this
  double measure_s = 0.05;                                // target timing per shape and candidate
  std::size_t max_candidates_per_stage = 0;               // 0: no limit (the tests use 1)
  bool tune_helpers = true;                               // Copy/Pad/Transpose/Padtranspose stage
  bool tune_direct = true;                                // XgemmDirect stage
  std::uint32_t seed = 1;                                 // random sampling of the GPU space
  std::function<void(const GemmTuneProgress&)> progress;  // called after every step
};

// Timing of one shape before (CLBlast defaults) and after tuning.
struct GemmShapeTiming {
  WeightedGemmShape shape;
  double seconds_before = 0.0;  // wall clock, minimum of the repetitions
  double seconds_after = 0.0;
  double cost_before = 0.0;  // the search's cost (see GemmTuning::cost_gflops_before)
  double cost_after = 0.0;
};

// What a search found; also the record saved per device in the cache file.
struct GemmTuning {
  std::string device_key;  // DeviceInfo::cache_key()
  std::string device_name;
  std::string platform;
  std::string driver;
  std::string clblast_version;  // "1.5.3": parameters are only applied with the same CLBlast
  std::string date;             // UTC, ISO 8601
  std::size_t rows = 0;         // rows of the shapes tuned for
  double tuning_seconds = 0.0;
  double gflops_before = 0.0;  // Σ flops·count / Σ seconds·count over the shapes
  double gflops_after = 0.0;
  // The same from the search's cost: on CPU devices process CPU time / compute units, an estimate
  // of the idle-machine figures that wall time gives only when no other process competes.
  double cost_gflops_before = 0.0;
  double cost_gflops_after = 0.0;
  std::size_t candidates = 0;  // parameter sets timed
  std::size_t rejected = 0;    // failed to build/run or gave wrong results
  GemmParameters parameters;   // only the kernels that differ from CLBlast's defaults
  GemmRouting routing;         // the engine the search chose per transpose combination
  std::vector<GemmShapeTiming> shapes;

  nlohmann::json to_json() const;
  static GemmTuning from_json(const nlohmann::json& json);  // throws Error naming a missing/bad field
};

// Searches CLBlast's GEMM parameters for ctx's device, optimising Σ count·seconds over the shapes.
// Every candidate is verified (verify_gemm_small_shapes and sampled entries of the tuned shapes)
// and rejected when wrong. Leaves the best parameters applied. Always returns a verified result,
// CLBlast's defaults at worst.
GemmTuning tune_gemm(Context& ctx, const GemmTuneOptions& options);

// ---------------------------------------------------------------------------------------------
// The cache file

// Environment variable naming the tuning file explicitly (tests use a temporary file).
constexpr const char* kTuningFileEnvVar = "NERFCL_TUNING_FILE";
// $NERFCL_TUNING_FILE, else $XDG_CACHE_HOME/nerfcl/gemm_tuning.json, else
// $HOME/.cache/nerfcl/gemm_tuning.json.
std::string gemm_tuning_path();

// All records of a file by device key; a missing file gives an empty map, a corrupt one throws Error.
std::map<std::string, GemmTuning> read_gemm_tuning_file(const std::string& path);
// Writes all records (a temporary file in the same folder, then rename, so readers never see half
// a file); creates the folder.
void write_gemm_tuning_file(const std::string& path, const std::map<std::string, GemmTuning>& records);
// Adds or replaces tuning's record in the file at path (a corrupt file is replaced).
void save_gemm_tuning(const GemmTuning& tuning, const std::string& path = gemm_tuning_path());
// Removes device_key's record; returns whether there was one.
bool remove_gemm_tuning(const std::string& device_key, const std::string& path = gemm_tuning_path());
// device's record, if the file has one (a corrupt file throws Error).
std::optional<GemmTuning> find_gemm_tuning(const DeviceInfo& device, const std::string& path = gemm_tuning_path());

enum class GemmTuningStatus {
  Applied,          // the device's record was applied
  Shipped,          // no record: nerfcl's measured parameters for the device's class were applied (one line)
  Untuned,          // no record: CLBlast's defaults stay (one hint line per process)
  VersionMismatch,  // record made with another CLBlast version: defaults stay (one line)
  Corrupt,          // unreadable file or record: a warning, defaults stay
};

// Parameters measured for a class of devices and shipped with nerfcl (gemm_shipped_tuning.cpp, each
// with the measurement behind it), for devices that have no record of their own yet.
struct ShippedGemmTuning {
  std::string device_class;  // e.g. "PoCL CPU devices (CLBlast 1.5.3)"
  std::string measured_on;   // the device the search ran on
  GemmParameters parameters;
  GemmRouting routing;  // which transpose combinations run nerfcl's CPU kernel (cl/gemm_cpu.h)
};
// The shipped set for device's class with this CLBlast version, or nullopt when nerfcl ships none.
std::optional<ShippedGemmTuning> shipped_gemm_tuning(const DeviceInfo& device, const std::string& clblast_version);

// Call once after opening a context: overrides CLBlast's GEMM parameters and sets the GEMM routing
// with the device's record from gemm_tuning_path(), else with shipped_gemm_tuning() for its class,
// else leaves CLBlast's defaults (and CLBlast for every GEMM). Never throws for a bad file; messages go to log
// (nullptr: silent).
GemmTuningStatus apply_gemm_tuning(Context& ctx, std::ostream* log);
GemmTuningStatus apply_gemm_tuning(Context& ctx);  // logs to std::cerr

// ---------------------------------------------------------------------------------------------
// The benchmark (`nerfcl bench gemm`, bench/bench_gemm)

struct GemmBenchOptions {
  std::vector<WeightedGemmShape> shapes;  // empty: vanilla_gemm_shapes(rows)
  std::size_t rows = 65536;
  double target_s = 0.3;  // timing per shape and configuration
  bool untuned = true;    // also time CLBlast's defaults
  bool tuned = true;      // time with the cached tuning (skipped when the device has none)
  bool openblas =
      true;  // also time cblas_sgemm (where built with OpenBLAS), before and after each shape's CLBlast timing
  std::function<void(const std::string&)> progress;  // one line per measurement
};

struct GemmBenchRow {
  GemmShape shape;
  double count = 1.0;
  bool tuned = false;
  GemmTiming timing;
  double gflops = 0.0;  // from the minimum time
  // CPU devices: from the smallest process CPU time / compute units, the idle-machine estimate
  // that stays meaningful when other processes load the cores (0 on other devices).
  double cpu_gflops = 0.0;
  double openblas_gflops = 0.0;  // 0 when not measured
};

struct GemmBenchReport {
  std::string device, driver, clblast, pocl, git_revision, date;
  bool have_tuning = false;   // a tuned column was possible: a record, or a shipped set
  std::string tuning;         // what the tuned column ran ("" when nothing)
  std::string routing;        // its engines (GemmRouting::to_string)
  double load_average = 0.0;  // 1-minute load average of the machine when the report started
  std::string openblas_how;   // where OpenBLAS was timed (openblas_best_gflops)
  std::vector<GemmBenchRow> rows;
  nlohmann::json to_json() const;
  std::string format_table() const;  // one line per row plus weighted totals
};

// Whether cblas_sgemm is available (NERFCL_HAVE_CBLAS at build time).
bool have_openblas();
// Times C = A·B through OpenBLAS in this process (row-major, same shapes): cblas_sgemv where m or n is 1
// (what a BLAS user calls there), else cblas_sgemm; 0 without OpenBLAS.
GemmTiming time_openblas_gemm(const GemmShape& shape, double target_seconds);
// The best OpenBLAS GFLOP/s of each shape on this machine: timed in a child process (the
// nerfcl_blas_timer executable) whose environment lacks OPENBLAS_CORETYPE, OPENBLAS_L2_SIZE and
// GOTOBLAS_CORETYPE, which some environments set to hold OpenBLAS to older kernels and which it reads
// only when it loads. Falls back to this process (and says so in *how) when the timer is missing.
std::vector<double> openblas_best_gflops(const std::vector<GemmShape>& shapes, double target_seconds,
                                         std::string* how = nullptr);
// The timer's main: argv = target seconds, then one "m,n,k,trans_a,trans_b" per shape; prints one
// GFLOP/s per line.
int blas_timer_main(int argc, char** argv);

// Runs the benchmark; leaves the GEMM parameters as it found them.
GemmBenchReport run_gemm_bench(Context& ctx, const GemmBenchOptions& options);

// Build facts recorded in reports (every benchmark's result file carries them).
std::string nerfcl_git_revision();
std::string clblast_version_string();
std::string utc_timestamp();
// "3.1" from a PoCL platform's version string ("OpenCL 3.0 PoCL 3.1 ..."); "" on other platforms.
std::string pocl_version(const DeviceInfo& info);

}  // namespace nerfcl

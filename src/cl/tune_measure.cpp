// GEMM timing and verification (shared by the tuner, the benchmark and the tests), OpenBLAS
// timing where it is available, and the GEMM benchmark report.
#include <stdlib.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <optional>
#include <random>
#include <sstream>

#include "nerfcl/cl/gemm_tuning.h"
#include "nerfcl/util/parse_number.h"

#ifdef NERFCL_HAVE_CBLAS
#include <cblas.h>
#endif

#ifndef NERFCL_GIT_REVISION
#define NERFCL_GIT_REVISION "unknown"
#endif

namespace nerfcl {

namespace {

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// CPU seconds of this process, all threads (PoCL's workers included).
double cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

std::vector<float> uniform_values(std::size_t count, std::uint32_t seed) {
  std::mt19937 generator(seed);
  std::uniform_real_distribution<float> distribution(-1.0f, 1.0f);
  std::vector<float> values(count);
  for (float& v : values) v = distribution(generator);
  return values;
}

// Element (i, p) of op(A) and (p, j) of op(B) in row-major storage with leading dimensions.
inline double op_a(const std::vector<float>& a, bool trans, std::size_t offset, std::size_t ld, std::size_t i,
                   std::size_t p) {
  return trans ? a[offset + p * ld + i] : a[offset + i * ld + p];
}
inline double op_b(const std::vector<float>& b, bool trans, std::size_t offset, std::size_t ld, std::size_t p,
                   std::size_t j) {
  return trans ? b[offset + j * ld + p] : b[offset + p * ld + j];
}

GemmTiming summarise(std::vector<double> times, const std::vector<double>& cpu_times) {
  std::sort(times.begin(), times.end());
  GemmTiming t;
  t.cpu_min_s = *std::min_element(cpu_times.begin(), cpu_times.end());
  t.repetitions = static_cast<int>(times.size());
  t.min_s = times.front();
  const std::size_t h = times.size() / 2;
  t.median_s = times.size() % 2 ? times[h] : 0.5 * (times[h - 1] + times[h]);
  return t;
}

// Repeats run() (synchronous) to about target seconds after one warm-up call.
template <typename Run>
GemmTiming time_calls(Run run, double target_seconds, int min_reps, int max_reps) {
  run();  // warm-up: kernel builds, first-touch allocations
  std::vector<double> times, cpu_times;
  auto timed = [&] {
    const double cpu = cpu_seconds(), start = now_seconds();
    run();
    times.push_back(now_seconds() - start);
    cpu_times.push_back(cpu_seconds() - cpu);
  };
  timed();
  const double once = std::max(times.front(), 1e-7);
  const int reps = std::clamp(static_cast<int>(std::ceil(target_seconds / once)), min_reps, max_reps);
  for (int r = 1; r < reps; ++r) timed();
  return summarise(times, cpu_times);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Operands, timing, verification

GemmOperands::GemmOperands(Context& ctx, const std::vector<GemmShape>& shapes, std::uint32_t seed) : ctx_(ctx) {
  std::size_t a = 1, b = 1, c = 1;
  for (const GemmShape& s : shapes) {
    a = std::max(a, s.m * s.k);
    b = std::max(b, s.k * s.n);
    c = std::max(c, s.m * s.n);
  }
  host_a_ = uniform_values(a, seed);
  host_b_ = uniform_values(b, seed + 1);
  a_ = DeviceBuffer<float>(ctx, host_a_, "tune.a");
  b_ = DeviceBuffer<float>(ctx, host_b_, "tune.b");
  c_ = DeviceBuffer<float>(ctx, c, "tune.c");
}

void GemmOperands::run(const GemmShape& s) {
  gemm(ctx_, s.trans_a ? Transpose::Yes : Transpose::No, s.trans_b ? Transpose::Yes : Transpose::No, s.m, s.n, s.k,
       1.0f, a_, 0, s.trans_a ? s.m : s.k, b_, 0, s.trans_b ? s.k : s.n, 0.0f, c_, 0, s.n);
}

double GemmOperands::max_error(const GemmShape& s, std::size_t samples, std::uint32_t seed) {
  std::vector<float> c(s.m * s.n);
  c_.download(c.data(), c.size());
  const std::size_t lda = s.trans_a ? s.m : s.k, ldb = s.trans_b ? s.k : s.n;
  auto error_at = [&](std::size_t i, std::size_t j) {
    double sum = 0.0, magnitude = 0.0;
    for (std::size_t p = 0; p < s.k; ++p) {
      const double term = op_a(host_a_, s.trans_a, 0, lda, i, p) * op_b(host_b_, s.trans_b, 0, ldb, p, j);
      sum += term;
      magnitude += std::fabs(term);
    }
    const double got = c[i * s.n + j];
    if (!std::isfinite(got)) return std::numeric_limits<double>::infinity();
    return std::fabs(got - sum) / (magnitude + 1e-30);
  };
  double worst = 0.0;
  if (samples == 0 || samples >= s.m * s.n) {
    for (std::size_t i = 0; i < s.m; ++i)
      for (std::size_t j = 0; j < s.n; ++j) worst = std::max(worst, error_at(i, j));
    return worst;
  }
  // The last row and column sit in partial tiles, where wrong kernels fail first.
  worst = std::max({error_at(0, 0), error_at(s.m - 1, s.n - 1), error_at(s.m - 1, 0), error_at(0, s.n - 1)});
  std::mt19937 generator(seed);
  for (std::size_t t = 0; t < samples; ++t) {
    const std::size_t i = generator() % s.m, j = generator() % s.n;
    worst = std::max(worst, error_at(i, j));
  }
  return worst;
}

GemmTiming time_gemm(GemmOperands& operands, const GemmShape& shape, double target_seconds, int min_reps,
                     int max_reps) {
  return time_calls(
      [&] {
        operands.run(shape);
        operands.context().finish();
      },
      target_seconds, min_reps, max_reps);
}

std::string verify_gemm_small_shapes(Context& ctx, std::uint32_t seed) {
  struct Case {
    std::size_t m, n, k;
    bool ta, tb;
    std::size_t a_offset, b_offset, c_offset, lda_pad, ldb_pad, ldc_pad;
    float alpha, beta;
  };
  // Primes and off-by-one sizes so no dimension is a multiple of a tile; the three transpose
  // combinations of the network (forward NT, dX NN, dW TN); offsets and padded leading dimensions
  // as the column sub-blocks of the skip layers use; accumulation (beta = 1) as they do.
  const std::vector<Case> cases = {
      {1, 1, 1, false, true, 0, 0, 0, 0, 0, 0, 1.0f, 0.0f},
      {67, 129, 45, false, true, 3, 5, 7, 2, 1, 3, 0.75f, 0.0f},
      {130, 70, 33, false, false, 0, 9, 1, 0, 4, 0, 1.0f, 1.0f},
      {45, 67, 131, true, false, 2, 0, 0, 1, 0, 2, 1.0f, 0.5f},
      {129, 3, 63, false, true, 0, 0, 0, 0, 0, 0, 1.0f, 0.0f},
      {3, 128, 97, true, false, 0, 0, 0, 0, 0, 0, 1.0f, 0.0f},
      {200, 1, 65, false, true, 1, 1, 1, 0, 0, 0, -1.0f, 0.0f},
  };
  constexpr float kPoison = 1.2345678e30f;
  constexpr std::size_t kGuard = 17;
  std::uint32_t case_seed = seed;
  for (const Case& t : cases) {
    const std::size_t lda = (t.ta ? t.m : t.k) + t.lda_pad, ldb = (t.tb ? t.k : t.n) + t.ldb_pad, ldc = t.n + t.ldc_pad;
    const std::size_t a_rows = t.ta ? t.k : t.m, b_rows = t.tb ? t.n : t.k;
    const std::vector<float> a = uniform_values(t.a_offset + a_rows * lda, case_seed++);
    const std::vector<float> b = uniform_values(t.b_offset + b_rows * ldb, case_seed++);
    const std::size_t c_size = t.c_offset + t.m * ldc + kGuard;
    // beta = 0 must overwrite: poison shows entries left unwritten. beta != 0 reads real values.
    std::vector<float> c0 = uniform_values(c_size, case_seed++);
    if (t.beta == 0.0f)
      for (std::size_t i = 0; i < t.m; ++i)
        for (std::size_t j = 0; j < t.n; ++j) c0[t.c_offset + i * ldc + j] = kPoison;
    DeviceBuffer<float> da(ctx, a, "verify.a"), db(ctx, b, "verify.b"), dc(ctx, c0, "verify.c");
    gemm(ctx, t.ta ? Transpose::Yes : Transpose::No, t.tb ? Transpose::Yes : Transpose::No, t.m, t.n, t.k, t.alpha, da,
         t.a_offset, lda, db, t.b_offset, ldb, t.beta, dc, t.c_offset, ldc);
    const std::vector<float> c = dc.download();
    const GemmShape shape{t.m, t.n, t.k, t.ta, t.tb};
    for (std::size_t index = 0; index < c_size; ++index) {
      const bool inside = index >= t.c_offset && index < t.c_offset + t.m * ldc && (index - t.c_offset) % ldc < t.n;
      if (!inside) {
        if (c[index] != c0[index] && !(std::isnan(c[index]) && std::isnan(c0[index])))
          return shape.to_string() + ": element " + std::to_string(index) + " outside C was overwritten";
        continue;
      }
      const std::size_t i = (index - t.c_offset) / ldc, j = (index - t.c_offset) % ldc;
      double sum = 0.0, magnitude = 0.0;
      for (std::size_t p = 0; p < t.k; ++p) {
        const double term = op_a(a, t.ta, t.a_offset, lda, i, p) * op_b(b, t.tb, t.b_offset, ldb, p, j);
        sum += term;
        magnitude += std::fabs(term);
      }
      const double old = t.beta == 0.0f ? 0.0 : double(c0[index]);
      const double ref = double(t.alpha) * sum + double(t.beta) * old;
      const double scale = std::fabs(double(t.alpha)) * magnitude + std::fabs(double(t.beta) * old) + 1e-30;
      const double error = std::fabs(double(c[index]) - ref) / scale;
      // fp32 rounding over k ≤ 131 terms is ~1e-7 of the scale; 1e-5 leaves a wide margin.
      if (!(error <= 1e-5))
        return shape.to_string() + " (alpha " + std::to_string(t.alpha) + ", beta " + std::to_string(t.beta) + "): C[" +
               std::to_string(i) + "," + std::to_string(j) + "] = " + std::to_string(c[index]) + ", expected " +
               std::to_string(ref);
    }
  }
  return "";
}

// ---------------------------------------------------------------------------------------------
// OpenBLAS

bool have_openblas() {
#ifdef NERFCL_HAVE_CBLAS
  return true;
#else
  return false;
#endif
}

GemmTiming time_openblas_gemm(const GemmShape& s, double target_seconds) {
#ifdef NERFCL_HAVE_CBLAS
  const std::vector<float> a = uniform_values(s.m * s.k, 1), b = uniform_values(s.k * s.n, 2);
  std::vector<float> c(s.m * s.n);
  const int m = static_cast<int>(s.m), n = static_cast<int>(s.n), k = static_cast<int>(s.k);
  const int lda = static_cast<int>(s.trans_a ? s.m : s.k), ldb = static_cast<int>(s.trans_b ? s.k : s.n);
  if (s.n == 1)  // c = op(A) b: A is m x k (or k x m, transposed), b a vector of k
    return time_calls(
        [&] {
          cblas_sgemv(CblasRowMajor, s.trans_a ? CblasTrans : CblasNoTrans, s.trans_a ? k : m, s.trans_a ? m : k, 1.0f,
                      a.data(), lda, b.data(), 1, 0.0f, c.data(), 1);
        },
        target_seconds, 3, 1000);
  if (s.m == 1)  // c = a op(B), i.e. c = op(B)^T a: a a vector of k
    return time_calls(
        [&] {
          cblas_sgemv(CblasRowMajor, s.trans_b ? CblasNoTrans : CblasTrans, s.trans_b ? n : k, s.trans_b ? k : n, 1.0f,
                      b.data(), ldb, a.data(), 1, 0.0f, c.data(), 1);
        },
        target_seconds, 3, 1000);
  return time_calls(
      [&] {
        cblas_sgemm(CblasRowMajor, s.trans_a ? CblasTrans : CblasNoTrans, s.trans_b ? CblasTrans : CblasNoTrans, m, n,
                    k, 1.0f, a.data(), lda, b.data(), ldb, 0.0f, c.data(), n);
      },
      target_seconds, 3, 1000);
#else
  (void)s;
  (void)target_seconds;
  return GemmTiming{};
#endif
}

std::vector<double> openblas_best_gflops(const std::vector<GemmShape>& shapes, double target_seconds,
                                         std::string* how) {
  std::vector<double> gflops(shapes.size(), 0.0);
  if (!have_openblas()) return gflops;
#ifdef NERFCL_BLAS_TIMER
  const std::string timer = NERFCL_BLAS_TIMER;
  if (std::ifstream(timer).good()) {
    std::string command = "env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE -u GOTOBLAS_CORETYPE '" + timer + "' " +
                          std::to_string(target_seconds);
    for (const GemmShape& s : shapes)
      command += " " + std::to_string(s.m) + "," + std::to_string(s.n) + "," + std::to_string(s.k) + "," +
                 (s.trans_a ? "1" : "0") + "," + (s.trans_b ? "1" : "0");
    FILE* pipe = popen(command.c_str(), "r");
    require(pipe != nullptr, "cannot start " + timer);
    for (double& g : gflops)
      if (std::fscanf(pipe, "%lf", &g) != 1) g = 0.0;
    require(pclose(pipe) == 0, timer + " failed");
    if (how) *how = "child process without OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE";
    return gflops;
  }
#endif
  for (std::size_t i = 0; i < shapes.size(); ++i)
    gflops[i] = shapes[i].flops() / time_openblas_gemm(shapes[i], target_seconds).min_s * 1e-9;
  if (how) *how = "this process (environment inherited)";
  return gflops;
}

int blas_timer_main(int argc, char** argv) {
  if (argc < 2) return 2;
  const std::optional<double> target_text = parse_real(argv[1]);
  if (!target_text || !(*target_text > 0)) return 2;
  const double target = *target_text;
  for (int i = 2; i < argc; ++i) {
    unsigned long m = 0, n = 0, k = 0;
    int ta = 0, tb = 0;
    if (std::sscanf(argv[i], "%lu,%lu,%lu,%d,%d", &m, &n, &k, &ta, &tb) != 5) return 2;
    const GemmShape shape{m, n, k, ta != 0, tb != 0};
    std::printf("%.6f\n", shape.flops() / time_openblas_gemm(shape, target).min_s * 1e-9);
    std::fflush(stdout);
  }
  return 0;
}

// ---------------------------------------------------------------------------------------------
// The benchmark

std::string nerfcl_git_revision() { return NERFCL_GIT_REVISION; }

std::string pocl_version(const DeviceInfo& info) {
  const std::size_t at = info.platform_version.find("PoCL ");
  if (at == std::string::npos) return "";
  std::istringstream words(info.platform_version.substr(at + 5));
  std::string version;
  words >> version;
  return version;
}

GemmBenchReport run_gemm_bench(Context& ctx, const GemmBenchOptions& options) {
  const std::vector<WeightedGemmShape> shapes =
      options.shapes.empty() ? vanilla_gemm_shapes(options.rows) : options.shapes;
  GemmBenchReport report;
  report.device = ctx.info().device_name;
  report.driver = ctx.info().driver_version;
  report.clblast = clblast_version_string();
  report.pocl = pocl_version(ctx.info());
  report.git_revision = nerfcl_git_revision();
  report.date = utc_timestamp();
  double load[1] = {0.0};
  if (getloadavg(load, 1) == 1) report.load_average = load[0];

  GemmParameterGuard guard(ctx);
  std::vector<GemmShape> plain;
  for (const WeightedGemmShape& s : shapes) plain.push_back(s.shape);
  GemmOperands operands(ctx, plain);
  // OpenBLAS is timed in a child process with the environment a BLAS user would have (see
  // openblas_best_gflops), once before and once after the CLBlast configurations, keeping each shape's
  // better rate: on a shared or heat-limited machine speed drifts over a minute of benchmarking, and
  // whichever library ran first would otherwise be favoured.
  std::vector<double> openblas(shapes.size(), 0.0);
  const bool with_openblas = options.openblas && have_openblas();
  auto openblas_pass = [&]() {
    if (!with_openblas) return;
    const std::vector<double> rates = openblas_best_gflops(plain, options.target_s, &report.openblas_how);
    for (std::size_t i = 0; i < shapes.size(); ++i) {
      openblas[i] = std::max(openblas[i], rates[i]);
      if (options.progress)
        options.progress("openblas " + shapes[i].shape.to_string() + ": " + std::to_string(rates[i]) + " GFLOP/s");
    }
  };
  auto measure = [&](bool tuned, bool compare) {
    if (compare) openblas_pass();
    for (std::size_t i = 0; i < shapes.size(); ++i) {
      GemmBenchRow row;
      row.shape = shapes[i].shape;
      row.count = shapes[i].count;
      row.tuned = tuned;
      row.timing = time_gemm(operands, row.shape, options.target_s);
      row.gflops = row.shape.flops() / row.timing.min_s * 1e-9;
      if (ctx.info().is_cpu())
        row.cpu_gflops = row.shape.flops() / (row.timing.cpu_min_s / std::max(1u, ctx.info().compute_units)) * 1e-9;
      const double error = operands.max_error(row.shape, 64);
      if (!(error <= kGemmCheckTolerance))
        throw Error("GEMM " + row.shape.to_string() + (tuned ? " (tuned)" : " (CLBlast defaults)") +
                    " gives wrong results: normalised error " + std::to_string(error));
      if (options.progress)
        options.progress(std::string(tuned ? "tuned   " : "untuned ") + row.shape.to_string() + ": " +
                         std::to_string(row.gflops) + " GFLOP/s");
      report.rows.push_back(row);
    }
    if (compare) openblas_pass();
  };
  std::optional<GemmTuning> record;
  std::string path;
  try {
    path = gemm_tuning_path();
    record = find_gemm_tuning(ctx.info(), path);
  } catch (const Error& error) {
    // A corrupt file (or no folder for one): said once, with the path, and the tuned column runs what a
    // device without a record runs.
    record.reset();
    std::cerr << "nerfcl: warning: ignoring the GEMM tuning" << (path.empty() ? "" : " in " + path) << ": "
              << error.what() << "; the tuned column runs nerfcl's shipped choice, where there is one\n";
  }
  // The tuned column: the device's record, else what a fresh machine runs (nerfcl's shipped set).
  GemmParameters parameters;
  GemmRouting routing;
  if (record && record->clblast_version == clblast_version_string()) {
    report.tuning = "the device's tuning record (" + record->date + ")";
    parameters = record->parameters;
    routing = record->routing;
  } else if (const auto shipped = shipped_gemm_tuning(ctx.info(), clblast_version_string())) {
    report.tuning = "nerfcl's shipped set for " + shipped->device_class;
    parameters = shipped->parameters;
    routing = shipped->routing;
  }
  report.have_tuning = !report.tuning.empty();
  report.routing = routing.to_string();
  const bool tuned = options.tuned && report.have_tuning;
  if (tuned) {
    restore_default_gemm_parameters(ctx);
    override_gemm_parameters(ctx, parameters);
    set_gemm_routing(ctx, routing);
    measure(true, true);
  }
  if (options.untuned) {
    restore_default_gemm_parameters(ctx);
    set_gemm_routing(ctx, GemmRouting{});
    measure(false, !tuned);
  }
  if (!tuned && !options.untuned) openblas_pass();
  for (GemmBenchRow& row : report.rows)
    for (std::size_t i = 0; i < shapes.size(); ++i)
      if (shapes[i].shape == row.shape) row.openblas_gflops = openblas[i];
  return report;
}

nlohmann::json GemmBenchReport::to_json() const {
  nlohmann::json list = nlohmann::json::array();
  for (const GemmBenchRow& r : rows)
    list.push_back({{"m", r.shape.m},
                    {"n", r.shape.n},
                    {"k", r.shape.k},
                    {"trans_a", r.shape.trans_a},
                    {"trans_b", r.shape.trans_b},
                    {"count", r.count},
                    {"tuned", r.tuned},
                    {"gflops", r.gflops},
                    {"cpu_gflops", r.cpu_gflops > 0 ? nlohmann::json(r.cpu_gflops) : nlohmann::json()},
                    {"min_ms", r.timing.min_s * 1e3},
                    {"median_ms", r.timing.median_s * 1e3},
                    {"repetitions", r.timing.repetitions},
                    {"openblas_gflops", r.openblas_gflops > 0 ? nlohmann::json(r.openblas_gflops) : nlohmann::json()}});
  return {{"device", device},
          {"driver", driver},
          {"clblast", clblast},
          {"pocl", pocl.empty() ? nlohmann::json() : nlohmann::json(pocl)},
          {"git_revision", git_revision},
          {"date", date},
          {"load_average", load_average},
          {"openblas_timed_in", openblas_how},
          {"tuned_column", tuning},
          {"tuned_engines", routing},
          {"rows", list}};
}

std::string GemmBenchReport::format_table() const {
  // One line per shape: untuned / tuned / OpenBLAS GFLOP/s (from minimum wall times), tuned as a
  // share of OpenBLAS, and on CPU devices the CPU-time estimates of untuned and tuned.
  struct Line {
    GemmShape shape;
    double count = 0, untuned = 0, tuned = 0, openblas = 0, cpu_untuned = 0, cpu_tuned = 0;
  };
  std::vector<Line> lines;
  bool cpu = false;
  for (const GemmBenchRow& r : rows) {
    auto it = std::find_if(lines.begin(), lines.end(), [&](const Line& l) { return l.shape == r.shape; });
    if (it == lines.end()) it = lines.insert(lines.end(), Line{r.shape, r.count});
    (r.tuned ? it->tuned : it->untuned) = r.gflops;
    (r.tuned ? it->cpu_tuned : it->cpu_untuned) = r.cpu_gflops;
    it->openblas = r.openblas_gflops;
    cpu = cpu || r.cpu_gflops > 0;
  }
  auto cell = [](double v, int width) {
    std::ostringstream s;
    if (v > 0)
      s << std::fixed << std::setprecision(1) << v;
    else
      s << "-";
    std::string text = s.str();
    return std::string(text.size() < std::size_t(width) ? width - text.size() : 1, ' ') + text;
  };
  auto percent = [&](double part, double whole) {
    return part > 0 && whole > 0 ? cell(100.0 * part / whole, 9) + "%" : cell(0, 10);
  };
  std::ostringstream out;
  out << "device: " << device << " (driver " << driver << ", CLBlast " << clblast << "), load average " << std::fixed
      << std::setprecision(1) << load_average << "\n";
  if (!tuning.empty()) out << "tuned: " << tuning << "; engines " << routing << "\n";
  out << std::left << std::setw(32) << "shape (row-major), GFLOP/s" << std::right << std::setw(6) << "calls"
      << std::setw(10) << "untuned" << std::setw(10) << "tuned" << std::setw(10) << "OpenBLAS" << std::setw(10)
      << "tuned/OB";
  if (cpu) out << "  | CPU-time est.: untuned    tuned";
  out << "\n";
  double flops = 0, t_untuned = 0, t_tuned = 0, t_openblas = 0, c_untuned = 0, c_tuned = 0;
  auto seconds = [](double f, double gflops) { return gflops > 0 ? f / (gflops * 1e9) : 0.0; };
  for (const Line& l : lines) {
    out << std::left << std::setw(32) << l.shape.to_string() << std::right << std::setw(6) << l.count
        << cell(l.untuned, 10) << cell(l.tuned, 10) << cell(l.openblas, 10) << percent(l.tuned, l.openblas);
    if (cpu) out << "  |" << cell(l.cpu_untuned, 22) << cell(l.cpu_tuned, 9);
    out << "\n";
    const double f = l.shape.flops() * l.count;
    flops += f;
    t_untuned += seconds(f, l.untuned);
    t_tuned += seconds(f, l.tuned);
    t_openblas += seconds(f, l.openblas);
    c_untuned += seconds(f, l.cpu_untuned);
    c_tuned += seconds(f, l.cpu_tuned);
  }
  auto rate = [&](double t) { return t > 0 ? flops / t * 1e-9 : 0.0; };
  out << std::left << std::setw(32) << "one training step (weighted)" << std::right << std::setw(6) << ""
      << cell(rate(t_untuned), 10) << cell(rate(t_tuned), 10) << cell(rate(t_openblas), 10)
      << percent(rate(t_tuned), rate(t_openblas));
  if (cpu) out << "  |" << cell(rate(c_untuned), 22) << cell(rate(c_tuned), 9);
  out << "\n";
  auto ms = [](double t) {
    std::ostringstream s;
    if (t > 0)
      s << std::fixed << std::setprecision(1) << t * 1e3 << " ms";
    else
      s << "-";
    return s.str();
  };
  out << "GEMM time of one training step: untuned " << ms(t_untuned) << ", tuned " << ms(t_tuned) << ", OpenBLAS "
      << ms(t_openblas) << "\n";
  return out.str();
}

}  // namespace nerfcl

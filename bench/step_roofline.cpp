// Roofline accounting of a training step (see step_roofline.h).
#include "step_roofline.h"

#include <algorithm>
#include <chrono>
#include <cstdio>

#include "nerfcl/cl/gemm.h"

namespace nerfcl::bench {
namespace {

double seconds_of(Context& ctx, const std::function<void()>& work) {
  ctx.finish();
  const auto start = std::chrono::steady_clock::now();
  work();
  ctx.finish();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

FieldWork operator*(double n, const FieldWork& w) { return {n * w.flops, n * w.bytes}; }
FieldWork operator+(const FieldWork& a, const FieldWork& b) { return {a.flops + b.flops, a.bytes + b.bytes}; }

}  // namespace

DeviceLimits measure_device_limits(Context& ctx) {
  DeviceLimits limits;
  const std::size_t max_alloc = static_cast<std::size_t>(ctx.info().max_allocation);
  // GEMM: the largest square of 512, 1024 or 2048 whose operands fit; best of 3 after one warm-up
  // (which also builds CLBlast's kernel for the current parameters).
  std::size_t n = 2048;
  while (n > 512 && n * n * sizeof(float) > max_alloc / 2) n /= 2;
  DeviceBuffer<float> a(ctx, n * n, "limits.a"), b(ctx, n * n, "limits.b"), c(ctx, n * n, "limits.c");
  a.fill(0.5f);
  b.fill(0.25f);
  double best = 1e30;
  for (int rep = 0; rep < 4; ++rep) {
    const double s = seconds_of(
        ctx, [&] { gemm(ctx, Transpose::No, Transpose::No, n, n, n, 1.0f, a, 0, n, b, 0, n, 0.0f, c, 0, n); });
    if (rep > 0) best = std::min(best, s);
  }
  limits.gemm_size = n;
  limits.gemm_flops_per_second = 2.0 * double(n) * double(n) * double(n) / best;
  // Bandwidth: a device-side copy of 256 MiB (or what the allocation limit allows), read + written.
  const std::size_t count = std::min<std::size_t>(64u << 20, max_alloc / sizeof(float) / 2);
  DeviceBuffer<float> from(ctx, count, "limits.from"), to(ctx, count, "limits.to");
  from.fill(1.0f);
  best = 1e30;
  for (int rep = 0; rep < 6; ++rep) {
    const double s = seconds_of(ctx, [&] { to.copy_from(from, count); });
    if (rep > 0) best = std::min(best, s);
  }
  limits.copy_bytes = count * sizeof(float);
  limits.bytes_per_second = 2.0 * double(limits.copy_bytes) / best;
  return limits;
}

std::map<std::string, FieldWork> phase_work(const TrainConfig& config, NerfPipeline& pipeline,
                                            const StepCounts& counts) {
  std::map<std::string, FieldWork> work;
  RadianceField& coarse = pipeline.coarse_field();
  const double rays = counts.rays;
  // Per ray: the batch gather (pixel ids, the target colour over its background) and the ray itself
  // (camera read, origin + direction written): ~30 flops, ~64 B.
  work["rays + batch"] = {30.0 * rays, 64.0 * rays};
  // Loss: prediction and target read, gradient written (3 floats each), a tree reduction.
  work["loss"] = {6.0 * 3.0 * rays, 36.0 * rays};
  // Adam: p, g, m, v read and p, m, v written per parameter; ~12 flops (a sqrt, a division).
  double parameters = double(coarse.parameter_count());
  if (pipeline.fine_field()) parameters += double(pipeline.fine_field()->parameter_count());
  work["optimizer"] = {12.0 * parameters, 28.0 * parameters};
  // Composite forward per sample: sigma, rgb, delta, t read, weight written; ~25 flops (an exp).
  // Backward: the same read again with the weights and per-ray gradients, dσ and drgb written.
  const FieldWork composite_sample{25.0, 28.0}, composite_backward_sample{40.0, 44.0};
  const FieldWork composite_ray{10.0, 20.0};  // colour, depth, opacity written per ray
  if (MarchPass* march = pipeline.march_pass()) {
    const double kept = counts.field_samples, marched = counts.marched_samples;
    // Clip (ray read, two depths written), then per marched sample: points, directions, t, delta written
    // (32 B) and a grid byte probed; the scan of the per-ray counts (two passes of 4 B per ray).
    work["march"] = {20.0 * rays + 30.0 * marched, 40.0 * rays + 33.0 * marched};
    if (config.early_termination > 0)
      work["early termination"] = marched * coarse.density_work() + FieldWork{10.0 * marched, 40.0 * marched};
    work["field forward"] = kept * coarse.forward_work();
    work["composite"] = kept * composite_sample + rays * composite_ray;
    work["composite backward"] = kept * composite_backward_sample + rays * composite_ray;
    work["field backward"] = kept * coarse.backward_work();
    // Grid updates: the probed cells' density, and every cell's decayed maximum read and written
    // (4 + 4 B) with its occupancy bit.
    const double cells = double(march->grid().cells());
    work["occupancy update"] =
        counts.probes * coarse.density_work() + counts.grid_updates * FieldWork{4.0 * cells, 9.0 * cells};
    return work;
  }
  const double coarse_samples = rays * config.coarse_samples;
  const double fine_samples = pipeline.fine_field() ? rays * config.samples_per_ray_fine() : 0.0;
  // Sampling: t read (and for stratified samples written), points, directions, delta written.
  work["sampling"] = {10.0 * (coarse_samples + fine_samples), 36.0 * (coarse_samples + fine_samples)};
  work["coarse field forward"] = coarse_samples * coarse.forward_work();
  work["composite"] =
      (coarse_samples + fine_samples) * composite_sample + (pipeline.fine_field() ? 2 : 1) * rays * composite_ray;
  work["composite backward"] = (coarse_samples + fine_samples) * composite_backward_sample +
                               (pipeline.fine_field() ? 2 : 1) * rays * composite_ray;
  work["field backward"] = coarse_samples * coarse.backward_work();
  if (RadianceField* fine = pipeline.fine_field()) {
    work["fine field forward"] = fine_samples * fine->forward_work();
    work["field backward"] = work["field backward"] + fine_samples * fine->backward_work();
    // Importance sampling per ray: weights read, a CDF, N_f inverse-CDF searches (log2 N_c steps),
    // then the merge of N_c + N_f depths (read twice, written once).
    const double nc = config.coarse_samples, nf = config.fine_samples;
    work["importance sampling"] = {rays * (3.0 * nc + nf * 12.0 + 2.0 * (nc + nf)),
                                   rays * 4.0 * (2.0 * nc + 3.0 * (nc + nf))};
  }
  return work;
}

std::vector<RooflineRow> roofline(const std::vector<std::string>& phases, const std::map<std::string, double>& ms,
                                  const std::map<std::string, FieldWork>& work, const DeviceLimits& limits) {
  std::vector<RooflineRow> rows;
  for (const std::string& phase : phases) {
    RooflineRow row;
    row.phase = phase;
    row.ms = ms.at(phase);
    const auto found = work.find(phase);
    if (found != work.end()) {
      row.flops = found->second.flops;
      row.bytes = found->second.bytes;
      const double compute_ms = 1e3 * row.flops / limits.gemm_flops_per_second;
      const double memory_ms = 1e3 * row.bytes / limits.bytes_per_second;
      row.limit_ms = std::max(compute_ms, memory_ms);
      row.bound = compute_ms >= memory_ms ? "compute" : "memory";
    }
    rows.push_back(row);
  }
  return rows;
}

void print_roofline(const std::vector<RooflineRow>& rows, const DeviceLimits& limits, double step_ms) {
  std::printf("limits: SGEMM %.1f GFLOP/s (%zu^3), copy bandwidth %.1f GB/s (%zu MiB read + written)\n",
              limits.gemm_flops_per_second * 1e-9, limits.gemm_size, limits.bytes_per_second * 1e-9,
              limits.copy_bytes >> 20);
  std::printf("%-22s %9s %6s %9s %9s %8s %7s %8s %9s %7s\n", "phase", "ms/step", "share", "MFLOP", "MB", "GFLOP/s",
              "GB/s", "bound", "limit ms", "of lim");
  double limit_total = 0.0;
  for (const RooflineRow& r : rows) {
    if (r.bound.empty()) {
      std::printf("%-22s %9.2f %5.1f%% %9s %9s %8s %7s %8s %9s %7s\n", r.phase.c_str(), r.ms, 100.0 * r.ms / step_ms,
                  "-", "-", "-", "-", "-", "-", "-");
      continue;
    }
    limit_total += r.limit_ms;
    std::printf("%-22s %9.2f %5.1f%% %9.2f %9.2f %8.2f %7.2f %8s %9.3f %6.1f%%\n", r.phase.c_str(), r.ms,
                100.0 * r.ms / step_ms, r.flops * 1e-6, r.bytes * 1e-6, r.flops / (r.ms * 1e-3) * 1e-9,
                r.bytes / (r.ms * 1e-3) * 1e-9, r.bound.c_str(), r.limit_ms, 100.0 * r.fraction_of_limit());
  }
  std::printf("%-22s %9.2f %6s %9s %9s %8s %7s %8s %9.3f %6.1f%%\n", "step", step_ms, "", "", "", "", "", "",
              limit_total, 100.0 * limit_total / step_ms);
}

nlohmann::json roofline_json(const std::vector<RooflineRow>& rows, const DeviceLimits& limits) {
  nlohmann::json json;
  json["gemm_gflops"] = limits.gemm_flops_per_second * 1e-9;
  json["gemm_size"] = limits.gemm_size;
  json["bandwidth_gbs"] = limits.bytes_per_second * 1e-9;
  json["copy_bytes"] = limits.copy_bytes;
  json["phases"] = nlohmann::json::array();
  for (const RooflineRow& r : rows) {
    nlohmann::json row = {{"phase", r.phase}, {"ms", r.ms}};
    if (!r.bound.empty()) {
      row["mflop"] = r.flops * 1e-6;
      row["mb"] = r.bytes * 1e-6;
      row["bound"] = r.bound;
      row["limit_ms"] = r.limit_ms;
      row["fraction_of_limit"] = r.fraction_of_limit();
    }
    json["phases"].push_back(row);
  }
  return json;
}

}  // namespace nerfcl::bench

// The roofline of one training step: per phase of `nerfcl bench step`, the FLOPs and device bytes the
// step's kernels do (the field's FieldWork, each render kernel's stated traffic) and the time the
// device's measured limits allow for them, max(FLOPs / GEMM rate, bytes / bandwidth).
#pragma once

#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "nerfcl/train/pipeline.h"

namespace nerfcl::bench {

// What this device sustains, measured: the best SGEMM rate (CLBlast, square, as tuned) and the best
// buffer-copy bandwidth (bytes read + written per second).
struct DeviceLimits {
  double gemm_flops_per_second = 0.0;
  std::size_t gemm_size = 0;  // m = n = k of the measured GEMM
  double bytes_per_second = 0.0;
  std::size_t copy_bytes = 0;  // size of the copied buffer
};
// Sizes shrink to fit the device's allocation limit; a few seconds in all.
DeviceLimits measure_device_limits(Context& ctx);

// Per-step means over the timed steps.
struct StepCounts {
  double rays = 0.0;             // rays rendered (skipping may render a prefix of the batch)
  double marched_samples = 0.0;  // skipping: samples the march emitted
  double field_samples = 0.0;    // skipping: samples the full field evaluated (after early termination)
  double probes = 0.0;           // skipping: grid-update density queries
  double grid_updates = 0.0;     // skipping: grid updates (each rewrites every cell)
};

// The work of each phase a step of this pipeline marks, per step (phases with no model are absent).
std::map<std::string, FieldWork> phase_work(const TrainConfig& config, NerfPipeline& pipeline,
                                            const StepCounts& counts);

// One row per phase: ms, FLOPs, bytes, achieved rates, the bound (compute or memory), the limit's time
// and the fraction of the limit reached (limit time / measured time). Printed and as JSON.
struct RooflineRow {
  std::string phase;
  double ms = 0.0, flops = 0.0, bytes = 0.0, limit_ms = 0.0;
  std::string bound;  // "compute" or "memory" (which limit sets limit_ms); "" when the phase has no model
  double fraction_of_limit() const { return ms > 0 ? limit_ms / ms : 0.0; }
};
std::vector<RooflineRow> roofline(const std::vector<std::string>& phases, const std::map<std::string, double>& ms,
                                  const std::map<std::string, FieldWork>& work, const DeviceLimits& limits);
void print_roofline(const std::vector<RooflineRow>& rows, const DeviceLimits& limits, double step_ms);
nlohmann::json roofline_json(const std::vector<RooflineRow>& rows, const DeviceLimits& limits);

}  // namespace nerfcl::bench

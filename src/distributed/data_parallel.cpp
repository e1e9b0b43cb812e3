// Gradient sums, ray totals and the occupancy-probe split of data-parallel training (see data_parallel.h).
#include "nerfcl/distributed/data_parallel.h"

#include <chrono>

namespace nerfcl {
namespace {
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }
}  // namespace

std::size_t DataParallel::total_rays(std::size_t local_rays) {
  if (alone()) return local_rays;
  const auto start = Clock::now();
  std::vector<std::int64_t> count{static_cast<std::int64_t>(local_rays)};
  comm_.sum_exact(count);
  sync_seconds_ += seconds_since(start);
  return static_cast<std::size_t>(count[0]);
}

bool DataParallel::sum_gradients(RadianceField& field, bool has_gradient) {
  if (alone()) return has_gradient;
  const auto start = Clock::now();
  std::vector<std::int64_t> any{has_gradient ? 1 : 0};
  comm_.sum_exact(any);
  wait_seconds_ += seconds_since(start);
  if (any[0] == 0) {
    sync_seconds_ += seconds_since(start);
    return false;
  }
  const GradientArrays arrays = field.gradient_arrays();
  // Floats: every range staged into one host vector, summed in rank order, written back.
  std::size_t floats = 0;
  for (const auto& range : arrays.floats) floats += range.count;
  host_floats_.resize(floats);
  std::size_t at = 0;
  for (const auto& range : arrays.floats) {
    if (has_gradient)
      range.buffer->download(host_floats_.data() + at, range.count, range.offset);
    else
      std::fill(host_floats_.begin() + at, host_floats_.begin() + at + range.count, 0.0f);
    at += range.count;
  }
  comm_.sum_in_rank_order(host_floats_);
  at = 0;
  for (const auto& range : arrays.floats) {
    range.buffer->upload(host_floats_.data() + at, range.count, range.offset);
    at += range.count;
  }
  // Fixed point and flags: one exact integer sum (a flag's sum is non-zero when any rank set it).
  std::size_t integers = arrays.flags.size();
  for (const auto* buffer : arrays.fixed) integers += buffer->size();
  host_fixed_.assign(integers, 0);
  at = 0;
  for (const auto* buffer : arrays.fixed) {
    if (has_gradient) buffer->download(reinterpret_cast<cl_long*>(host_fixed_.data() + at), buffer->size());
    at += buffer->size();
  }
  for (auto* flag : arrays.flags) {
    cl_uint value = 0;
    if (has_gradient) flag->download(&value, 1);
    host_fixed_[at++] = value != 0 ? 1 : 0;
  }
  const bool in_range = comm_.sum_exact(host_fixed_);
  at = 0;
  for (auto* buffer : arrays.fixed) {
    buffer->upload(reinterpret_cast<const cl_long*>(host_fixed_.data() + at), buffer->size());
    at += buffer->size();
  }
  for (auto* flag : arrays.flags) {
    const cl_uint value = (host_fixed_[at++] != 0 || !in_range) ? 1u : 0u;
    flag->upload(&value, 1);
  }
  field.gradients_summed();
  const double n = size();
  gradient_bytes_ += 2.0 * (n - 1.0) / n * (double(floats) * sizeof(float) + double(integers) * sizeof(std::int64_t));
  sync_seconds_ += seconds_since(start);
  return true;
}

ProbeSplit DataParallel::probe_split() {
  if (alone()) return {};
  ProbeSplit split;
  split.range = [this](std::size_t probed) {
    const Slice slice = split_by_rank(probed, rank(), size(), weights_);
    return std::make_pair(slice.first, slice.count);
  };
  split.share = [this](const std::vector<float>& mine) {
    const auto start = Clock::now();
    std::vector<float> all = comm_.gather_all(mine);
    sync_seconds_ += seconds_since(start);
    return all;
  };
  if (mixed_devices_)
    split.agree = [this](std::vector<std::uint8_t>& grid) {
      const auto start = Clock::now();
      comm_.broadcast(grid, 0);
      sync_seconds_ += seconds_since(start);
    };
  return split;
}

}  // namespace nerfcl

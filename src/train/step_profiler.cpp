// StepProfiler: queue-synchronised phase timing.
#include "nerfcl/train/step_profiler.h"

namespace nerfcl {

void StepProfiler::start() {
  ctx_.finish();
  last_ = std::chrono::steady_clock::now();
}

void StepProfiler::mark(const std::string& phase) {
  ctx_.finish();
  const auto now = std::chrono::steady_clock::now();
  if (!seconds_.count(phase)) order_.push_back(phase);
  seconds_[phase] += std::chrono::duration<double>(now - last_).count();
  last_ = now;
}

double StepProfiler::seconds(const std::string& phase) const {
  auto it = seconds_.find(phase);
  return it == seconds_.end() ? 0.0 : it->second;
}

double StepProfiler::total_seconds() const {
  double total = 0;
  for (const auto& entry : seconds_) total += entry.second;
  return total;
}

void StepProfiler::reset() {
  seconds_.clear();
  order_.clear();
}

}  // namespace nerfcl

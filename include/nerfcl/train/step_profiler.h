// Per-phase timing of a training step (for `nerfcl bench step`): each mark() waits for the device
// queue and charges the time since the previous mark to the named phase. Without a profiler the
// pipeline never synchronises.
#pragma once

#include <chrono>
#include <map>
#include <string>
#include <vector>

#include "nerfcl/cl/context.h"

namespace nerfcl {

class StepProfiler {
 public:
  explicit StepProfiler(Context& ctx) : ctx_(ctx) {}
  void start();                         // waits for the queue, starts the clock
  void mark(const std::string& phase);  // waits for the queue, adds the time since the last mark
  const std::vector<std::string>& phases() const { return order_; }  // first-seen order
  double seconds(const std::string& phase) const;
  double total_seconds() const;
  void reset();

 private:
  Context& ctx_;
  std::chrono::steady_clock::time_point last_;
  std::map<std::string, double> seconds_;
  std::vector<std::string> order_;
};

}  // namespace nerfcl

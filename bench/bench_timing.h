// Shared timing harness of the standalone benchmarks: warm-up, then queue-synchronised repetitions.
#pragma once

#include <algorithm>
#include <chrono>
#include <functional>
#include <string>
#include <vector>

#include "nerfcl/cl/context.h"

namespace nerfcl::bench {

struct Timing {
  double min = 0, median = 0;
  int reps = 0;
};

// Runs fn (which enqueues work) once to warm up (program builds, workspace growth excluded), then
// repeats until target_seconds have passed (at least min_reps times, at most 1000); each repetition
// ends with finish(), so times are device completion times.
inline Timing measure(Context& ctx, const std::function<void()>& fn, double target_seconds, int min_reps = 3) {
  using clock = std::chrono::steady_clock;
  fn();
  ctx.finish();
  std::vector<double> times;
  const auto start = clock::now();
  while (int(times.size()) < min_reps || std::chrono::duration<double>(clock::now() - start).count() < target_seconds) {
    const auto t0 = clock::now();
    fn();
    ctx.finish();
    times.push_back(std::chrono::duration<double>(clock::now() - t0).count());
    if (times.size() >= 1000) break;
  }
  std::sort(times.begin(), times.end());
  return Timing{times.front(), times[times.size() / 2], int(times.size())};
}

// Value of "--name VALUE" on the command line, or fallback.
inline std::string arg(int argc, char** argv, const std::string& name, const std::string& fallback) {
  for (int i = 1; i + 1 < argc; ++i)
    if (argv[i] == name) return argv[i + 1];
  return fallback;
}

}  // namespace nerfcl::bench

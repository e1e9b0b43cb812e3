// Training progress display: a redrawn bar on a terminal, plain periodic lines otherwise.
#pragma once

#include <cstdint>
#include <string>

namespace nerfcl {

class ProgressDisplay {
 public:
  // total_steps may be 0 when only a time budget bounds the run (ETA then comes from the budget).
  // silent: prints nothing at all (the ranks of a data-parallel run other than rank 0).
  ProgressDisplay(std::int64_t total_steps, double time_budget, bool allow_bar, bool silent = false);
  // Called every step; redraws at most ~5 times a second on a terminal, prints a line every
  // log_every steps otherwise.
  void update(std::int64_t step, double elapsed_seconds, double rays_per_second, double loss, double psnr,
              std::int64_t log_every);
  // A message on its own line (clears the bar first).
  void message(const std::string& text);
  void finish();

 private:
  std::int64_t total_;
  double budget_;
  bool bar_;
  bool silent_;
  double last_draw_ = -1.0;
  bool drawn_ = false;
};

// "1h02m", "3m12s", "45s".
std::string format_duration(double seconds);

}  // namespace nerfcl

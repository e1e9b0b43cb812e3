// Progress bar / log lines for training.
#include "nerfcl/train/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace nerfcl {

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  const long s = static_cast<long>(seconds + 0.5);
  char text[32];
  if (s >= 3600)
    std::snprintf(text, sizeof(text), "%ldh%02ldm", s / 3600, (s / 60) % 60);
  else if (s >= 60)
    std::snprintf(text, sizeof(text), "%ldm%02lds", s / 60, s % 60);
  else
    std::snprintf(text, sizeof(text), "%lds", s);
  return text;
}

ProgressDisplay::ProgressDisplay(std::int64_t total_steps, double time_budget, bool allow_bar, bool silent)
    : total_(total_steps), budget_(time_budget), bar_(allow_bar && isatty(STDERR_FILENO) && !silent), silent_(silent) {}

void ProgressDisplay::update(std::int64_t step, double elapsed, double rays_per_second, double loss, double psnr,
                             std::int64_t log_every) {
  if (silent_) return;
  double fraction = total_ > 0 ? double(step) / double(total_) : 0.0;
  if (budget_ > 0) fraction = std::max(fraction, elapsed / budget_);
  fraction = std::min(fraction, 1.0);
  const double eta = fraction > 0 ? elapsed * (1.0 - fraction) / fraction : NAN;
  char stats[200];
  std::snprintf(stats, sizeof(stats), "step %lld%s | %.0f rays/s | loss %.5f | psnr %.2f | %s elapsed, ETA %s",
                static_cast<long long>(step),
                total_ > 0 ? ("/" + std::to_string(static_cast<long long>(total_))).c_str() : "", rays_per_second, loss,
                psnr, format_duration(elapsed).c_str(), format_duration(eta).c_str());
  if (bar_) {
    if (elapsed - last_draw_ < 0.2 && step % log_every != 0) return;
    last_draw_ = elapsed;
    const int width = 24, filled = static_cast<int>(fraction * width);
    std::fprintf(stderr, "\r[%s%s] %3.0f%% %s\033[K", std::string(static_cast<std::size_t>(filled), '#').c_str(),
                 std::string(static_cast<std::size_t>(width - filled), '.').c_str(), fraction * 100.0, stats);
    std::fflush(stderr);
    drawn_ = true;
  } else if (step % log_every == 0) {
    std::fprintf(stderr, "%s\n", stats);
  }
}

void ProgressDisplay::message(const std::string& text) {
  if (silent_) return;
  if (bar_ && drawn_) std::fprintf(stderr, "\r\033[K");
  std::fprintf(stderr, "%s\n", text.c_str());
  drawn_ = false;
}

void ProgressDisplay::finish() {
  if (bar_ && drawn_) std::fprintf(stderr, "\n");
  drawn_ = false;
}

}  // namespace nerfcl

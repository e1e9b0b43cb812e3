// StopSignals (see stop_signals.h).
#include "nerfcl/util/stop_signals.h"

#include <unistd.h>

#include <atomic>
#include <csignal>

namespace nerfcl {
namespace {
std::atomic<int> g_stop_signal{0};
// exchange on a lock-free atomic and _exit are async-signal-safe.
extern "C" void on_stop_signal(int signal) {
  if (g_stop_signal.exchange(signal) != 0) _exit(128 + signal);
}
}  // namespace

StopSignals::StopSignals() {
  g_stop_signal.store(0);
  old_int_ = std::signal(SIGINT, on_stop_signal);
  old_term_ = std::signal(SIGTERM, on_stop_signal);
}

StopSignals::~StopSignals() {
  std::signal(SIGINT, old_int_);
  std::signal(SIGTERM, old_term_);
}

int StopSignals::requested() { return g_stop_signal.load(); }

}  // namespace nerfcl

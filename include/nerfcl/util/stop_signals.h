// SIGINT / SIGTERM as a request to stop cleanly: while a StopSignals lives, the first signal is
// recorded for the loop to see (finish the unit of work, save, return 128 + signal); a second one exits
// at once. Nothing on disk is ever half-written, because every file is replaced by rename only.
#pragma once

namespace nerfcl {

class StopSignals {
 public:
  StopSignals();   // installs the handlers and clears any earlier request
  ~StopSignals();  // restores the handlers it replaced
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

  // The signal that asked to stop (SIGINT, SIGTERM), or 0.
  static int requested();

 private:
  void (*old_int_)(int);
  void (*old_term_)(int);
};

}  // namespace nerfcl

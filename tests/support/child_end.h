// How a child process ended, from waitpid's status: an exit with a code, or death by a signal. A stop
// handled by the program's own handler exits 128 + n; a death by signal n, with no handler, is another
// result, though a shell prints both as 128 + n: the tests tell them apart.
#pragma once

#include <sys/wait.h>

#include <ostream>
#include <string>

namespace nerfcl::testing {

struct ChildEnd {
  bool signaled = false;  // killed by a signal (no exit code)
  int code = -1;          // the exit code, when it exited
  int signal = 0;         // the signal that killed it, when signaled

  bool exited_with(int exit_code) const { return !signaled && code == exit_code; }
  bool killed_by(int signal_number) const { return signaled && signal == signal_number; }
  std::string describe() const {
    return signaled ? "killed by signal " + std::to_string(signal) : "exited with " + std::to_string(code);
  }
};

inline ChildEnd child_end(int wait_status) {
  ChildEnd end;
  if (WIFSIGNALED(wait_status)) {
    end.signaled = true;
    end.signal = WTERMSIG(wait_status);
  } else if (WIFEXITED(wait_status)) {
    end.code = WEXITSTATUS(wait_status);
  }
  return end;
}

inline std::ostream& operator<<(std::ostream& out, const ChildEnd& end) { return out << end.describe(); }

}  // namespace nerfcl::testing

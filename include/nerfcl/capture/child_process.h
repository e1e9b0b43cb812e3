// Running the external tools of `nerfcl process` (colmap, ffmpeg, ffprobe) as child processes: found on
// PATH first, started with posix_spawn (no shell), their stdout and stderr captured in a log file.
#pragma once

#include <string>
#include <vector>

namespace nerfcl {

// The first executable file `program` in the colon-separated folder list `search_path` (an empty entry is
// the current folder, as the shell reads PATH); empty when there is none.
std::string find_on_path(const std::string& program, const std::string& search_path);
// The process's PATH ("" when unset).
std::string current_search_path();

struct ChildOutcome {
  int exit_code = -1;    // the child's exit status, or -1 when a signal ended it
  int signal = 0;        // the signal that ended it, else 0
  bool stopped = false;  // a StopSignals request arrived: the child was sent SIGTERM and waited for
  bool succeeded() const { return exit_code == 0 && signal == 0 && !stopped; }
};

// Runs executable (a full path) with arguments (argv[1...]), stdin from /dev/null, stdout and stderr
// appended to log_path, and the environment of this process plus `environment` entries ("NAME=value",
// each replacing a variable of that name). Waits for it; while it runs, a StopSignals request
// (util/stop_signals.h) is passed on as SIGTERM. Throws Error when it cannot be started.
ChildOutcome run_child(const std::string& executable, const std::vector<std::string>& arguments,
                       const std::string& log_path, const std::vector<std::string>& environment = {});

// How an outcome reads in an error message: "exited with status 3", "was killed by signal 9 (Killed)".
std::string describe_outcome(const ChildOutcome& outcome);

// The last `lines` lines of a text file, each indented by two spaces (empty when it cannot be read).
std::string file_tail(const std::string& path, int lines);

}  // namespace nerfcl

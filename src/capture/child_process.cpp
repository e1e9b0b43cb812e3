// Child processes of `nerfcl process` (see child_process.h).
#include "nerfcl/capture/child_process.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <thread>

#include "nerfcl/util/error.h"
#include "nerfcl/util/stop_signals.h"

extern char** environ;

namespace nerfcl {
namespace {

bool is_executable_file(const std::string& path) {
  struct stat info {};
  return ::stat(path.c_str(), &info) == 0 && S_ISREG(info.st_mode) && ::access(path.c_str(), X_OK) == 0;
}

// This process's environment with the given "NAME=value" entries replacing (or adding) their names.
std::vector<std::string> merged_environment(const std::vector<std::string>& overrides) {
  std::vector<std::string> out;
  for (char** entry = environ; entry && *entry; ++entry) {
    const std::string text = *entry;
    const std::string name = text.substr(0, text.find('='));
    bool replaced = false;
    for (const std::string& o : overrides) replaced = replaced || o.substr(0, o.find('=')) == name;
    if (!replaced) out.push_back(text);
  }
  out.insert(out.end(), overrides.begin(), overrides.end());
  return out;
}

std::vector<char*> pointers_of(std::vector<std::string>& strings) {
  std::vector<char*> out;
  for (std::string& s : strings) out.push_back(s.data());
  out.push_back(nullptr);
  return out;
}

}  // namespace

std::string current_search_path() {
  const char* path = std::getenv("PATH");
  return path ? path : "";
}

std::string find_on_path(const std::string& program, const std::string& search_path) {
  if (program.empty()) return "";
  if (program.find('/') != std::string::npos) return is_executable_file(program) ? program : "";
  std::size_t start = 0;
  while (start <= search_path.size()) {
    const std::size_t end = std::min(search_path.find(':', start), search_path.size());
    const std::string folder = search_path.substr(start, end - start);
    const std::string candidate = (folder.empty() ? std::string(".") : folder) + "/" + program;
    if (is_executable_file(candidate)) return candidate;
    start = end + 1;
  }
  return "";
}

ChildOutcome run_child(const std::string& executable, const std::vector<std::string>& arguments,
                       const std::string& log_path, const std::vector<std::string>& environment) {
  posix_spawn_file_actions_t actions;
  if (posix_spawn_file_actions_init(&actions) != 0) throw Error("cannot prepare to start '" + executable + "'");
  struct ActionsGuard {
    posix_spawn_file_actions_t* actions;
    ~ActionsGuard() { posix_spawn_file_actions_destroy(actions); }
  } guard{&actions};
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);

  std::vector<std::string> argv_strings{executable};
  argv_strings.insert(argv_strings.end(), arguments.begin(), arguments.end());
  std::vector<std::string> env_strings = merged_environment(environment);
  std::vector<char*> argv = pointers_of(argv_strings), envp = pointers_of(env_strings);
  pid_t pid = 0;
  const int started = posix_spawn(&pid, executable.c_str(), &actions, nullptr, argv.data(), envp.data());
  if (started != 0) throw Error("cannot start '" + executable + "': " + std::strerror(started));

  ChildOutcome outcome;
  int status = 0;
  // Polled rather than blocked on, so that a stop request reaches the child while it runs.
  for (;;) {
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) break;
    if (done < 0 && errno != EINTR) throw Error("cannot wait for '" + executable + "': " + std::strerror(errno));
    if (StopSignals::requested() && !outcome.stopped) {
      outcome.stopped = true;
      ::kill(pid, SIGTERM);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (WIFEXITED(status)) outcome.exit_code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) outcome.signal = WTERMSIG(status);
  return outcome;
}

std::string describe_outcome(const ChildOutcome& outcome) {
  if (outcome.stopped) return "was stopped on request";
  if (outcome.signal != 0)
    return "was killed by signal " + std::to_string(outcome.signal) + " (" + strsignal(outcome.signal) + ")";
  return "exited with status " + std::to_string(outcome.exit_code);
}

std::string file_tail(const std::string& path, int lines) {
  std::ifstream file(path);
  std::deque<std::string> kept;
  std::string line;
  while (std::getline(file, line)) {
    // Progress updates rewrite a line after carriage returns: keep what the last one left.
    while (!line.empty() && line.back() == '\r') line.pop_back();
    const std::size_t cr = line.rfind('\r');
    if (cr != std::string::npos) line = line.substr(cr + 1);
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    kept.push_back(line);
    if (static_cast<int>(kept.size()) > lines) kept.pop_front();
  }
  std::string out;
  for (const std::string& l : kept) out += "  " + l + "\n";
  return out;
}

}  // namespace nerfcl

// DIR/train.lock (see run_lock.h).
#include "nerfcl/train/run_lock.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {
// The pid stored in a lock file, or -1 when it holds none.
long read_owner(const std::string& path) {
  std::ifstream file(path);
  long pid = -1;
  if (!(file >> pid) || pid <= 0) return -1;
  return pid;
}
// kill(pid, 0) succeeds (or fails with EPERM) exactly when the process exists.
bool process_alive(long pid) { return pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM); }
}  // namespace

RunLock::RunLock(const std::string& folder) : path_((std::filesystem::path(folder) / kRunLockFile).string()) {
  for (int attempt = 0; attempt < 2; ++attempt) {
    const int fd = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd >= 0) {
      const std::string text = std::to_string(::getpid()) + "\n";
      const bool written = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size());
      const bool closed = ::close(fd) == 0;
      if (!written || !closed) {
        ::unlink(path_.c_str());
        throw Error("cannot write the run lock '" + path_ + "': " + std::strerror(errno));
      }
      return;
    }
    if (errno != EEXIST) throw Error("cannot create the run lock '" + path_ + "': " + std::strerror(errno));
    const long owner = read_owner(path_);
    if (owner == ::getpid() || process_alive(owner))
      throw Error("'" + folder + "' is in use by a live training run (pid " + std::to_string(owner) + ", " + path_ +
                  "); wait for it, stop it, or choose another --out");
    ::unlink(path_.c_str());  // stale: its owner is gone (killed, crashed, power loss)
  }
  throw Error("cannot take the run lock '" + path_ + "' (another process keeps recreating it)");
}

RunLock::~RunLock() { ::unlink(path_.c_str()); }

int RunLock::remove_stale_temporaries() const {
  namespace fs = std::filesystem;
  int removed = 0;
  std::error_code error;
  for (const fs::directory_entry& entry : fs::directory_iterator(fs::path(path_).parent_path(), error)) {
    const std::string name = entry.path().filename().string();
    const std::size_t at = name.rfind(".tmp.");
    if (at == std::string::npos || !entry.is_regular_file(error)) continue;
    const std::string digits = name.substr(at + 5);
    if (digits.empty() || digits.find_first_not_of("0123456789") != std::string::npos) continue;
    const long pid = std::stol(digits);
    if (pid == ::getpid() || process_alive(pid)) continue;
    if (fs::remove(entry.path(), error)) ++removed;
  }
  return removed;
}

}  // namespace nerfcl

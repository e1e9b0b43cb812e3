// The lock a training run holds on its model folder: DIR/train.lock, created exclusively and holding
// the owner's pid, so a second `nerfcl train` into the folder of a live run is refused instead of
// interleaving checkpoints. A lock left by a process that no longer exists is taken over.
#pragma once

#include <string>

namespace nerfcl {

constexpr const char* kRunLockFile = "train.lock";

class RunLock {
 public:
  // Takes DIR/train.lock; throws Error naming the folder and the live owner's pid when it is held.
  explicit RunLock(const std::string& folder);
  ~RunLock();  // removes the lock (never throws)
  RunLock(const RunLock&) = delete;
  RunLock& operator=(const RunLock&) = delete;

  // Removes the temporaries (NAME.tmp.<pid>, write_file_atomic's) that processes no longer alive left in
  // the folder, as a kill during a write does; returns how many. Safe only while the lock is held.
  int remove_stale_temporaries() const;

 private:
  std::string path_;
};

}  // namespace nerfcl

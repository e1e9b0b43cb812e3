// The one exception type of nerfcl: library code throws it, only main() catches it and exits non-zero.
#pragma once

#include <stdexcept>
#include <string>

namespace nerfcl {

// Error carries a complete, user-facing message (what failed, where, and why).
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

// A buffer the device cannot hold (over CL_DEVICE_MAX_MEM_ALLOC_SIZE, or past its global memory with
// the buffers already allocated): callers that can work in smaller pieces catch it and retry.
class DeviceMemoryError : public Error {
 public:
  explicit DeviceMemoryError(const std::string& message) : Error(message) {}
};

// Throws Error with message when condition is false. Used for argument and shape validation.
inline void require(bool condition, const std::string& message) {
  if (!condition) throw Error(message);
}

}  // namespace nerfcl

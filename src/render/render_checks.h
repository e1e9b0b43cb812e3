// Argument checks shared by the render routines (private to src/render and src/nn): buffer sizes
// and 32-bit index ranges, each error naming the routine and the buffer.
#pragma once

#include <cstdint>
#include <string>

#include "nerfcl/cl/buffer.h"
#include "nerfcl/util/error.h"

namespace nerfcl::detail {

// Throws unless buffer holds at least needed elements.
template <typename T>
void require_size(const char* routine, const DeviceBuffer<T>& buffer, std::size_t needed) {
  if (buffer.size() < needed)
    throw Error(std::string(routine) + ": buffer '" + buffer.name() + "' has " + std::to_string(buffer.size()) +
                " elements, needs " + std::to_string(needed));
}

// Kernels index with 32-bit uints: throws unless count fits.
inline cl_uint to_uint(const char* routine, const char* what, std::size_t count) {
  if (count > UINT32_MAX)
    throw Error(std::string(routine) + ": " + what + " = " + std::to_string(count) + " exceeds the 32-bit index range");
  return static_cast<cl_uint>(count);
}

}  // namespace nerfcl::detail

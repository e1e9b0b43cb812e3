// Row-major matrix views into device buffers: element (r, c) lives at buffer[offset + r·ld + c].
// Views let a layer read a column block of a wider matrix (concatenation without copies) and let
// GEMMs address sub-blocks through offset and leading dimension. The row count travels separately.
#pragma once

#include <cstddef>

#include "nerfcl/cl/buffer.h"

namespace nerfcl {

// Read-only view.
struct MatrixRef {
  const DeviceBuffer<float>* buffer = nullptr;
  std::size_t offset = 0;  // element index of (0, 0)
  std::size_t cols = 0;
  std::size_t ld = 0;  // leading dimension (row stride in elements), ≥ cols

  // Elements a view of rows rows spans in its buffer, counted from index 0 (for bounds checks).
  std::size_t end(std::size_t rows) const { return rows == 0 ? 0 : offset + (rows - 1) * ld + cols; }
};

// Writable view.
struct MutableMatrixRef {
  DeviceBuffer<float>* buffer = nullptr;
  std::size_t offset = 0;
  std::size_t cols = 0;
  std::size_t ld = 0;

  operator MatrixRef() const { return MatrixRef{buffer, offset, cols, ld}; }
  std::size_t end(std::size_t rows) const { return rows == 0 ? 0 : offset + (rows - 1) * ld + cols; }
};

// A dense [rows, cols] matrix at the start of buffer (ld = cols), or a column block when ld > cols.
inline MatrixRef matrix(const DeviceBuffer<float>& buffer, std::size_t cols, std::size_t offset = 0,
                        std::size_t ld = 0) {
  return MatrixRef{&buffer, offset, cols, ld == 0 ? cols : ld};
}
inline MutableMatrixRef mutable_matrix(DeviceBuffer<float>& buffer, std::size_t cols, std::size_t offset = 0,
                                       std::size_t ld = 0) {
  return MutableMatrixRef{&buffer, offset, cols, ld == 0 ? cols : ld};
}

}  // namespace nerfcl

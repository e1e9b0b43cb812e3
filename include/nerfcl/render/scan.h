// Device exclusive prefix sum of uint counts (per-ray sample counts -> packed offsets, selected
// cells -> compacted indices) without host round trips; the total lands in the last element.
#pragma once

#include <cstddef>
#include <vector>

#include "nerfcl/cl/context.h"

namespace nerfcl {

// Block totals of every level of the scan, grown on demand and reused across calls.
struct ScanWorkspace {
  std::vector<DeviceBuffer<cl_uint>> levels;
};

// Elements one work-group scans (work-group size x items per work-item of kernels/render/scan.cl).
std::size_t scan_block_elements(const Context& context);

// out[i] = sum_{j<i} in[j] for i = 0 .. n, so out[n] is the total (out needs n + 1 elements, in n; n may
// be 0, giving out[0] = 0). in and out may be the same buffer when it holds n + 1 elements. Sums wrap
// modulo 2^32: callers keep totals below 2^32. Enqueued only (no host synchronisation).
void scan_exclusive(Context& context, const DeviceBuffer<cl_uint>& in, std::size_t n, DeviceBuffer<cl_uint>& out,
                    ScanWorkspace& workspace);

// Reads out[n] after a scan_exclusive of n elements: the one host read a caller makes to size a batch.
cl_uint scan_total(const DeviceBuffer<cl_uint>& out, std::size_t n);

}  // namespace nerfcl

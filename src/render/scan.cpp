// Host routine of kernels/render/scan.cl: recursive block scan (scan blocks, scan block totals, add).
#include "nerfcl/render/scan.h"

#include <string>

#include "render_checks.h"

namespace nerfcl {

namespace {

// Work-group size and items per work-item of scan_blocks. 128 x 8 (or a smaller power-of-two group where
// the device allows less): one block covers 1024 elements, so 2^21 occupancy cells need three levels
// (2048 -> 2 -> 1 blocks).
constexpr std::size_t kScanPreferredGroup = 128;
constexpr std::size_t kScanItems = 8;

std::size_t scan_group(const Context& context) { return context.group_size_for(kScanPreferredGroup); }

Defines scan_defines(const Context& context) {
  return {{"NERFCL_SCAN_WG", std::to_string(scan_group(context))}, {"NERFCL_SCAN_ITEMS", std::to_string(kScanItems)}};
}

std::size_t blocks_of(const Context& context, std::size_t n) {
  const std::size_t block = scan_block_elements(context);
  return (n + block - 1) / block;
}

// Scans in[0 .. n_in) into out[0 .. n_out) (n_out = n_in or n_in + 1) with block totals in
// workspace.levels[level] (allocated by scan_exclusive before the recursion, so references stay valid).
void scan_level(Context& context, const DeviceBuffer<cl_uint>& in, std::size_t n_in, DeviceBuffer<cl_uint>& out,
                std::size_t n_out, ScanWorkspace& workspace, std::size_t level) {
  const std::size_t blocks = blocks_of(context, n_out);
  const std::size_t group = scan_group(context);
  DeviceBuffer<cl_uint>& sums = workspace.levels[level];
  context.run(context.kernel("render/scan.cl", "scan_blocks", scan_defines(context)), {blocks * group, group}, in,
              static_cast<cl_uint>(n_in), static_cast<cl_uint>(n_out), out, sums);
  if (blocks == 1) return;
  // The block totals, scanned in place, become each block's offset.
  scan_level(context, sums, blocks, sums, blocks, workspace, level + 1);
  context.run(context.kernel("render/scan.cl", "scan_add", scan_defines(context)),
              {n_out, context.default_local_size()}, out, static_cast<cl_uint>(n_out), sums);
}

}  // namespace

std::size_t scan_block_elements(const Context& context) { return scan_group(context) * kScanItems; }

void scan_exclusive(Context& context, const DeviceBuffer<cl_uint>& in, std::size_t n, DeviceBuffer<cl_uint>& out,
                    ScanWorkspace& workspace) {
  const char* routine = "scan_exclusive";
  detail::to_uint(routine, "n + 1", n + 1);
  detail::require_size(routine, in, n);
  detail::require_size(routine, out, n + 1);
  // One level per recursion: block totals of n + 1, of those, ... down to a single block.
  std::size_t level = 0;
  for (std::size_t count = n + 1;; ++level) {
    const std::size_t blocks = blocks_of(context, count);
    if (workspace.levels.size() <= level) workspace.levels.emplace_back();
    DeviceBuffer<cl_uint>& sums = workspace.levels[level];
    if (sums.size() < blocks) sums = DeviceBuffer<cl_uint>(context, blocks, "scan.block_sums." + std::to_string(level));
    if (blocks == 1) break;
    count = blocks;
  }
  scan_level(context, in, n, out, n + 1, workspace, 0);
}

cl_uint scan_total(const DeviceBuffer<cl_uint>& out, std::size_t n) {
  cl_uint total = 0;
  out.download(&total, 1, n);
  return total;
}

}  // namespace nerfcl

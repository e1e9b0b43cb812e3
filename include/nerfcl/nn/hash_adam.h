// The hash table's sparse Adam step (lazy Adam, kernels/nn/hash_adam.cl): each step updates only the
// table entries its gradient touched, reading the backward's fixed-point sums directly, so a step's
// table work scales with its samples, not with the table (a 2^19-entry, 16-level table is 12 M floats:
// a dense step reads and writes every one of them several times).
#pragma once

#include <optional>

#include "nerfcl/cl/context.h"
#include "nerfcl/nn/adam.h"
#include "nerfcl/nn/hash_grid.h"

namespace nerfcl {

// The touched entries of one backward and the update that consumes them. With the owned backward
// (HashGrid::uses_owned_sums) each of the grid's L·S work-items lists the entries it touched (marks
// keep each entry in its list once; list (l, p) has room for every entry of level l in stripe p); the
// other backwards keep no lists, and the update walks the whole table. Either way the update touches
// exactly the entries whose summed gradient is non-zero (hash_adam.cl), and leaves the accumulator,
// the marks and the lists clear for the next backward.
class HashTableAdam {
 public:
  HashTableAdam(Context& ctx, const HashGrid& grid);

  // Buffers the owned backward writes (HashGrid::backward_sparse).
  DeviceBuffer<cl_uchar>& marks() { return marks_; }
  DeviceBuffer<cl_uint>& entries() { return entries_; }
  DeviceBuffer<cl_uint>& segments() { return segments_; }
  DeviceBuffer<cl_uint>& counts() { return counts_; }
  bool lists_kept() const { return lists_kept_; }

  // A backward filled the accumulator (listed: its lists name every touched entry).
  void accumulated(bool listed);
  // The accumulator was replaced by sums over data-parallel ranks: the lists are this rank's alone, so
  // the next update walks the whole table.
  void drop_lists() { listed_ = false; }
  // True when a backward's sums await an update (a second backward must clear them first).
  bool pending() const { return pending_; }
  // Clears the accumulator, marks and lists of an update that will not come.
  void discard(HashGrid& grid);

  // The update of params[table_offset, + table floats) with adam's moments, at the step adam.step() has
  // just taken (its count and coefficients) and learning rate lr. Adam's own groups must not cover it.
  void step(HashGrid& grid, DeviceBuffer<float>& params, std::size_t table_offset, Adam& adam, float lr);

  // status flags of adam.cl (1: non-finite gradient, 2: non-finite update) since the last clear.
  std::optional<AdamNonFinite> non_finite() const;
  void clear_non_finite() { status_.fill(0u); }

 private:
  Context& ctx_;
  bool lists_kept_ = false;  // the grid's backward is the owned one
  std::size_t list_count_ = 0;
  DeviceBuffer<cl_uchar> marks_;             // [table entries] 1 while listed
  DeviceBuffer<cl_uint> entries_;            // the lists, back to back
  DeviceBuffer<cl_uint> segments_, counts_;  // [L·S] first slot and length of each list
  DeviceBuffer<cl_uint> status_;             // [1]
  bool pending_ = false, listed_ = false;
};

}  // namespace nerfcl

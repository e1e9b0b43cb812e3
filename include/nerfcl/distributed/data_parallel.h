// Data-parallel training over the ranks of a Communicator: each rank renders its slice of the step's
// global batch, the ranks add their gradients (host-staged: no collective library takes OpenCL
// buffers) and every rank applies the same Adam update, so the parameters stay identical without a
// broadcast. Alone (one rank) every call here returns at once and changes nothing.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "nerfcl/distributed/communicator.h"
#include "nerfcl/nn/field.h"
#include "nerfcl/render/occupancy_grid.h"

namespace nerfcl {

class DataParallel {
 public:
  explicit DataParallel(Communicator& comm) : comm_(comm) {}

  Communicator& comm() { return comm_; }
  int rank() const { return comm_.rank(); }
  int size() const { return comm_.size(); }
  bool alone() const { return comm_.size() == 1; }

  // This rank's rays [first, first + count) of a global batch, split by the weights (equal when empty;
  // set_weights balances devices of different speed). The union over ranks is the global batch.
  Slice batch_share(std::size_t global_rays) const { return split_by_rank(global_rays, rank(), size(), weights_); }
  void set_weights(std::vector<double> weights) { weights_ = std::move(weights); }
  const std::vector<double>& weights() const { return weights_; }

  // Rays every rank rendered this step (a skipping pass renders the prefix that fits its samples); the
  // loss is their mean, so this rank's loss gradient is scaled by local / total.
  std::size_t total_rays(std::size_t local_rays);

  // Replaces the field's gradient_arrays() by their sums over ranks (rank-ordered float sums, exact
  // fixed-point sums, flags ORed; an int64 overflow of the fixed point sets the flag, as one device's
  // overflow does), then field.gradients_summed(). has_gradient: this rank's backward ran (false: its
  // batch had no samples, and it adds zeros). Returns false when no rank had a gradient: nobody steps.
  bool sum_gradients(RadianceField& field, bool has_gradient);

  // Splits an occupancy grid's probes over the ranks (same weights as the batch); with mixed devices,
  // every update ends with rank 0's grid on every rank.
  ProbeSplit probe_split();
  // The ranks run on different kinds of device (set before probe_split() is taken).
  void set_mixed_devices(bool mixed) { mixed_devices_ = mixed; }
  bool mixed_devices() const { return mixed_devices_; }

  // Seconds spent in this object's collectives and their host staging, and bytes of gradient this rank
  // has sent (per sum, its share of a rank-ordered allreduce: 2 (N-1)/N of the gradient).
  // wait_seconds is the part spent in the first, one-number collective of each gradient sum: waiting for
  // the slowest rank to finish its backward (load imbalance), not moving gradients.
  double sync_seconds() const { return sync_seconds_; }
  double wait_seconds() const { return wait_seconds_; }
  double gradient_bytes_sent() const { return gradient_bytes_; }

 private:
  Communicator& comm_;
  std::vector<double> weights_;
  bool mixed_devices_ = false;
  double sync_seconds_ = 0.0, wait_seconds_ = 0.0, gradient_bytes_ = 0.0;
  std::vector<float> host_floats_;
  std::vector<std::int64_t> host_fixed_;
};

}  // namespace nerfcl

// What the ranks of a data-parallel run agree on besides gradients: each step's loss over the global
// batch, the stop decision and the training clock (every rank must take the same branch, or one
// waits in a collective forever), and, at checkpoints, that the replicas still hold the same weights.
#pragma once

#include <cstdint>
#include <string>

#include "nerfcl/distributed/communicator.h"
#include "nerfcl/train/checkpoint.h"

namespace nerfcl {

// One rank's view of a finished step.
struct StepLocal {
  double loss = 0.0, mse = 0.0;  // means over this rank's rendered rays
  std::size_t rays = 0;          // rays it rendered
  double seconds = 0.0;          // its wall time for the step
  bool non_finite = false;       // its optimiser flagged a non-finite gradient or parameter
};

// The same over all ranks: ray-weighted mean loss and mse (rank-ordered sums), total rays, the slowest
// rank's seconds (every rank's clock advances alike), any rank's flag. (Stop signals are agreed at the
// top of each step, agree_max.)
StepLocal reduce_step(Communicator& comm, const StepLocal& local);

// Any rank's value (the largest): e.g. a stop signal or a flag, so that every rank takes the same branch.
int agree_max(Communicator& comm, int value);

// FNV-1a over every array of a checkpoint (names and values): equal on every rank while the replicas agree.
std::uint64_t checkpoint_digest(const Checkpoint& checkpoint);
// FNV-1a of a text (a device's cache key, say).
std::uint64_t text_digest(const std::string& text);
// True when every rank's digest equals every other's (one collective).
bool replicas_agree(Communicator& comm, std::uint64_t digest);
// Replaces checkpoint's arrays and byte arrays by the writer's (rank 0), same names on every rank: the
// repair when replicas drifted apart.
void adopt_writer_state(Communicator& comm, Checkpoint& checkpoint);

}  // namespace nerfcl

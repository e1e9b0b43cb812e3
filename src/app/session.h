// What every compute command does first: open the selected OpenCL device and apply its saved GEMM
// tuning (one hint line when the device has none); and, for the commands that run data-parallel
// (train, eval, render), this process's ranks.
#pragma once

#include <memory>
#include <string>

#include "nerfcl/cl/context.h"
#include "nerfcl/distributed/communicator.h"

namespace nerfcl::app {

std::unique_ptr<Context> open_device(const std::string& selector);

// This process's communicator: MPI_COMM_WORLD under mpirun (MPI is initialised on the first call),
// else one process. Lives until exit.
Communicator& process_ranks();
// After an error on one rank of several: ends them all (their collectives would wait forever).
void end_ranks_on_error(int exit_code);

// The device of rank comm.rank(): the rank-th entry of a comma-separated selector list ("0,1",
// "GPU,CPU"); a single selector for every rank; with none (and no NERFCL_DEVICE), the rank-th GPU, or
// the first CPU when there are fewer GPUs than ranks. Says which device each rank took.
std::unique_ptr<Context> open_rank_device(const std::string& selector, Communicator& comm);

}  // namespace nerfcl::app

// The communicator of a process started by mpirun / mpiexec (MPI_COMM_WORLD), and the choice between
// it and a one-process run: a plain `nerfcl train` never initialises MPI, so it costs nothing.
#pragma once

#include <memory>

#include "nerfcl/distributed/communicator.h"

namespace nerfcl {

// True when a launcher started this process as one of several MPI ranks: the first world size it
// exports (Open MPI's OMPI_COMM_WORLD_SIZE, MPICH / Hydra's PMI_SIZE or MPI_LOCALNRANKS, Slurm's
// SLURM_NTASKS) is above 1.
bool launched_by_mpi();

// MPI_COMM_WORLD when launched_by_mpi() (MPI_Init here, MPI_Finalize when the communicator is
// destroyed), else the one-process communicator. Throws Error under mpirun in a build without MPI.
std::unique_ptr<Communicator> make_process_communicator(int* argc, char*** argv);

}  // namespace nerfcl

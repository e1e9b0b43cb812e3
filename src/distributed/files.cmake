# distributed/: data-parallel training over MPI. The communicator interface, the one-process
# communicator and the data-parallel step (gradient sums, ray totals, occupancy-probe split) are in the
# core library; MPI itself (mpi_communicator.cpp) only in the executable and the MPI tests, so a plain
# run never initialises it. `nerfcl bench scale` times 1, 2, ... ranks.
list(APPEND NERFCL_SOURCES src/distributed/communicator.cpp src/distributed/data_parallel.cpp)
set(NERFCL_MPI_SOURCES src/distributed/mpi_communicator.cpp)
list(APPEND NERFCL_TESTS tests/distributed/test_data_parallel.cpp tests/distributed/test_mpi_training.cpp)
list(APPEND NERFCL_TEST_AREAS distributed)
list(APPEND NERFCL_APP_SOURCES src/app/bench_scale.cpp)

// MPI_COMM_WORLD behind Communicator. The rank-ordered sum is a reduce-scatter by hand: element range j
// goes to rank j (MPI_Alltoallv), which adds the ranks' copies in rank order, then every range comes
// back to everyone (MPI_Allgatherv): 2 (N-1)/N of the data in and out per rank, as a ring allreduce,
// but with an addition order fixed by the ranks rather than by the MPI library's algorithm choice.
#include "nerfcl/distributed/mpi_communicator.h"

#include <cstdlib>
#include <limits>

#include "nerfcl/util/build_variant.h"
#include "nerfcl/util/error.h"

#ifdef NERFCL_WITH_MPI
#include <mpi.h>
#endif

namespace nerfcl {

bool launched_by_mpi() {
  // The world size a launcher exports: a run of one rank (mpirun -np 1, srun -n1, a child process of an
  // MPI job that inherited the variables) is a plain run.
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "MPI_LOCALNRANKS", "SLURM_NTASKS"})
    if (const char* value = std::getenv(name)) return std::atol(value) > 1;
  return false;
}

#ifdef NERFCL_WITH_MPI
namespace {

void check_mpi(int code, const char* call) {
  if (code == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int length = 0;
  MPI_Error_string(code, text, &length);
  throw Error(std::string(call) + " failed: " + std::string(text, static_cast<std::size_t>(length)));
}
#define NERFCL_MPI(call) check_mpi((call), #call)

template <class T>
MPI_Datatype mpi_type();
template <>
MPI_Datatype mpi_type<float>() {
  return MPI_FLOAT;
}
template <>
MPI_Datatype mpi_type<double>() {
  return MPI_DOUBLE;
}
template <>
MPI_Datatype mpi_type<std::int64_t>() {
  return MPI_INT64_T;
}

class MpiWorld final : public Communicator {
 public:
  MpiWorld(int* argc, char*** argv) {
    int initialised = 0;
    NERFCL_MPI(MPI_Initialized(&initialised));
    if (!initialised) NERFCL_MPI(MPI_Init(argc, argv));
    NERFCL_MPI(MPI_Comm_rank(MPI_COMM_WORLD, &rank_));
    NERFCL_MPI(MPI_Comm_size(MPI_COMM_WORLD, &size_));
    // Errors come back as codes (thrown as Error) instead of aborting inside the library.
    NERFCL_MPI(MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN));
  }
  ~MpiWorld() override {
    int finalised = 0;
    MPI_Finalized(&finalised);
    if (!finalised) MPI_Finalize();
  }
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  std::string describe() const override {
    char version[MPI_MAX_LIBRARY_VERSION_STRING];
    int length = 0;
    MPI_Get_library_version(version, &length);
    std::string library(version, static_cast<std::size_t>(length));
    if (const auto comma = library.find(','); comma != std::string::npos) library.resize(comma);
    return "MPI rank " + std::to_string(rank_) + " of " + std::to_string(size_) + " (" + library + ")";
  }

  void sum_in_rank_order(std::vector<float>& data) override {
    ordered(data, [](float a, float b) { return a + b; });
  }
  void sum_in_rank_order(std::vector<double>& data) override {
    ordered(data, [](double a, double b) { return a + b; });
  }
  bool sum_exact(std::vector<std::int64_t>& data) override {
    int overflow = 0;
    ordered(data, [&overflow](std::int64_t a, std::int64_t b) {
      std::int64_t sum = 0;
      if (__builtin_add_overflow(a, b, &sum)) overflow = 1;
      return sum;
    });
    int any = 0;
    NERFCL_MPI(MPI_Allreduce(&overflow, &any, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD));
    return any == 0;
  }
  void max(std::vector<double>& data) override {
    NERFCL_MPI(
        MPI_Allreduce(MPI_IN_PLACE, data.data(), static_cast<int>(data.size()), MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD));
  }
  std::vector<float> gather_all(const std::vector<float>& mine) override {
    const int count = checked_int(mine.size());
    std::vector<int> counts(static_cast<std::size_t>(size_)), displs(static_cast<std::size_t>(size_));
    NERFCL_MPI(MPI_Allgather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, MPI_COMM_WORLD));
    std::size_t total = 0;
    for (int r = 0; r < size_; ++r) {
      displs[r] = checked_int(total);
      total += static_cast<std::size_t>(counts[r]);
    }
    std::vector<float> all(total);
    NERFCL_MPI(MPI_Allgatherv(mine.data(), count, MPI_FLOAT, all.data(), counts.data(), displs.data(), MPI_FLOAT,
                              MPI_COMM_WORLD));
    return all;
  }
  void broadcast(std::vector<std::uint8_t>& bytes, int root) override {
    unsigned long long size = bytes.size();
    NERFCL_MPI(MPI_Bcast(&size, 1, MPI_UNSIGNED_LONG_LONG, root, MPI_COMM_WORLD));
    bytes.resize(static_cast<std::size_t>(size));
    NERFCL_MPI(MPI_Bcast(bytes.data(), checked_int(bytes.size()), MPI_BYTE, root, MPI_COMM_WORLD));
  }
  std::vector<std::vector<std::uint8_t>> gather_to_root(const std::vector<std::uint8_t>& mine, int root) override {
    const int count = checked_int(mine.size());
    std::vector<int> counts(static_cast<std::size_t>(size_)), displs(static_cast<std::size_t>(size_));
    NERFCL_MPI(MPI_Gather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, root, MPI_COMM_WORLD));
    std::size_t total = 0;
    if (rank_ == root)
      for (int r = 0; r < size_; ++r) {
        displs[r] = checked_int(total);
        total += static_cast<std::size_t>(counts[r]);
      }
    std::vector<std::uint8_t> all(total);
    NERFCL_MPI(MPI_Gatherv(mine.data(), count, MPI_BYTE, all.data(), counts.data(), displs.data(), MPI_BYTE, root,
                           MPI_COMM_WORLD));
    std::vector<std::vector<std::uint8_t>> parts;
    if (rank_ != root) return parts;
    for (int r = 0; r < size_; ++r) parts.emplace_back(all.begin() + displs[r], all.begin() + displs[r] + counts[r]);
    return parts;
  }
  void abort_all(int exit_code) override { MPI_Abort(MPI_COMM_WORLD, exit_code); }

 private:
  int rank_ = 0, size_ = 1;

  static int checked_int(std::size_t n) {
    require(n <= static_cast<std::size_t>(std::numeric_limits<int>::max()),
            "MPI message of " + std::to_string(n) + " elements exceeds MPI's int counts");
    return static_cast<int>(n);
  }

  // Range j = [n j / N, n (j+1) / N) is added up by rank j in rank order, then shared.
  template <class T, class Add>
  void ordered(std::vector<T>& data, Add add) {
    if (size_ == 1) return;
    const std::size_t n = data.size(), ranks = static_cast<std::size_t>(size_);
    auto bound = [&](std::size_t j) { return n * j / ranks; };
    std::vector<int> send_counts(ranks), send_displs(ranks), recv_counts(ranks), recv_displs(ranks);
    const std::size_t mine = bound(rank_ + 1) - bound(rank_);
    for (std::size_t j = 0; j < ranks; ++j) {
      send_counts[j] = checked_int(bound(j + 1) - bound(j));
      send_displs[j] = checked_int(bound(j));
      recv_counts[j] = checked_int(mine);
      recv_displs[j] = checked_int(j * mine);
    }
    std::vector<T> copies(mine * ranks);
    NERFCL_MPI(MPI_Alltoallv(data.data(), send_counts.data(), send_displs.data(), mpi_type<T>(), copies.data(),
                             recv_counts.data(), recv_displs.data(), mpi_type<T>(), MPI_COMM_WORLD));
    std::vector<T> reduced(copies.begin(), copies.begin() + static_cast<std::ptrdiff_t>(mine));
    for (std::size_t r = 1; r < ranks; ++r)
      for (std::size_t i = 0; i < mine; ++i) reduced[i] = add(reduced[i], copies[r * mine + i]);
    NERFCL_MPI(MPI_Allgatherv(reduced.data(), checked_int(mine), mpi_type<T>(), data.data(), send_counts.data(),
                              send_displs.data(), mpi_type<T>(), MPI_COMM_WORLD));
  }
};

}  // namespace

std::unique_ptr<Communicator> make_process_communicator(int* argc, char*** argv) {
  if (!launched_by_mpi()) return make_single_process();
  return std::make_unique<MpiWorld>(argc, argv);
}

#else

std::unique_ptr<Communicator> make_process_communicator(int*, char***) {
  if (launched_by_mpi() && kLeanBuild)
    throw Error(std::string("this lean nerfcl has no MPI but was started by mpirun: data-parallel runs need ") +
                kFullBuild);
  if (launched_by_mpi())
    throw Error("this nerfcl was built without MPI (install libopenmpi-dev and rebuild) but was started by mpirun");
  return make_single_process();
}

#endif

}  // namespace nerfcl

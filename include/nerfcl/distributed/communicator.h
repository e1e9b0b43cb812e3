// The ranks of a data-parallel run: the collectives nerfcl needs, over MPI (mpi_communicator.h) or for
// one process alone (every operation the identity, no MPI involved). Every collective must be called
// by every rank in the same order; none of them throws on one rank only for a reason the others share.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace nerfcl {

class Communicator {
 public:
  virtual ~Communicator() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  bool writer() const { return rank() == 0; }  // the one rank that writes files and prints results
  virtual std::string describe() const = 0;    // "1 process", "MPI rank 1 of 2 (Open MPI ...)"

  // data[i] = (((x_0[i] + x_1[i]) + x_2[i]) + ...) over ranks 0, 1, ..., in that order, whatever the
  // transport: the same bits on every rank and in every run with the same rank count.
  virtual void sum_in_rank_order(std::vector<float>& data) = 0;
  virtual void sum_in_rank_order(std::vector<double>& data) = 0;
  // Exact 64-bit integer sums (associative, so order-free); false when a sum left the int64 range
  // (the value is then unusable; the caller flags the gradient).
  virtual bool sum_exact(std::vector<std::int64_t>& data) = 0;
  // Element-wise maximum over ranks.
  virtual void max(std::vector<double>& data) = 0;
  // Every rank's values, concatenated in rank order (counts may differ between ranks).
  virtual std::vector<float> gather_all(const std::vector<float>& mine) = 0;
  // Rank root's bytes on every rank (resized on the others).
  virtual void broadcast(std::vector<std::uint8_t>& bytes, int root) = 0;
  // Each rank's bytes, in rank order, on rank root (empty on the others).
  virtual std::vector<std::vector<std::uint8_t>> gather_to_root(const std::vector<std::uint8_t>& mine, int root) = 0;
  // Ends every rank of the run at once with this exit code (an error on one rank that the others cannot
  // see, which would leave them waiting in a collective). One process: does nothing and returns.
  virtual void abort_all(int exit_code) = 0;
};

// A one-process run: rank 0 of 1.
std::unique_ptr<Communicator> make_single_process();

// This rank's slice [first, first + count) of `total` items split by weights (one per rank, > 0;
// empty = equal): the first ranks take the rounding remainder, so slices are contiguous, in rank
// order, and cover [0, total).
struct Slice {
  std::size_t first = 0, count = 0;
};
Slice split_by_rank(std::size_t total, int rank, int size, const std::vector<double>& weights = {});

}  // namespace nerfcl

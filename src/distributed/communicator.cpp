// The one-process communicator and the rank split (see communicator.h).
#include "nerfcl/distributed/communicator.h"

#include <cmath>
#include <numeric>

#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

class SingleProcess final : public Communicator {
 public:
  int rank() const override { return 0; }
  int size() const override { return 1; }
  std::string describe() const override { return "1 process"; }
  void sum_in_rank_order(std::vector<float>&) override {}
  void sum_in_rank_order(std::vector<double>&) override {}
  bool sum_exact(std::vector<std::int64_t>&) override { return true; }
  void max(std::vector<double>&) override {}
  std::vector<float> gather_all(const std::vector<float>& mine) override { return mine; }
  void broadcast(std::vector<std::uint8_t>&, int) override {}
  std::vector<std::vector<std::uint8_t>> gather_to_root(const std::vector<std::uint8_t>& mine, int) override {
    return {mine};
  }
  void abort_all(int) override {}
};

}  // namespace

std::unique_ptr<Communicator> make_single_process() { return std::make_unique<SingleProcess>(); }

Slice split_by_rank(std::size_t total, int rank, int size, const std::vector<double>& weights) {
  require(size >= 1 && rank >= 0 && rank < size,
          "split_by_rank: rank " + std::to_string(rank) + " of " + std::to_string(size));
  if (weights.empty()) {
    // Equal: total / size each, the first total % size ranks one more.
    const std::size_t n = static_cast<std::size_t>(size), r = static_cast<std::size_t>(rank);
    const std::size_t base = total / n, extra = total % n;
    return {r * base + std::min(r, extra), base + (r < extra ? 1 : 0)};
  }
  require(weights.size() == static_cast<std::size_t>(size),
          "split_by_rank: " + std::to_string(weights.size()) + " weights for " + std::to_string(size) + " ranks");
  double sum = 0;
  for (double w : weights) {
    require(std::isfinite(w) && w > 0, "split_by_rank: weights must be positive and finite");
    sum += w;
  }
  // Boundary j = floor(total · (w_0 + ... + w_{j-1}) / sum), the last one exactly total.
  auto boundary = [&](int j) -> std::size_t {
    if (j >= size) return total;
    const double before = std::accumulate(weights.begin(), weights.begin() + j, 0.0);
    return std::min(total, static_cast<std::size_t>(std::floor(double(total) * before / sum)));
  };
  const std::size_t first = boundary(rank);
  return {first, boundary(rank + 1) - first};
}

}  // namespace nerfcl

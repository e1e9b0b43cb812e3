// Step totals, agreement and replica checks across data-parallel ranks (see rank_sync.h).
#include "nerfcl/train/rank_sync.h"

#include <cstring>

namespace nerfcl {

StepLocal reduce_step(Communicator& comm, const StepLocal& local) {
  if (comm.size() == 1) return local;
  const double n = static_cast<double>(local.rays);
  std::vector<double> sums{local.loss * n, local.mse * n, n};
  comm.sum_in_rank_order(sums);
  std::vector<double> maxima{local.seconds, local.non_finite ? 1.0 : 0.0};
  comm.max(maxima);
  StepLocal total;
  total.rays = static_cast<std::size_t>(sums[2]);
  total.loss = sums[2] > 0 ? sums[0] / sums[2] : 0.0;  // a NaN on any rank stays NaN
  total.mse = sums[2] > 0 ? sums[1] / sums[2] : 0.0;
  total.seconds = maxima[0];
  total.non_finite = maxima[1] != 0.0;
  return total;
}

int agree_max(Communicator& comm, int value) {
  if (comm.size() == 1) return value;
  std::vector<double> v{double(value)};
  comm.max(v);
  return static_cast<int>(v[0]);
}

namespace {
// FNV-1a 64 over bytes, continuing from h.
constexpr std::uint64_t kFnvOffset = 1469598103934665603ull;
std::uint64_t fnv_mix(std::uint64_t h, const void* data, std::size_t bytes) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < bytes; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}
}  // namespace

std::uint64_t checkpoint_digest(const Checkpoint& checkpoint) {
  std::uint64_t h = kFnvOffset;
  for (const auto& [name, values] : checkpoint.arrays) {
    h = fnv_mix(h, name.data(), name.size());
    h = fnv_mix(h, values.data(), values.size() * sizeof(float));
  }
  for (const auto& [name, values] : checkpoint.bytes) {
    h = fnv_mix(h, name.data(), name.size());
    h = fnv_mix(h, values.data(), values.size());
  }
  return h;
}

std::uint64_t text_digest(const std::string& text) { return fnv_mix(kFnvOffset, text.data(), text.size()); }

bool replicas_agree(Communicator& comm, std::uint64_t digest) {
  if (comm.size() == 1) return true;
  // Two 32-bit halves (exact in a double): the largest and the largest of the negated are equal iff all are.
  const double hi = double(digest >> 32), lo = double(digest & 0xffffffffu);
  std::vector<double> v{hi, lo, -hi, -lo};
  comm.max(v);
  return v[0] == -v[2] && v[1] == -v[3];
}

void adopt_writer_state(Communicator& comm, Checkpoint& checkpoint) {
  for (auto& [name, values] : checkpoint.arrays) {
    std::vector<std::uint8_t> bytes(values.size() * sizeof(float));
    std::memcpy(bytes.data(), values.data(), bytes.size());
    comm.broadcast(bytes, 0);
    values.resize(bytes.size() / sizeof(float));
    std::memcpy(values.data(), bytes.data(), bytes.size());
  }
  for (auto& [name, values] : checkpoint.bytes) comm.broadcast(values, 0);
}

}  // namespace nerfcl

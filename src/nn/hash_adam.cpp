// The hash table's sparse Adam step: list layout, launches, and the status flags.
#include "nerfcl/nn/hash_adam.h"

#include <cmath>
#include <limits>
#include <vector>

namespace nerfcl {

namespace {
constexpr const char* kKernelFile = "nn/hash_adam.cl";
}

HashTableAdam::HashTableAdam(Context& ctx, const HashGrid& grid)
    : ctx_(ctx), lists_kept_(grid.uses_owned_sums()), status_(ctx, 1, "hash_adam.status") {
  const HashGridEncoding& encoding = grid.encoding();
  const std::size_t entries = encoding.table_entries();
  require(entries * static_cast<std::size_t>(encoding.features_per_level) <= std::numeric_limits<cl_uint>::max(),
          "HashTableAdam: the table exceeds 32-bit indexing");
  if (lists_kept_) {
    // List (l, p) holds the entries e < T_l of level l with e % S = p: ceil((T_l - p) / S) of them at most.
    const std::size_t stripes = grid.owned_stripes();
    std::vector<cl_uint> segments;
    std::size_t at = 0;
    for (int l = 0; l < encoding.levels; ++l)
      for (std::size_t p = 0; p < stripes; ++p) {
        segments.push_back(static_cast<cl_uint>(at));
        const std::size_t level = encoding.level_entries(l);
        at += level > p ? (level - p + stripes - 1) / stripes : 0;
      }
    list_count_ = segments.size();
    segments_ = DeviceBuffer<cl_uint>(ctx, segments, "hash_adam.segments");
    counts_ = DeviceBuffer<cl_uint>(ctx, list_count_, "hash_adam.counts");
    counts_.fill(0u);
    entries_ = DeviceBuffer<cl_uint>(ctx, at, "hash_adam.entries");
    marks_ = DeviceBuffer<cl_uchar>(ctx, entries, "hash_adam.marks");
    marks_.fill(cl_uchar(0));
  } else {
    marks_ = DeviceBuffer<cl_uchar>(ctx, 1, "hash_adam.marks");  // never read: no lists
  }
  status_.fill(0u);
}

void HashTableAdam::accumulated(bool listed) {
  pending_ = true;
  listed_ = listed;
}

void HashTableAdam::discard(HashGrid& grid) {
  grid.accumulator().fill(cl_long(0));
  if (lists_kept_) {
    marks_.fill(cl_uchar(0));
    counts_.fill(0u);
  }
  pending_ = false;
}

void HashTableAdam::step(HashGrid& grid, DeviceBuffer<float>& params, std::size_t table_offset, Adam& adam, float lr) {
  require(pending_, "HashTableAdam::step: no backward to apply");
  const HashGridEncoding& encoding = grid.encoding();
  const std::size_t entries = encoding.table_entries();
  const std::size_t floats = encoding.parameter_count();
  require(params.size() >= table_offset + floats && table_offset + floats <= std::numeric_limits<cl_uint>::max(),
          "HashTableAdam::step: '" + params.name() + "' needs " + std::to_string(floats) + " floats from offset " +
              std::to_string(table_offset));
  const Adam::StepScalars scalars = adam.last_step_scalars(lr);
  const AdamConfig& config = adam.config();
  const float inv_scale = std::ldexp(1.0f, -encoding.gradient_fraction_bits);
  if (listed_) {
    ctx_.run(ctx_.kernel(kKernelFile, "hash_adam_listed", grid.defines()), {list_count_, 1}, grid.accumulator(), marks_,
             entries_, segments_, counts_, static_cast<cl_uint>(list_count_), grid.non_finite_flag(), inv_scale, params,
             adam.first_moments(), adam.second_moments(), static_cast<cl_uint>(table_offset), config.beta1,
             config.beta2, config.epsilon, scalars.step_size, scalars.inv_sqrt_bias2, status_);
  } else {
    if (lists_kept_) counts_.fill(0u);  // lists of a rank's own backward, replaced by the ranks' sums
    ctx_.run(ctx_.kernel(kKernelFile, "hash_adam_dense", grid.defines()), {entries, ctx_.default_local_size()},
             grid.accumulator(), marks_, cl_uint(lists_kept_ ? 1 : 0), static_cast<cl_uint>(entries),
             grid.non_finite_flag(), inv_scale, params, adam.first_moments(), adam.second_moments(),
             static_cast<cl_uint>(table_offset), config.beta1, config.beta2, config.epsilon, scalars.step_size,
             scalars.inv_sqrt_bias2, status_);
  }
  pending_ = false;
}

std::optional<AdamNonFinite> HashTableAdam::non_finite() const {
  cl_uint flags = 0;
  status_.download(&flags, 1);
  if (flags == 0) return std::nullopt;
  return AdamNonFinite{"hash table", (flags & 1u) != 0};
}

}  // namespace nerfcl

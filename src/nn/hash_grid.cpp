// Host side of the hash encoding: level layout, checks, launches of kernels/nn/hash_grid.cl, init.
#include "nerfcl/nn/hash_grid.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "nerfcl/nn/hash_adam.h"
#include "nerfcl/shared/philox.h"

namespace nerfcl {

namespace {
constexpr const char* kKernelFile = "nn/hash_grid.cl";

std::uint64_t cube(std::uint64_t s) { return s * s * s; }
}  // namespace

// ---------------------------------------------------------------------------------------------
// HashGridEncoding

void HashGridEncoding::validate() const {
  const std::string owner = "HashGridEncoding: ";
  require(levels >= 1 && levels <= 32, owner + "levels must lie in [1, 32] (got " + std::to_string(levels) + ")");
  require(log2_table_size >= 1 && log2_table_size <= 24,
          owner + "log2_table_size must lie in [1, 24] (got " + std::to_string(log2_table_size) + ")");
  require(features_per_level == 1 || features_per_level == 2 || features_per_level == 4 || features_per_level == 8,
          owner + "features_per_level must be 1, 2, 4 or 8 (got " + std::to_string(features_per_level) + ")");
  require(base_resolution >= 1,
          owner + "base_resolution must be positive (got " + std::to_string(base_resolution) + ")");
  // x·N must stay exact in float (N <= 2^24); 65536 is far beyond any useful grid.
  require(
      finest_resolution >= base_resolution && finest_resolution <= 65536,
      owner + "finest_resolution must lie in [base_resolution, 65536] (got " + std::to_string(finest_resolution) + ")");
  require(gradient_fraction_bits >= 8 && gradient_fraction_bits <= 56,
          owner + "gradient_fraction_bits must lie in [8, 56] (got " + std::to_string(gradient_fraction_bits) + ")");
  require(parameter_count() < (std::size_t(1) << 32), owner + "the table exceeds 2^32 floats (32-bit indexing)");
}

double HashGridEncoding::per_level_scale() const {
  if (levels <= 1) return 1.0;
  return std::exp((std::log(double(finest_resolution)) - std::log(double(base_resolution))) / double(levels - 1));
}

std::uint32_t HashGridEncoding::resolution(int level) const {
  // N_min · b^l in double; the relative 1e-9 keeps N_{L-1} = N_max when exp/log round just below it.
  const double value = double(base_resolution) * std::exp(double(level) * std::log(per_level_scale()));
  return static_cast<std::uint32_t>(std::floor(value * (1.0 + 1e-9)));
}

bool HashGridEncoding::level_dense(int level) const {
  return cube(std::uint64_t(resolution(level)) + 1) <= (std::uint64_t(1) << log2_table_size);
}

std::size_t HashGridEncoding::level_entries(int level) const {
  const std::uint64_t hashed = std::uint64_t(1) << log2_table_size;
  const std::uint64_t dense = cube(std::uint64_t(resolution(level)) + 1);
  return static_cast<std::size_t>(std::min(hashed, dense));
}

std::size_t HashGridEncoding::level_offset(int level) const {
  std::size_t offset = 0;
  for (int l = 0; l < level; ++l) offset += level_entries(l);
  return offset;
}

std::size_t HashGridEncoding::table_entries() const { return level_offset(levels); }

nlohmann::json HashGridEncoding::to_json() const {
  return {{"levels", levels},
          {"log2_table_size", log2_table_size},
          {"features_per_level", features_per_level},
          {"base_resolution", base_resolution},
          {"finest_resolution", finest_resolution},
          {"gradient_fraction_bits", gradient_fraction_bits}};
}

HashGridEncoding HashGridEncoding::from_json(const nlohmann::json& json) {
  require(json.is_object(), "HashGridEncoding: expected a JSON object, got " + json.dump());
  HashGridEncoding e;
  for (const auto& [key, value] : json.items()) {
    try {
      if (key == "levels")
        e.levels = value.get<int>();
      else if (key == "log2_table_size")
        e.log2_table_size = value.get<int>();
      else if (key == "features_per_level")
        e.features_per_level = value.get<int>();
      else if (key == "base_resolution")
        e.base_resolution = value.get<int>();
      else if (key == "finest_resolution")
        e.finest_resolution = value.get<int>();
      else if (key == "gradient_fraction_bits")
        e.gradient_fraction_bits = value.get<int>();
      else
        throw Error("HashGridEncoding: unknown key '" + key + "'");
    } catch (const nlohmann::json::exception& ex) {
      throw Error("HashGridEncoding: bad value for '" + key + "': " + value.dump() + " (" + ex.what() + ")");
    }
  }
  e.validate();
  return e;
}

// ---------------------------------------------------------------------------------------------
// HashGrid

bool device_has_int64_atomics(const Context& ctx) {
  std::string extensions;
  if (ctx.device().getInfo(CL_DEVICE_EXTENSIONS, &extensions) != CL_SUCCESS) return false;
  return extensions.find("cl_khr_int64_base_atomics") != std::string::npos;
}

HashGrid::HashGrid(Context& ctx, const HashGridEncoding& encoding, HashGridAtomics atomics)
    : ctx_(ctx), encoding_(encoding) {
  encoding_.validate();
  const bool available = device_has_int64_atomics(ctx);
  require(atomics != HashGridAtomics::Int64 || available,
          "HashGrid: 64-bit atomics requested, but " + ctx.info().device_name + " lacks cl_khr_int64_base_atomics");
  const bool owned = atomics == HashGridAtomics::Owned || (atomics == HashGridAtomics::Auto && ctx.info().is_cpu());
  int64_atomics_ = atomics == HashGridAtomics::Int64 || ((atomics == HashGridAtomics::Auto || owned) && available);
  if (owned) {
    // At least two work-items per compute unit, so that the dense (cheap) and hashed levels balance.
    const std::size_t levels = static_cast<std::size_t>(encoding_.levels);
    const std::size_t units = std::max<std::size_t>(1, ctx.info().compute_units);
    owned_stripes_ = std::max<std::size_t>(1, (2 * units + levels - 1) / levels);
  }
  std::vector<cl_uint> layout;
  for (int l = 0; l < encoding_.levels; ++l) {
    layout.push_back(encoding_.resolution(l));
    layout.push_back(static_cast<cl_uint>(encoding_.level_offset(l)));
    layout.push_back(static_cast<cl_uint>(encoding_.level_entries(l)));
    layout.push_back(encoding_.level_dense(l) ? 1u : 0u);
  }
  levels_ = DeviceBuffer<cl_uint>(ctx, layout, "hash.levels");
  nonfinite_ = DeviceBuffer<cl_uint>(ctx, 1, "hash.nonfinite");
}

Defines HashGrid::defines() const {
  return {{"NN_HASH_F", std::to_string(encoding_.features_per_level)},
          {"NN_HASH_INT64_ATOMICS", int64_atomics_ ? "1" : "0"}};
}

namespace {
// Checks a [n, ld] matrix window [col, col + width) of buf, as the kernels index it in 32 bits.
void check_window(const std::string& routine, const DeviceBuffer<float>& buf, std::size_t n, std::size_t ld,
                  std::size_t col, std::size_t width) {
  require(col + width <= ld, routine + ": columns [" + std::to_string(col) + ", " + std::to_string(col + width) +
                                 ") exceed the leading dimension " + std::to_string(ld) + " of '" + buf.name() + "'");
  const std::size_t needed = n == 0 ? 0 : (n - 1) * ld + col + width;
  require(buf.size() >= needed, routine + ": buffer '" + buf.name() + "' has " + std::to_string(buf.size()) +
                                    " elements, needs " + std::to_string(needed));
  require(needed <= std::numeric_limits<cl_uint>::max(), routine + ": '" + buf.name() + "' exceeds 32-bit indexing");
}
}  // namespace

void HashGrid::forward(const DeviceBuffer<float>& points, std::size_t n, const DeviceBuffer<float>& table,
                       std::size_t table_offset, DeviceBuffer<float>& features, std::size_t ld, std::size_t col) const {
  const std::string routine = "hash_grid_forward";
  const std::size_t levels = static_cast<std::size_t>(encoding_.levels);
  require(points.size() >= n * 3, routine + ": buffer '" + points.name() + "' has " + std::to_string(points.size()) +
                                      " elements, needs " + std::to_string(n * 3));
  require(table.size() >= table_offset + encoding_.parameter_count() &&
              table_offset + encoding_.parameter_count() <= std::numeric_limits<cl_uint>::max(),
          routine + ": table '" + table.name() + "' needs " + std::to_string(encoding_.parameter_count()) +
              " floats from offset " + std::to_string(table_offset));
  check_window(routine, features, n, ld, col, encoding_.output_dim());
  require(n * levels <= std::numeric_limits<cl_uint>::max(), routine + ": n * levels exceeds 32-bit indexing");
  if (n == 0) return;
  cl::Kernel& kernel = ctx_.kernel(kKernelFile, "hash_grid_forward", defines());
  ctx_.run(kernel, {n * levels, ctx_.default_local_size()}, points, static_cast<cl_uint>(n),
           static_cast<cl_uint>(levels), levels_, table, static_cast<cl_uint>(table_offset), features,
           static_cast<cl_uint>(ld), static_cast<cl_uint>(col));
}

void HashGrid::backward(const DeviceBuffer<float>& points, std::size_t n, const DeviceBuffer<float>& grad_features,
                        std::size_t ld, std::size_t col, DeviceBuffer<float>& grad_table, std::size_t grad_offset) {
  const std::string routine = "hash_grid_backward";
  const std::size_t levels = static_cast<std::size_t>(encoding_.levels);
  const std::size_t count = encoding_.parameter_count();
  require(points.size() >= n * 3, routine + ": buffer '" + points.name() + "' has " + std::to_string(points.size()) +
                                      " elements, needs " + std::to_string(n * 3));
  require(grad_table.size() >= grad_offset + count && grad_offset + count <= std::numeric_limits<cl_uint>::max(),
          routine + ": gradient buffer '" + grad_table.name() + "' needs " + std::to_string(count) +
              " floats from offset " + std::to_string(grad_offset));
  check_window(routine, grad_features, n, ld, col, encoding_.output_dim());
  require(n * levels <= std::numeric_limits<cl_uint>::max(), routine + ": n * levels exceeds 32-bit indexing");
  accumulator().fill(cl_long(0));
  accumulate(points, n, grad_features, ld, col, nullptr);
  convert_accumulated(grad_table, grad_offset);
}

void HashGrid::backward_sparse(const DeviceBuffer<float>& points, std::size_t n,
                               const DeviceBuffer<float>& grad_features, std::size_t ld, std::size_t col,
                               HashTableAdam& update) {
  const std::string routine = "hash_grid_backward_sparse";
  require(points.size() >= n * 3, routine + ": buffer '" + points.name() + "' has " + std::to_string(points.size()) +
                                      " elements, needs " + std::to_string(n * 3));
  check_window(routine, grad_features, n, ld, col, encoding_.output_dim());
  require(n * static_cast<std::size_t>(encoding_.levels) <= std::numeric_limits<cl_uint>::max(),
          routine + ": n * levels exceeds 32-bit indexing");
  if (update.pending()) update.discard(*this);  // a backward whose update never came: its sums are not ours
  accumulator();                                // allocated (zeroed) on first use; the update keeps it clear
  accumulate(points, n, grad_features, ld, col, update.lists_kept() ? &update : nullptr);
  update.accumulated(update.lists_kept());
}

void HashGrid::accumulate(const DeviceBuffer<float>& points, std::size_t n, const DeviceBuffer<float>& grad_features,
                          std::size_t ld, std::size_t col, HashTableAdam* lists) {
  const std::size_t levels = static_cast<std::size_t>(encoding_.levels);
  nonfinite_.fill(cl_uint(0));
  if (n == 0) return;
  const float scale = std::ldexp(1.0f, encoding_.gradient_fraction_bits);
  if (owned_stripes_ > 0) {
    // Without lists the kernel never reads its list arguments: any buffer stands in for them.
    DeviceBuffer<cl_uint>& none = nonfinite_;
    ctx_.run(ctx_.kernel(kKernelFile, "hash_grid_backward_owned", defines()), {levels * owned_stripes_, 1}, points,
             static_cast<cl_uint>(n), static_cast<cl_uint>(levels), levels_, grad_features, static_cast<cl_uint>(ld),
             static_cast<cl_uint>(col), scale, static_cast<cl_uint>(owned_stripes_), accumulator_, nonfinite_,
             cl_uint(lists ? 1 : 0), lists ? lists->marks().raw() : none.raw(),
             lists ? lists->entries().raw() : none.raw(), lists ? lists->segments().raw() : none.raw(),
             lists ? lists->counts().raw() : none.raw());
  } else {
    require(!lists, "hash_grid_backward: lists need the owned backward");
    ctx_.run(ctx_.kernel(kKernelFile, "hash_grid_backward", defines()), {n * levels, ctx_.default_local_size()}, points,
             static_cast<cl_uint>(n), static_cast<cl_uint>(levels), levels_, grad_features, static_cast<cl_uint>(ld),
             static_cast<cl_uint>(col), scale, accumulator_, nonfinite_);
  }
}

DeviceBuffer<cl_long>& HashGrid::accumulator() {
  const std::size_t count = encoding_.parameter_count();
  if (accumulator_.size() != count) {
    accumulator_ = DeviceBuffer<cl_long>(ctx_, count, "hash.accumulator");
    accumulator_.fill(cl_long(0));
  }
  return accumulator_;
}

void HashGrid::convert_accumulated(DeviceBuffer<float>& grad_table, std::size_t grad_offset) {
  const std::size_t count = encoding_.parameter_count();
  require(grad_table.size() >= grad_offset + count, "hash_grid_from_fixed: gradient buffer '" + grad_table.name() +
                                                        "' needs " + std::to_string(count) + " floats from offset " +
                                                        std::to_string(grad_offset));
  const float scale = std::ldexp(1.0f, encoding_.gradient_fraction_bits);
  ctx_.run(ctx_.kernel(kKernelFile, "hash_grid_from_fixed", defines()), {count, ctx_.default_local_size()},
           accumulator(), static_cast<cl_uint>(count), nonfinite_, 1.0f / scale, grad_table,
           static_cast<cl_uint>(grad_offset));
}

void HashGrid::initialize(const HashGridEncoding& encoding, std::vector<float>& host, std::size_t offset, cl_uint seed,
                          cl_uint stream_layer) {
  const std::size_t count = encoding.parameter_count();
  require(host.size() >= offset + count, "HashGrid::initialize: host parameter vector too small");
  for (std::size_t i = 0; i < count; i += 4) {
    const nerfcl_u32x4 r =
        nerfcl_random4(seed, NERFCL_STREAM_INIT, stream_layer, static_cast<nerfcl_uint>(i / 4), 0u, 0u);
    const nerfcl_uint words[4] = {r.x, r.y, r.z, r.w};
    for (std::size_t lane = 0; lane < 4 && i + lane < count; ++lane)
      host[offset + i + lane] = static_cast<float>((2.0 * double(nerfcl_uniform01(words[lane])) - 1.0) * 1e-4);
  }
}

double HashGrid::forward_bytes_per_sample() const {
  // Point (12 B) read once per level, 8 corners × F floats gathered, L·F floats written.
  const double l = encoding_.levels, f = encoding_.features_per_level;
  return l * (12.0 + 8.0 * f * 4.0 + f * 4.0);
}

double HashGrid::backward_bytes_per_sample() const {
  // Point and dL/dfeatures read; 8 corners × F read-modify-write atomics of 8 bytes.
  const double l = encoding_.levels, f = encoding_.features_per_level;
  return l * (12.0 + f * 4.0 + 8.0 * f * 16.0);
}

}  // namespace nerfcl

// Multiresolution hash encoding (Müller et al., Instant-NGP, SIGGRAPH 2022): per level a grid of
// trainable feature vectors, dense where it fits in the level's table and spatially hashed where it
// does not, trilinearly interpolated at each point; and its backward pass into the table, accumulated
// in 64-bit fixed point so that the result does not depend on the order of the atomic additions.
#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

#include "nerfcl/cl/context.h"

namespace nerfcl {

class HashTableAdam;

// Shape of the encoding. Level l has resolution N_l = floor(N_min · b^l) with the per-level scale
// b = exp((ln N_max - ln N_min) / (L - 1)) (b = 1 for L = 1), so N_0 = N_min and N_{L-1} = N_max.
// Its lattice has (N_l + 1)^3 vertices; the level's table holds T_l = min(2^log2_table_size,
// (N_l + 1)^3) entries of F features: a level is dense (vertex index x + (N+1)(y + (N+1)z)) when
// (N_l + 1)^3 <= 2^log2_table_size, else hashed (Instant-NGP's x·1 ⊕ y·2654435761 ⊕ z·805459861,
// mod 2^log2_table_size). Levels are stored one after the other: entry e of level l is at
// table[(level_offset(l) + e)·F + f], so the table has table_entries()·F floats (coarse dense levels
// take only what they use, as in Instant-NGP).
struct HashGridEncoding {
  int levels = 16;                  // L
  int log2_table_size = 19;         // T: at most 2^T entries per level
  int features_per_level = 2;       // F (1, 2, 4 or 8)
  int base_resolution = 16;         // N_min
  int finest_resolution = 512;      // N_max >= N_min (for a scene of extent E at a wanted detail δ: about E / δ)
  int gradient_fraction_bits = 40;  // fixed-point step of the backward accumulation: 2^-bits (see HashGrid)

  void validate() const;                       // throws Error naming the bad field
  double per_level_scale() const;              // b
  std::uint32_t resolution(int level) const;   // N_l
  std::size_t level_entries(int level) const;  // T_l
  std::size_t level_offset(int level) const;   // Σ_{k<l} T_k
  bool level_dense(int level) const;           // (N_l + 1)^3 <= 2^T
  std::size_t table_entries() const;           // Σ_l T_l
  std::size_t parameter_count() const { return table_entries() * static_cast<std::size_t>(features_per_level); }
  std::size_t output_dim() const { return static_cast<std::size_t>(levels * features_per_level); }  // L·F

  nlohmann::json to_json() const;
  static HashGridEncoding from_json(const nlohmann::json& json);  // missing keys keep defaults; unknown keys throw
  bool operator==(const HashGridEncoding& o) const { return to_json() == o.to_json(); }
};

// How the backward pass adds into the fixed-point accumulator.
enum class HashGridAtomics {
  Auto,     // Owned on CPU devices; elsewhere Int64 where the device has cl_khr_int64_base_atomics, else Split32
  Int64,    // one 64-bit atom_add per contribution (throws on devices without the extension)
  Split32,  // two core 32-bit atomic_adds (low word, then high word plus the low word's carry)
  Owned,    // no atomics: one work-item per level (and stripe of its entries) adds its contributions in order
};

// The encoding's device routines. Holds the per-level layout on the device and, once backward has
// run, the fixed-point accumulator (8 bytes per table float).
class HashGrid {
 public:
  HashGrid(Context& ctx, const HashGridEncoding& encoding, HashGridAtomics atomics = HashGridAtomics::Auto);

  const HashGridEncoding& encoding() const { return encoding_; }
  // True when the accumulator is one 64-bit integer per float (Int64, or Auto/Owned on a device with the
  // extension), false for the split words.
  bool uses_int64_atomics() const { return int64_atomics_; }
  // True when backward adds without atomics (Owned, or Auto on a CPU device), and in how many stripes per level.
  bool uses_owned_sums() const { return owned_stripes_ > 0; }
  std::size_t owned_stripes() const { return owned_stripes_; }
  // The kernels' defines (features per level, accumulator layout), shared with hash_adam.cl.
  Defines defines() const;

  // points [n*3] in [0, 1]^3 (values outside are clamped to the faces) ->
  //   features[i·ld + col + l·F + f] = Σ_{c in 8 corners} w_c(x_i) · table[table_offset + (index_l(c)·F + f)]
  // for i < n, l < L, f < F; other columns are untouched. table_offset is in floats.
  void forward(const DeviceBuffer<float>& points, std::size_t n, const DeviceBuffer<float>& table,
               std::size_t table_offset, DeviceBuffer<float>& features, std::size_t ld, std::size_t col) const;

  // dL/dfeatures (grad_features[i·ld + col + l·F + f]) of the same points -> dL/dtable, which
  // OVERWRITES grad_table[grad_offset, grad_offset + parameter_count()):
  //   dL/dtable[e, f] = Σ_{i, corners c with index_l(c) = e} w_c(x_i) · dL/dfeatures[i, l, f].
  // Each product is rounded to the nearest multiple of 2^-bits (bits = gradient_fraction_bits),
  // saturating at ±2^62 steps, and summed exactly in 64-bit integers: the result is the same on every
  // run and for either HashGridAtomics path. The rounding adds at most 2^-(bits+1) per contribution
  // (bits = 40: 4.5e-13). A NaN or infinite contribution, or a running sum leaving ±2^(63 - bits)
  // (bits = 40: ±8.4e6), makes every gradient of the call NaN, so the trainer sees it.
  // Measured (default grid, 65536 ray-like samples, dL/dfeatures of log-uniform size 1e-4 .. 1e-10,
  // against a double sum): relative L2 error of the table gradient 7.3e-8 at 40 bits (1.3e-5 at 32,
  // 4.7e-8 at 48), against 9.1e-8 for a sequential fp32 sum; what is lost are contributions below
  // 2^-41 = 4.5e-13, far below what Instant-NGP's fp16 gradients (loss scale 128) resolve.
  // Devices without cl_khr_int64_base_atomics use HashGridAtomics::Split32 (core OpenCL 1.1
  // atomics): two atomics per contribution instead of one, bit-identical results. CPU devices use
  // HashGridAtomics::Owned: L·S work-items (S stripes per level, enough for two per compute unit), each
  // adding the contributions to the entries it owns with plain integer adds, bit-identical again (on
  // PoCL, 2 cores, 16 384 samples of the default grid: see bench_hash and the README).
  void backward(const DeviceBuffer<float>& points, std::size_t n, const DeviceBuffer<float>& grad_features,
                std::size_t ld, std::size_t col, DeviceBuffer<float>& grad_table, std::size_t grad_offset);

  // The sums of backward for the table's sparse Adam (nn/hash_adam.h), which reads them from the
  // accumulator: no float gradient is written, and the owned backward lists the entries it touched in
  // update's buffers. The accumulator must be clear (update keeps it so; a pending update is discarded).
  void backward_sparse(const DeviceBuffer<float>& points, std::size_t n, const DeviceBuffer<float>& grad_features,
                       std::size_t ld, std::size_t col, HashTableAdam& update);

  // Data-parallel training: the fixed-point sums of the last backward (allocated and zeroed on first
  // use) and its non-finite flag, which ranks add up exactly; then convert_accumulated writes the
  // float gradient from them as backward does (so N ranks give the bits of one device).
  DeviceBuffer<cl_long>& accumulator();
  DeviceBuffer<cl_uint>& non_finite_flag() { return nonfinite_; }
  void convert_accumulated(DeviceBuffer<float>& grad_table, std::size_t grad_offset);

  // Instant-NGP's initialisation: every table value ~ U[-1e-4, 1e-4) from Philox (seed,
  // NERFCL_STREAM_INIT; counter (stream_layer, i / 4, 0, 0), lane i % 4) for i < parameter_count(),
  // written to host[offset ...].
  static void initialize(const HashGridEncoding& encoding, std::vector<float>& host, std::size_t offset, cl_uint seed,
                         cl_uint stream_layer);

  // Per sample and level: 8 corner reads (or atomic adds) of F floats, plus the point and features.
  double forward_bytes_per_sample() const;
  double backward_bytes_per_sample() const;

 private:
  Context& ctx_;
  HashGridEncoding encoding_;
  bool int64_atomics_ = false;
  std::size_t owned_stripes_ = 0;      // > 0: backward runs hash_grid_backward_owned with this many stripes
  DeviceBuffer<cl_uint> levels_;       // [L*4]: N_l, level_offset (entries), T_l, dense flag
  DeviceBuffer<cl_long> accumulator_;  // [parameter_count()] fixed-point gradient sums
  DeviceBuffer<cl_uint> nonfinite_;    // [1] set when a contribution was NaN/inf
  // Runs the backward kernel into the accumulator (not cleared here), listing touched entries in lists.
  void accumulate(const DeviceBuffer<float>& points, std::size_t n, const DeviceBuffer<float>& grad_features,
                  std::size_t ld, std::size_t col, HashTableAdam* lists);
};

// True when the device reports cl_khr_int64_base_atomics.
bool device_has_int64_atomics(const Context& ctx);

}  // namespace nerfcl

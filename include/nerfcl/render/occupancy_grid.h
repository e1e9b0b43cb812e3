// An occupancy grid over the scene box (instant-ngp / nerfacc style): a device grid of the decayed
// running maximum of the network's density per cell, thresholded into occupied/empty bytes that the
// ray marcher reads to skip empty space, updated every few training steps from jittered probes.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "nerfcl/cl/context.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/render/composite.h"
#include "nerfcl/render/scan.h"

namespace nerfcl {

// The caller's density: raw_sigma[0..n) (before the density activation) at points[0..n*3) in world
// space, n <= OccupancyConfig::chunk; e.g. [&](auto& p, std::size_t n, auto& s) { field.density(p, n, s); }.
using DensityFn = std::function<void(const DeviceBuffer<float>& points, std::size_t n, DeviceBuffer<float>& raw_sigma)>;

// Coarse occupancy: one byte per block of kOccupancyCoarseFactor^3 cells, 1 when any cell in it is
// occupied, so the marcher crosses large empty regions in one jump.
constexpr int kOccupancyCoarseFactor = 8;

struct OccupancyConfig {
  int resolution = 128;                // cells per axis (the grid has resolution^3 cells, x fastest)
  float decay = 0.95f;                 // a probed cell keeps max(decay * old, new sigma)
  float opacity_threshold = 0.01f;     // occupied when 1 - exp(-sigma * step_size) > this (instant-ngp, nerfacc)
  float step_size = 0;                 // world-space step of that opacity; 0 = box diagonal / 1024
  std::uint32_t update_interval = 16;  // update() acts on steps that are multiples of this
  std::uint32_t warmup_steps = 256;    // before this step: every cell is probed and counts as occupied
  float probe_fraction = 0.25f;        // after warm-up: occupied cells + each other cell with this probability
  std::size_t chunk = 65536;           // points per DensityFn call (<= the field's capacity)
  DensityActivation activation = DensityActivation::Relu;  // raw -> sigma, as the compositor applies it
  std::uint32_t seed = 0;                                  // Philox seed of the probes (stream NERFCL_STREAM_OCCUPANCY)
  bool occupied_during_warmup = true;  // every cell counts as occupied before warmup_steps (false: nerfacc,
                                       // warm-up only probes every cell and the threshold applies from step 0)
  bool threshold_at_mean = false;      // threshold min(sigma_threshold(), mean cell density) (nerfacc), so a
                                       // young network with small densities keeps its densest cells
  bool contracted = false;             // the box is contracted space (render/contraction.h): each cell keeps
                                       // sigma times the march's step scale there, so the threshold is one
                                       // opacity per marching step everywhere (kernels/render/occupancy.cl)

  void validate() const;  // throws Error naming the bad field
};

// A data-parallel run's split of each update's probes: range(probed) is this rank's slice
// [first, first + count) of the probed cells (in list order), share(values of that slice) returns every
// rank's values in list order. Every rank then accumulates all of them, so the grids stay identical.
// Where ranks run on different kinds of device (which may round the accumulation differently in the
// last bit), agree(bytes) replaces each rank's serialized grid by rank 0's after every update.
struct ProbeSplit {
  std::function<std::pair<std::size_t, std::size_t>(std::size_t probed)> range;
  std::function<std::vector<float>(const std::vector<float>& mine)> share;
  std::function<void(std::vector<std::uint8_t>& grid)> agree;  // empty: the grids agree by construction
};

class OccupancyGrid {
 public:
  // A grid over box with the default config at the given resolution, or with a full config. Every
  // cell starts at density 0 and occupied (warm-up state).
  OccupancyGrid(Context& context, const Aabb& box, int resolution);
  OccupancyGrid(Context& context, const Aabb& box, const OccupancyConfig& config);

  OccupancyGrid(OccupancyGrid&&) noexcept = default;
  OccupancyGrid& operator=(OccupancyGrid&&) noexcept = default;

  const Aabb& box() const { return box_; }
  const OccupancyConfig& config() const { return config_; }
  int resolution() const { return config_.resolution; }
  std::size_t cells() const;
  // The density above which a cell is occupied: -ln(1 - opacity_threshold) / step_size (world units^-1).
  float sigma_threshold() const;
  // World-space step the threshold refers to (config.step_size, or box diagonal / 1024).
  float step_size() const;

  // Scheduled update: does nothing and returns false unless step % update_interval == 0; otherwise probes
  // cells (all while step < warmup_steps, else the occupied ones plus a random probe_fraction of the
  // others), one jittered point per cell: p = lo + (i + U) * cell_size, U from (seed, OCCUPANCY, step,
  // cell, 0, 0) words y, z, w (word x picks the random subset: U_x < probe_fraction). Each probed cell
  // gets density = max(decay * density, act(raw_sigma(p)) w) (w = 1, or the march's step scale at the cell
  // in a contracted grid), then occupied = density > sigma_threshold()
  // (every cell occupied while step < warmup_steps). Calls fn ceil(probed / chunk) times, in order.
  bool update(std::uint64_t step, const DensityFn& fn);
  // The same without the schedule; all_cells probes every cell (e.g. to rebuild a grid for rendering).
  void update_cells(std::uint64_t step, const DensityFn& fn, bool all_cells);
  // Splits the density probes of later updates over data-parallel ranks (empty range: one process).
  void set_probe_split(ProbeSplit split) { split_ = std::move(split); }

  // Cells probed by the last update (for logs and tests); with a probe split, this rank's share.
  std::size_t last_probed() const { return last_probed_; }

  // Fraction of occupied cells: downloads the grid (for logs only).
  double occupied_fraction() const;

  // Device state: density [cells] (sigma, world units^-1), occupancy [cells] (1 occupied, 0 empty),
  // coarse occupancy [coarse_resolution()^3]. Cell (ix, iy, iz) is element ix + R (iy + R iz).
  const DeviceBuffer<float>& density() const { return density_; }
  const DeviceBuffer<cl_uchar>& occupancy() const { return occupancy_; }
  const DeviceBuffer<cl_uchar>& coarse_occupancy() const { return coarse_; }
  int coarse_resolution() const;

  // Replaces the occupancy bytes (cells values, nonzero = occupied) and rebuilds the coarse level;
  // the density is left as it is. For tests and benchmarks.
  void set_occupancy(const std::vector<std::uint8_t>& occupied);
  // Marks every cell occupied (or empty).
  void fill_occupancy(bool occupied);
  // Cells no training camera sees (seen[c] = 0, render/grid_visibility.h): empty now and after every
  // later update, whatever their density. Every cell counts as seen until this is called.
  void set_seen(const std::vector<std::uint8_t>& seen);

  // Bytes of the grid (header with resolution and box, density, occupancy), and the inverse, which throws
  // Error when the bytes are malformed or their resolution or box differ from this grid's.
  std::vector<std::uint8_t> serialize() const;
  void deserialize(const std::vector<std::uint8_t>& bytes);
  void save(const std::string& path) const;
  void load(const std::string& path);

  // Inspection: a PNG mosaic of the z slices (tile z at column z % cols, row z / cols, y up; occupied
  // cells white, empty ones grey by opacity / threshold), and an ASCII PLY of occupied cell centres.
  void export_slices_png(const std::string& path) const;
  void export_ply(const std::string& path) const;

 private:
  Context* context_;
  Aabb box_;
  OccupancyConfig config_;
  DeviceBuffer<float> density_;
  DeviceBuffer<cl_uchar> occupancy_, coarse_;
  DeviceBuffer<cl_uchar> seen_;                        // [cells] 0 where no training camera looks (set_seen), else 1
  DeviceBuffer<cl_uint> flags_, offsets_, cell_list_;  // probe picks [cells], their scan [cells + 1], picked cells
  DeviceBuffer<float> points_, raw_sigma_;             // one chunk of probe points and their raw density
  DeviceBuffer<float> mean_;                           // [1] mean cell density (threshold_at_mean)
  ScanWorkspace scan_;
  std::size_t last_probed_ = 0;
  ProbeSplit split_;
  DeviceBuffer<float> shared_raw_;  // [cells] every rank's probe values (split_ only)

  void rebuild_coarse();
  void probe_shared(const DensityFn& fn, bool identity, std::size_t probed, std::size_t chunk, cl_uint step32);
};

}  // namespace nerfcl

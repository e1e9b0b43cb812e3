// Host side of the occupancy grid (kernels/render/occupancy.cl): the update schedule, probe chunks
// through the caller's density function, serialisation and inspection exports.
#include "nerfcl/render/occupancy_grid.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>

#include "nerfcl/data/image_io.h"
#include "nerfcl/render/aabb.h"
#include "render_checks.h"

namespace nerfcl {

namespace {

constexpr char kMagic[8] = {'N', 'C', 'L', 'O', 'C', 'C', 'G', '1'};  // serialised grid, format 1
constexpr int kMaxResolution = 1024;                                  // R^3 cell indices stay below 2^32

template <typename T>
void append_bytes(std::vector<std::uint8_t>& out, const T* values, std::size_t count) {
  const auto* bytes = reinterpret_cast<const std::uint8_t*>(values);
  out.insert(out.end(), bytes, bytes + count * sizeof(T));
}

}  // namespace

void OccupancyConfig::validate() const {
  const auto fail = [](const std::string& what) { throw Error("OccupancyConfig: " + what); };
  if (resolution < 1 || resolution > kMaxResolution)
    fail("resolution must lie in [1, " + std::to_string(kMaxResolution) + "], got " + std::to_string(resolution));
  if (!(decay >= 0 && decay <= 1)) fail("decay must lie in [0, 1], got " + std::to_string(decay));
  if (!(opacity_threshold > 0 && opacity_threshold < 1))
    fail("opacity_threshold must lie in (0, 1), got " + std::to_string(opacity_threshold));
  if (!(std::isfinite(step_size) && step_size >= 0)) fail("step_size must be finite and >= 0 (0 = default)");
  if (update_interval < 1) fail("update_interval must be >= 1");
  if (!(probe_fraction >= 0 && probe_fraction <= 1)) fail("probe_fraction must lie in [0, 1]");
  if (chunk < 1) fail("chunk must be >= 1");
}

OccupancyGrid::OccupancyGrid(Context& context, const Aabb& box, int resolution)
    : OccupancyGrid(context, box, [resolution] {
        OccupancyConfig config;
        config.resolution = resolution;
        return config;
      }()) {}

OccupancyGrid::OccupancyGrid(Context& context, const Aabb& box, const OccupancyConfig& config)
    : context_(&context), box_(box), config_(config) {
  config_.validate();
  validate_box(box_, "OccupancyGrid");
  const std::size_t n = cells();
  const std::size_t c = static_cast<std::size_t>(coarse_resolution());
  density_ = DeviceBuffer<float>(context, n, "occupancy.density");
  occupancy_ = DeviceBuffer<cl_uchar>(context, n, "occupancy.occupied");
  coarse_ = DeviceBuffer<cl_uchar>(context, c * c * c, "occupancy.coarse");
  seen_ = DeviceBuffer<cl_uchar>(context, n, "occupancy.seen");
  seen_.fill(cl_uchar(1));
  density_.fill(0.0f);
  fill_occupancy(true);
}

std::size_t OccupancyGrid::cells() const {
  const std::size_t r = static_cast<std::size_t>(config_.resolution);
  return r * r * r;
}

int OccupancyGrid::coarse_resolution() const {
  return (config_.resolution + kOccupancyCoarseFactor - 1) / kOccupancyCoarseFactor;
}

float OccupancyGrid::step_size() const {
  return config_.step_size > 0 ? config_.step_size : aabb_diagonal(box_) / 1024;
}

float OccupancyGrid::sigma_threshold() const {
  return static_cast<float>(-std::log1p(-double(config_.opacity_threshold)) / step_size());
}

bool OccupancyGrid::update(std::uint64_t step, const DensityFn& fn) {
  if (step % config_.update_interval != 0) return false;
  update_cells(step, fn, false);
  return true;
}

void OccupancyGrid::update_cells(std::uint64_t step, const DensityFn& fn, bool all_cells) {
  require(static_cast<bool>(fn), "OccupancyGrid::update: no density function");
  Context& ctx = *context_;
  const std::size_t n = cells();
  const cl_uint n_cells = static_cast<cl_uint>(n);
  const cl_uint step32 = static_cast<cl_uint>(step);  // Philox counter word
  const bool warm = step < config_.warmup_steps;
  const bool identity = all_cells || warm;
  const std::size_t local = ctx.default_local_size();

  std::size_t probed = n;
  if (!identity) {
    if (flags_.size() < n) flags_ = DeviceBuffer<cl_uint>(ctx, n, "occupancy.flags");
    if (offsets_.size() < n + 1) offsets_ = DeviceBuffer<cl_uint>(ctx, n + 1, "occupancy.offsets");
    if (cell_list_.size() < n) cell_list_ = DeviceBuffer<cl_uint>(ctx, n, "occupancy.cell_list");
    ctx.run(ctx.kernel("render/occupancy.cl", "occupancy_select"), {n, local}, occupancy_, n_cells, cl_int(0),
            config_.probe_fraction, cl_uint(config_.seed), step32, flags_);
    scan_exclusive(ctx, flags_, n, offsets_, scan_);
    probed = scan_total(offsets_, n);  // the one host read: how many chunks to evaluate
    ctx.run(ctx.kernel("render/occupancy.cl", "occupancy_compact"), {n, local}, flags_, offsets_, n_cells, cell_list_);
  }
  last_probed_ = probed;

  const std::size_t chunk = std::min(config_.chunk, n);
  if (points_.size() < chunk * 3) points_ = DeviceBuffer<float>(ctx, chunk * 3, "occupancy.points");
  if (raw_sigma_.size() < chunk) raw_sigma_ = DeviceBuffer<float>(ctx, chunk, "occupancy.raw_sigma");
  // cell_list_ must be a valid buffer argument even when unused (identity).
  if (cell_list_.empty()) cell_list_ = DeviceBuffer<cl_uint>(ctx, 1, "occupancy.cell_list");
  const Aabb& b = box_;
  if (split_.range) probe_shared(fn, identity, probed, chunk, step32);
  for (std::size_t first = 0; !split_.range && first < probed; first += chunk) {
    const std::size_t count = std::min(chunk, probed - first);
    ctx.run(ctx.kernel("render/occupancy.cl", "occupancy_probe_points"), {count, local}, cell_list_, cl_int(identity),
            static_cast<cl_uint>(first), static_cast<cl_uint>(count), static_cast<cl_uint>(config_.resolution), b.lo[0],
            b.lo[1], b.lo[2], b.hi[0], b.hi[1], b.hi[2], cl_uint(config_.seed), step32, points_);
    fn(points_, count, raw_sigma_);
    ctx.run(ctx.kernel("render/occupancy.cl", "occupancy_accumulate"), {count, local}, cell_list_, cl_int(identity),
            static_cast<cl_uint>(first), static_cast<cl_uint>(count), raw_sigma_,
            density_activation_code(config_.activation), config_.decay, cl_int(config_.contracted),
            static_cast<cl_uint>(config_.resolution), b.lo[0], b.lo[1], b.lo[2], b.hi[0], b.hi[1], b.hi[2], density_);
  }
  const cl_int all_occupied = (warm && config_.occupied_during_warmup) ? 1 : 0;
  if (config_.threshold_at_mean) {
    if (mean_.empty()) mean_ = DeviceBuffer<float>(ctx, 1, "occupancy.mean");
    const std::size_t group = ctx.group_size_for(64);
    ctx.run(ctx.kernel("render/occupancy.cl", "occupancy_mean", {{"NERFCL_MEAN_GROUP", std::to_string(group)}}),
            {group, group}, density_, n_cells, mean_);
    ctx.run(ctx.kernel("render/occupancy.cl", "occupancy_threshold_mean"), {n, local}, density_, n_cells,
            sigma_threshold(), all_occupied, mean_, seen_, occupancy_);
  } else {
    ctx.run(ctx.kernel("render/occupancy.cl", "occupancy_threshold"), {n, local}, density_, n_cells, sigma_threshold(),
            all_occupied, seen_, occupancy_);
  }
  rebuild_coarse();
  if (split_.agree) {
    std::vector<std::uint8_t> grid = serialize();
    split_.agree(grid);
    deserialize(grid);
  }
}

// This rank's slice of the probes in chunks, every rank's values by split_.share, then one accumulation
// over all of them (the same inputs on every rank, so the same grid).
void OccupancyGrid::probe_shared(const DensityFn& fn, bool identity, std::size_t probed, std::size_t chunk,
                                 cl_uint step32) {
  Context& ctx = *context_;
  const std::size_t local = ctx.default_local_size();
  const Aabb& b = box_;
  const auto [own_first, own_count] = split_.range(probed);
  std::vector<float> own(own_count);
  for (std::size_t done = 0; done < own_count; done += chunk) {
    const std::size_t count = std::min(chunk, own_count - done);
    ctx.run(ctx.kernel("render/occupancy.cl", "occupancy_probe_points"), {count, local}, cell_list_, cl_int(identity),
            static_cast<cl_uint>(own_first + done), static_cast<cl_uint>(count),
            static_cast<cl_uint>(config_.resolution), b.lo[0], b.lo[1], b.lo[2], b.hi[0], b.hi[1], b.hi[2],
            cl_uint(config_.seed), step32, points_);
    fn(points_, count, raw_sigma_);
    raw_sigma_.download(own.data() + done, count);
  }
  last_probed_ = own_count;  // what this process evaluated
  const std::vector<float> all = split_.share(own);
  require(all.size() == probed, "occupancy update: the ranks shared " + std::to_string(all.size()) +
                                    " probe values for " + std::to_string(probed) + " probed cells");
  if (probed == 0) return;
  if (shared_raw_.size() < probed) shared_raw_ = DeviceBuffer<float>(ctx, cells(), "occupancy.shared_raw");
  shared_raw_.upload(all.data(), probed);
  ctx.run(ctx.kernel("render/occupancy.cl", "occupancy_accumulate"), {probed, local}, cell_list_, cl_int(identity),
          cl_uint(0), static_cast<cl_uint>(probed), shared_raw_, density_activation_code(config_.activation),
          config_.decay, cl_int(config_.contracted), static_cast<cl_uint>(config_.resolution), b.lo[0], b.lo[1],
          b.lo[2], b.hi[0], b.hi[1], b.hi[2], density_);
}

void OccupancyGrid::rebuild_coarse() {
  const std::size_t c = static_cast<std::size_t>(coarse_resolution());
  context_->run(context_->kernel("render/occupancy.cl", "occupancy_coarse"),
                {c * c * c, context_->default_local_size()}, occupancy_, static_cast<cl_uint>(config_.resolution),
                static_cast<cl_uint>(kOccupancyCoarseFactor), static_cast<cl_uint>(c), coarse_);
}

double OccupancyGrid::occupied_fraction() const {
  const std::vector<cl_uchar> occupied = occupancy_.download();
  const std::size_t n = cells();
  const std::size_t count = static_cast<std::size_t>(std::count_if(
      occupied.begin(), occupied.begin() + static_cast<std::ptrdiff_t>(n), [](cl_uchar v) { return v != 0; }));
  return double(count) / double(n);
}

void OccupancyGrid::set_occupancy(const std::vector<std::uint8_t>& occupied) {
  require(occupied.size() == cells(), "OccupancyGrid::set_occupancy: got " + std::to_string(occupied.size()) +
                                          " values for " + std::to_string(cells()) + " cells");
  std::vector<cl_uchar> bytes(occupied.size());
  for (std::size_t i = 0; i < occupied.size(); ++i) bytes[i] = occupied[i] != 0 ? 1 : 0;
  occupancy_.upload(bytes);
  rebuild_coarse();
}

void OccupancyGrid::set_seen(const std::vector<std::uint8_t>& seen) {
  require(seen.size() == cells(), "OccupancyGrid::set_seen: got " + std::to_string(seen.size()) + " values for " +
                                      std::to_string(cells()) + " cells");
  std::vector<cl_uchar> bytes(seen.size());
  for (std::size_t i = 0; i < seen.size(); ++i) bytes[i] = seen[i] != 0 ? 1 : 0;
  seen_.upload(bytes);
  std::vector<cl_uchar> occupied = occupancy_.download();
  for (std::size_t i = 0; i < occupied.size(); ++i) occupied[i] = occupied[i] && bytes[i];
  occupancy_.upload(occupied);
  rebuild_coarse();
}

void OccupancyGrid::fill_occupancy(bool occupied) {
  occupancy_.fill(cl_uchar(occupied ? 1 : 0));
  rebuild_coarse();
}

// Format 1: magic[8], u32 resolution, f32 lo[3], f32 hi[3], f32 density[R^3], u8 occupied[R^3] (host byte
// order, little-endian on every supported platform).
std::vector<std::uint8_t> OccupancyGrid::serialize() const {
  const std::size_t n = cells();
  const std::vector<float> density = density_.download();
  const std::vector<cl_uchar> occupied = occupancy_.download();
  std::vector<std::uint8_t> out;
  out.reserve(sizeof(kMagic) + 4 + 24 + n * 5);
  append_bytes(out, kMagic, sizeof(kMagic));
  const std::uint32_t resolution = static_cast<std::uint32_t>(config_.resolution);
  append_bytes(out, &resolution, 1);
  append_bytes(out, box_.lo.data(), 3);
  append_bytes(out, box_.hi.data(), 3);
  append_bytes(out, density.data(), n);
  append_bytes(out, occupied.data(), n);
  return out;
}

void OccupancyGrid::deserialize(const std::vector<std::uint8_t>& bytes) {
  const std::size_t n = cells();
  const std::size_t header = sizeof(kMagic) + 4 + 24;
  require(bytes.size() >= header && std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) == 0,
          "OccupancyGrid::deserialize: not an occupancy grid (bad magic or too short)");
  std::uint32_t resolution = 0;
  Aabb box;
  std::memcpy(&resolution, bytes.data() + 8, 4);
  std::memcpy(box.lo.data(), bytes.data() + 12, 12);
  std::memcpy(box.hi.data(), bytes.data() + 24, 12);
  require(resolution == static_cast<std::uint32_t>(config_.resolution),
          "OccupancyGrid::deserialize: stored resolution " + std::to_string(resolution) + " differs from the grid's " +
              std::to_string(config_.resolution));
  require(box.lo == box_.lo && box.hi == box_.hi, "OccupancyGrid::deserialize: stored box differs from the grid's");
  require(bytes.size() == header + n * 5, "OccupancyGrid::deserialize: expected " + std::to_string(header + n * 5) +
                                              " bytes, got " + std::to_string(bytes.size()));
  std::vector<float> density(n);
  std::memcpy(density.data(), bytes.data() + header, n * sizeof(float));
  std::vector<cl_uchar> occupied(bytes.begin() + static_cast<std::ptrdiff_t>(header + n * 4), bytes.end());
  density_.upload(density);
  occupancy_.upload(occupied);
  rebuild_coarse();
}

void OccupancyGrid::save(const std::string& path) const {
  const std::vector<std::uint8_t> bytes = serialize();
  std::ofstream file(path, std::ios::binary);
  file.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  require(static_cast<bool>(file), "OccupancyGrid::save: cannot write '" + path + "'");
}

void OccupancyGrid::load(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  require(static_cast<bool>(file), "OccupancyGrid::load: cannot open '" + path + "'");
  const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  deserialize(bytes);
}

void OccupancyGrid::export_slices_png(const std::string& path) const {
  const int r = config_.resolution;
  const int cols = static_cast<int>(std::ceil(std::sqrt(double(r))));
  const int rows = (r + cols - 1) / cols;
  const std::vector<float> density = density_.download();
  const std::vector<cl_uchar> occupied = occupancy_.download();
  const double step = step_size(), threshold = config_.opacity_threshold;
  Image image;
  image.width = cols * r;
  image.height = rows * r;
  image.channels = 1;
  image.data.assign(std::size_t(image.width) * image.height, 0.0f);
  for (int z = 0; z < r; ++z) {
    const int tile_x = (z % cols) * r, tile_y = (z / cols) * r;
    for (int y = 0; y < r; ++y) {
      for (int x = 0; x < r; ++x) {
        const std::size_t c = std::size_t(x) + std::size_t(r) * (std::size_t(y) + std::size_t(r) * z);
        const double opacity = -std::expm1(-double(density[c]) * step);
        const float value = occupied[c] ? 1.0f : static_cast<float>(0.5 * std::min(1.0, opacity / threshold));
        // Row 0 of the image is the top: y grows upwards inside each tile.
        image.data[std::size_t(tile_y + r - 1 - y) * image.width + tile_x + x] = value;
      }
    }
  }
  write_image(path, image);
}

void OccupancyGrid::export_ply(const std::string& path) const {
  const int r = config_.resolution;
  const std::vector<cl_uchar> occupied = occupancy_.download();
  std::ostringstream body;
  std::size_t count = 0;
  for (std::size_t c = 0; c < cells(); ++c) {
    if (!occupied[c]) continue;
    const std::size_t index[3] = {c % r, (c / r) % r, c / (std::size_t(r) * r)};
    for (int a = 0; a < 3; ++a) {
      const double size = (double(box_.hi[a]) - box_.lo[a]) / r;
      body << (a ? " " : "") << box_.lo[a] + (index[a] + 0.5) * size;
    }
    body << "\n";
    ++count;
  }
  std::ofstream file(path);
  file << "ply\nformat ascii 1.0\ncomment nerfcl occupancy grid: centres of occupied cells\nelement vertex " << count
       << "\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
       << body.str();
  require(static_cast<bool>(file), "OccupancyGrid::export_ply: cannot write '" + path + "'");
}

}  // namespace nerfcl

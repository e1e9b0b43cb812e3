// The device memory plan of a training run (see memory_plan.h): the buffer sizes of each module, as its
// constructor and first step allocate them.
#include "nerfcl/train/memory_plan.h"

#include <algorithm>
#include <sstream>

#include "nerfcl/nn/encode_sh.h"
#include "nerfcl/nn/hash_grid.h"
#include "nerfcl/nn/pixels8.h"
#include "nerfcl/shared/layout.h"
#include "nerfcl/train/train_step.h"

namespace nerfcl {

namespace {
constexpr std::size_t kFloat = sizeof(float), kUint = sizeof(cl_uint);

std::string mib(std::size_t bytes) {
  std::ostringstream text;
  text.precision(3);
  if (bytes >= (std::size_t(1) << 30))
    text << double(bytes) / double(std::size_t(1) << 30) << " GiB";
  else
    text << (bytes + (std::size_t(1) << 20) - 1) / (std::size_t(1) << 20) << " MiB";
  return text.str();
}

// A HashField of `rows` samples: its arena (parameters, gradients, Adam's m and v), the fixed-point
// sums of the table (8 bytes per value), the sparse update's marks and lists, and the activations of a
// training forward, a density-only pass (occupancy probes) and a backward (hash_field.cpp's Buffers and
// GradBuffers).
std::size_t hash_model_bytes(const TrainConfig& c, std::size_t* largest) {
  HashGridEncoding grid;
  grid.levels = c.hash_levels;
  grid.log2_table_size = c.hash_log2_table_size;
  grid.finest_resolution = c.hash_finest_resolution;
  const std::size_t table = grid.parameter_count(), lf = grid.output_dim();
  // The default HashFieldConfig's MLPs (field_factory.cpp sets only the grid, lr and update): density
  // L·F -> 64 -> 16, colour [16 | SH 16] -> 64 -> 64 -> 3, each layer out · (in + 1).
  const std::size_t mlp = 64 * (lf + 1) + 16 * (64 + 1) + 64 * (32 + 1) + 64 * (64 + 1) + 3 * (64 + 1);
  const std::size_t params = table + mlp;
  *largest = std::max(*largest, table * sizeof(cl_long));
  std::size_t bytes = 4 * params * kFloat + table * sizeof(cl_long);
  if (c.hash_sparse_update) bytes += grid.table_entries() * (1 + kUint);
  return bytes;
}
std::size_t hash_rows_bytes(const TrainConfig& c) {
  HashGridEncoding grid;
  grid.levels = c.hash_levels;
  const std::size_t lf = grid.output_dim(), sh = sh_output_dim(4);
  const std::size_t forward = 3 + 1 + lf + 64 + 16 + sh + 2 * 64 + 3;  // unit, mask, features, MLPs, rgb
  const std::size_t density = 3 + 1 + lf + 64 + 16;                    // the probes' density pass
  const std::size_t backward = 3 + 2 * 64 + 16 + lf;                   // rgb_z, two slots, density_out, features
  return (forward + density + backward) * kFloat;
}
}  // namespace

std::string MemoryPlan::describe() const {
  std::ostringstream text;
  text << mib(total()) << " (images " << mib(train_images) << ", shuffle " << mib(shuffle) << ", model " << mib(model)
       << ", batch " << mib(batch) << ", grid " << mib(grid) << ")";
  return text.str();
}

MemoryPlan plan_training_memory(const TrainConfig& c, const Scene& scene) {
  MemoryPlan plan;
  require(!scene.train.empty(), "plan_training_memory: the scene has no training views");
  const View& first = scene.train.front();
  const std::size_t pixels =
      std::size_t(first.intrinsics.width) * std::size_t(first.intrinsics.height) * scene.train.size();
  const bool alpha = !first.alpha.empty();
  const bool levels = encode_levels(first, scene.background).has_value();
  const std::size_t image_bytes = levels ? pixels * (alpha ? 4 : 3) : pixels * (alpha ? 16 : 12);
  plan.train_images = image_bytes + (scene.train.size() + scene.test.size()) * sizeof(nerfcl_camera);
  plan.largest = image_bytes;
  plan.shuffle = c.batching == "all" && pixels <= kStoredShufflePixels ? pixels * kUint : 0;
  plan.largest = std::max(plan.largest, plan.shuffle);

  // NerfPipeline (pipeline.cpp): R rays = batch pixels · s², S samples = R · samples per ray.
  const std::size_t s = std::size_t(std::max(1, c.supersample)), P = std::size_t(c.batch_rays), R = P * s * s;
  const std::size_t per_ray_samples = std::size_t(c.skip_empty ? c.march_budget : c.coarse_samples);
  const std::size_t S = R * per_ray_samples;
  std::size_t batch = R * (7 + 3) * kFloat;  // rays (origins, directions, keys) and their backgrounds
  batch += P * 4 * kFloat;                   // the step's pixel ids and targets
  if (s > 1) batch += P * (3 + 3) * kFloat + (c.render_supersample > 0 ? P * s * s : P) * 5 * kFloat;
  if (c.scene_space == "ndc") batch += R * 7 * kFloat;
  // The first pass's buffers: one sample per ray with skipping (PassBuffers: 25 floats and a layout per slot).
  const std::size_t pass_slots = c.skip_empty ? R : S;
  batch += pass_slots * 25 * kFloat + R * 2 * kUint;
  if (c.skip_empty) {
    // MarchPass per ray: bounds 2, the marched and kept layouts with their counts 3 + 3, composite colour,
    // depth, opacity 5, colour gradient 3; per sample: packed t, delta, points, view dirs, owner 9, density 1,
    // colour 3, weight 1, their gradients 4 (kept samples 9 and densities 1 more with early termination).
    const bool termination = std::max(c.early_termination, c.render_early_termination) > 0;
    batch += R * (2 + 3 + 3 + 5 + 3) * kFloat + S * (9 + 1 + 3 + 1 + 1 + 3) * kFloat;
    if (termination) batch += S * (9 + 1) * kFloat;
    if (c.distortion_weight > 0) batch += S * kFloat;
    // OccupancyGrid (occupancy_grid.cpp): density, occupied, seen, coarse per cell; an update's picks, their
    // scan and the cell list; one chunk of probe points and densities.
    const std::size_t cells = std::size_t(c.occupancy_resolution) * c.occupancy_resolution * c.occupancy_resolution;
    const std::size_t chunk = std::min<std::size_t>(65536, P * per_ray_samples);
    plan.grid = cells * (kFloat + 2) + cells / 512 + cells * 3 * kUint + chunk * 4 * kFloat;
  }
  if (c.model == "hash") {
    plan.model = hash_model_bytes(c, &plan.largest);
    batch += S * hash_rows_bytes(c);
  } else {
    // The seed's MLP: depth layers of width plus the view branch; activations and their gradients per sample.
    const std::size_t w = std::size_t(c.width), d = std::size_t(c.depth);
    const std::size_t params = d * w * (w + 1) + std::size_t(c.position_dim()) * w * 2 + w * (w + 1) +
                               std::size_t(c.view_width) * (w + std::size_t(c.direction_dim()) + 1) + 4 * w;
    const std::size_t networks = c.hierarchical ? 2 : 1;
    plan.model = networks * 4 * params * kFloat;
    const std::size_t fine = c.hierarchical ? R * std::size_t(c.samples_per_ray_fine()) : 0;
    batch += (S + fine) * (2 * d * w + std::size_t(c.position_dim() + c.direction_dim()) + 64) * kFloat;
    if (fine > 0) batch += fine * 25 * kFloat + R * 2 * kUint;
  }
  plan.batch = batch;
  return plan;
}

void require_plan_fits(const MemoryPlan& plan, const DeviceInfo& device, const TrainConfig& config) {
  std::string shrink = "lower --batch-rays (now " + std::to_string(config.batch_rays) + ")";
  if (config.skip_empty) shrink += ", --march-budget (now " + std::to_string(config.march_budget) + " samples/ray)";
  shrink += " or --downscale the images";
  if (plan.total() > device.global_memory)
    throw Error("this run needs about " + plan.describe() + " of device memory, more than " + device.device_name +
                "'s " + mib(device.global_memory) + " of global memory: " + shrink);
  if (plan.largest > device.max_allocation)
    throw Error("this run needs a buffer of about " + mib(plan.largest) + " (of " + plan.describe() + "), more than " +
                device.device_name + " allocates at once (" + mib(device.max_allocation) +
                ", CL_DEVICE_MAX_MEM_ALLOC_SIZE): " + shrink + ", or lower --hash-table-size");
}

}  // namespace nerfcl

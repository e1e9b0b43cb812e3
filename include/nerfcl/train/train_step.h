// One training step on the device, shared by the trainer and `bench step`: draw a batch of pixel ids,
// generate their rays, gather their colours, forward, loss, backward, optimiser step.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "nerfcl/distributed/communicator.h"
#include "nerfcl/train/pipeline.h"
#include "nerfcl/train/pixel_permutation.h"
#include "nerfcl/train/scene_device.h"

namespace nerfcl {

// The permutation of [0, count) used for epoch `epoch`: Fisher-Yates driven by Philox keyed by
// (seed, NERFCL_STREAM_RAY_SHUFFLE, epoch), so it is the same on every device and after resume.
std::vector<std::uint32_t> epoch_permutation(std::size_t count, std::uint32_t seed, std::uint32_t epoch);

// Splits of more pixels than this are shuffled by PixelPermutation, one index at a time, instead of a
// stored permutation (2^28 pixels: a 1 GiB permutation on the host and on the device).
constexpr std::size_t kStoredShufflePixels = std::size_t(1) << 28;

// Pixel ids of each step's batch. "all": consecutive slices of a per-epoch permutation of every
// training pixel (the seed's shuffled batches; the tail that does not fill a batch is skipped): a stored
// epoch_permutation up to kStoredShufflePixels pixels, a PixelPermutation beyond (pixel ids are 32-bit:
// a split of 2^32 pixels or more is refused).
// "image": batch random pixels of one random image per step (Tiny NeRF). Both depend only on
// (seed, step), so a resumed run draws the same batches. A data-parallel rank draws its share, rays
// [share.first, share.first + share.count) of each global batch of config.batch_rays rays; the
// default share is the whole batch.
class BatchSource {
 public:
  BatchSource(Context& ctx, const DeviceSplit& split, const TrainConfig& config, Slice share = {});
  // Writes this rank's rays of the batch of `step` into pixel_ids (a device copy of a permutation
  // slice, or an upload).
  void draw(std::int64_t step, DeviceBuffer<cl_uint>& pixel_ids);
  std::size_t batch() const { return share_.count; }      // rays this rank draws per step
  std::size_t first_ray() const { return share_.first; }  // index of its first ray in the global batch
  std::size_t global_batch() const { return batch_; }
  // A new share of the same global batch (speed balancing); count <= the capacity the caller allocated.
  void set_share(Slice share);
  std::size_t batches_per_epoch() const { return batches_per_epoch_; }

 private:
  const DeviceSplit& split_;
  std::size_t batch_;
  Slice share_;
  std::uint32_t seed_;
  bool per_image_;
  std::size_t batches_per_epoch_;
  DeviceBuffer<cl_uint> permutation_;  // the stored permutation (empty when shuffled by PixelPermutation)
  std::optional<PixelPermutation> implicit_;
  std::int64_t loaded_epoch_ = -1;
};

struct TrainStepBuffers {
  TrainStepBuffers(Context& ctx, std::size_t batch)
      : pixel_ids(ctx, batch, "batch.pixel_ids"), target(ctx, batch * 3, "batch.target") {}
  DeviceBuffer<cl_uint> pixel_ids;  // [batch]
  DeviceBuffer<float> target;       // [batch*3]
};

// Enqueues step `step` (no host sync unless a profiler is attached to the pipeline); read the loss
// afterwards with pipeline.read_loss().
void enqueue_train_step(Context& ctx, NerfPipeline& pipeline, const DeviceSplit& split, BatchSource& batches,
                        TrainStepBuffers& buffers, std::int64_t step, std::uint32_t seed);

}  // namespace nerfcl

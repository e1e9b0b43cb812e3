// Batches of rays and one enqueued training step.
#include "nerfcl/train/train_step.h"

#include "nerfcl/nn/pixels8.h"
#include "nerfcl/shared/philox.h"

namespace nerfcl {

std::vector<std::uint32_t> epoch_permutation(std::size_t count, std::uint32_t seed, std::uint32_t epoch) {
  std::vector<std::uint32_t> order(count);
  for (std::size_t i = 0; i < count; ++i) order[i] = static_cast<std::uint32_t>(i);
  // Fisher-Yates from the back: j uniform in [0, i) from 64 random bits (bias < 2^-32 for count < 2^32).
  for (std::size_t i = count; i > 1; --i) {
    const nerfcl_u32x4 r = nerfcl_random4(seed, NERFCL_STREAM_RAY_SHUFFLE, epoch, static_cast<nerfcl_uint>(i), 0, 0);
    const std::uint64_t bits = (std::uint64_t(r.x) << 32) | r.y;
    std::swap(order[i - 1], order[static_cast<std::size_t>(bits % i)]);
  }
  return order;
}

BatchSource::BatchSource(Context& ctx, const DeviceSplit& split, const TrainConfig& config, Slice share)
    : split_(split),
      batch_(static_cast<std::size_t>(config.batch_rays)),
      share_(share.count == 0 && share.first == 0 ? Slice{0, batch_} : share),
      seed_(config.seed),
      per_image_(config.batching == "image"),
      batches_per_epoch_(0),
      permutation_(ctx, per_image_ || split.total_pixels() > kStoredShufflePixels ? 0 : split.total_pixels(),
                   "batch.permutation") {
  require(split.total_pixels() < (std::size_t(1) << 32),
          "the training split has " + std::to_string(split.total_pixels()) +
              " pixels; pixel ids are 32-bit, so at most 2^32 - 1 are trained: --downscale the images");
  const std::size_t pool = per_image_ ? split.pixels_per_image() : split.total_pixels();
  if (batch_ > pool)
    throw Error("batch_rays = " + std::to_string(batch_) + " exceeds the " + std::to_string(pool) +
                " pixels a batch is drawn from");
  batches_per_epoch_ = split.total_pixels() / batch_;
  set_share(share_);
}

void BatchSource::set_share(Slice share) {
  require(share.first + share.count <= batch_, "batch share [" + std::to_string(share.first) + ", " +
                                                   std::to_string(share.first + share.count) +
                                                   ") exceeds the global batch of " + std::to_string(batch_) + " rays");
  share_ = share;
}

void BatchSource::draw(std::int64_t step, DeviceBuffer<cl_uint>& pixel_ids) {
  if (!per_image_) {
    const std::int64_t epoch = step / static_cast<std::int64_t>(batches_per_epoch_);
    const bool stored = split_.total_pixels() <= kStoredShufflePixels;
    if (epoch != loaded_epoch_) {  // one upload per epoch, not per step
      if (stored)
        permutation_.upload(epoch_permutation(split_.total_pixels(), seed_, static_cast<std::uint32_t>(epoch)));
      else
        implicit_.emplace(split_.total_pixels(), seed_, static_cast<std::uint32_t>(epoch));
      loaded_epoch_ = epoch;
    }
    const std::size_t slice = static_cast<std::size_t>(step % static_cast<std::int64_t>(batches_per_epoch_)) * batch_;
    if (share_.count == 0) return;
    if (stored) {
      pixel_ids.copy_from(permutation_, share_.count, slice + share_.first, 0);
      return;
    }
    std::vector<cl_uint> ids(share_.count);
    for (std::size_t r = 0; r < share_.count; ++r)
      ids[r] = static_cast<cl_uint>((*implicit_)(slice + share_.first + r));
    pixel_ids.upload(ids);
    return;
  }
  const nerfcl_uint s = static_cast<nerfcl_uint>(step);
  const std::size_t image = nerfcl_random4(seed_, NERFCL_STREAM_RAY_SHUFFLE, s, 0xffffffffu, 0, 1).x % split_.views;
  const std::size_t pixels = split_.pixels_per_image();
  std::vector<cl_uint> ids(share_.count);
  for (std::size_t i = 0; i < share_.count; ++i) {
    const nerfcl_uint r = static_cast<nerfcl_uint>(share_.first + i);  // the ray's index in the global batch
    const nerfcl_uint bits = nerfcl_random4(seed_, NERFCL_STREAM_RAY_SHUFFLE, s, r, 1, 1).x;
    ids[i] = static_cast<cl_uint>(image * pixels + bits % pixels);
  }
  if (!ids.empty()) pixel_ids.upload(ids);
}

void enqueue_train_step(Context& ctx, NerfPipeline& pipeline, const DeviceSplit& split, BatchSource& batches,
                        TrainStepBuffers& buffers, std::int64_t step, std::uint32_t seed) {
  const std::size_t batch = batches.batch();  // pixels, each traced as pipeline.subpixels() rays
  pipeline.set_step(static_cast<std::uint64_t>(step));
  const std::size_t rays = batch * pipeline.subpixels();
  batches.draw(step, buffers.pixel_ids);
  if (pipeline.subpixel_side() > 1)
    rays_generate_subpixels(ctx, split.cameras, buffers.pixel_ids, batch, pipeline.subpixel_side(),
                            static_cast<cl_uint>(batches.first_ray()), seed, static_cast<cl_uint>(step),
                            pipeline.rays(), pipeline.config().supersample_jitter);
  else if (pipeline.config().pixel_jitter)
    rays_generate_jittered(ctx, split.cameras, buffers.pixel_ids, batch, static_cast<cl_uint>(batches.first_ray()),
                           seed, static_cast<cl_uint>(step), pipeline.rays());
  else
    rays_generate(ctx, split.cameras, buffers.pixel_ids, batch, pipeline.rays());
  // Random backgrounds need the images' alpha; scenes without it train over their pixels as stored.
  const bool random_background = pipeline.config().train_background == "random" && split.has_alpha();
  const cl_uint first_ray = static_cast<cl_uint>(batches.first_ray());
  if (random_background && split.stored_as_levels())
    gather_pixels8_random_background(ctx, split.levels, split.level_channels, split.level_values, buffers.pixel_ids,
                                     batch, split.background, seed, static_cast<cl_uint>(step), buffers.target,
                                     pipeline.pixel_background(), first_ray);
  else if (random_background)
    gather_pixels_random_background(ctx, split.images, split.alpha, buffers.pixel_ids, batch, split.background, seed,
                                    static_cast<cl_uint>(step), buffers.target, pipeline.pixel_background(), first_ray);
  else if (split.stored_as_levels())
    gather_pixels8(ctx, split.levels, split.level_channels, split.level_values, split.background, buffers.pixel_ids,
                   batch, buffers.target);
  else
    gather_pixels(ctx, split.images, buffers.pixel_ids, batch, buffers.target);
  pipeline.set_random_background(random_background);
  pipeline.mark("rays + batch");
  pipeline.update_occupancy(static_cast<std::uint64_t>(step));
  pipeline.forward(rays, /*training=*/true, RandomKey{seed, static_cast<cl_uint>(step)});
  pipeline.loss(rays, buffers.target);
  pipeline.backward_and_step(rays, static_cast<std::uint64_t>(step));
}

}  // namespace nerfcl

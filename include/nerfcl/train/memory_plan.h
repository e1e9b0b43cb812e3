// The device memory a training run needs, computed from its resolved config and scene before anything
// is allocated, so that the start line can state it and a run that would not fit is refused with it.
#pragma once

#include <cstddef>
#include <string>

#include "nerfcl/cl/device.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/train/config.h"

namespace nerfcl {

// Bytes by what they hold. Each term mirrors the buffers its module allocates (the sizes in its
// constructor and its first step); tests/train/test_memory_plan.cpp checks the sum against the device
// tally of a real run. Not counted: buffers of a few KiB (scan sums, flags, layouts of levels) and what
// CLBlast allocates for itself.
struct MemoryPlan {
  std::size_t train_images = 0;  // the training split: 8-bit levels or floats (DeviceSplit), cameras
  std::size_t shuffle = 0;       // an epoch's pixel permutation (BatchSource)
  std::size_t model = 0;         // parameters, gradients, Adam's moments, the hash table's fixed-point sums
  std::size_t batch = 0;         // one step's rays and samples, and the field's activations for them
  std::size_t grid = 0;          // the occupancy grid and its probes
  std::size_t largest = 0;       // the largest single buffer (a device's CL_DEVICE_MAX_MEM_ALLOC_SIZE bounds it)
  std::size_t total() const { return train_images + shuffle + model + batch + grid; }
  // "1.23 GiB (images 256 MiB, shuffle 256 MiB, model 390 MiB, batch 300 MiB, grid 30 MiB)"
  std::string describe() const;
};

// The plan of train(): the training split uploaded (as levels when its first view is exactly 8-bit, as
// DeviceSplit then stores it), a batch of batch_rays pixels, the held-out split's cameras.
MemoryPlan plan_training_memory(const TrainConfig& config, const Scene& scene);

// Throws Error, naming the plan, the device's limit and the options that shrink it, when the plan exceeds
// the device's global memory or its largest buffer exceeds the device's largest allocation.
void require_plan_fits(const MemoryPlan& plan, const DeviceInfo& device, const TrainConfig& config);

}  // namespace nerfcl

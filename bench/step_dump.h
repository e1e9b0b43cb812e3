// The first training steps of a vanilla (seed) network written out for an independent re-computation
// (bench/torch_first_steps.py): per step the parameters before it, the batch's rays, sample depths and
// target colours, the raw densities and rendered colours, the loss and the gradients it produced.
#pragma once

#include <string>

#include "nerfcl/train/train_step.h"

namespace nerfcl::bench {

// Runs `steps` training steps from the pipeline's current state and writes DIR/manifest.json (the
// config, the network's layer layout in its parameter arena, each step's loss) and, per step k,
// DIR/step<k>_<array>.f32 (raw little-endian float32): params (before the step), grads, origins,
// directions [R*3], t, raw_sigma [R*N], target, rgb [R*3]. Only a dense single-network vanilla config
// (the seed-no-hierarchical preset) is accepted: Error otherwise.
void dump_training_steps(Context& ctx, NerfPipeline& pipeline, const DeviceSplit& split, BatchSource& batches,
                         TrainStepBuffers& buffers, int steps, const std::string& dir);

}  // namespace nerfcl::bench

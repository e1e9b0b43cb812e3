// A training run's resolved settings in words, for its start line.
#pragma once

#include <string>

#include "nerfcl/data/scene.h"
#include "nerfcl/train/config.h"

namespace nerfcl {

// "hash, empty-space skipping: 128^3 grid, step = box diagonal / 128 (/ 1024 from step 512), budget 24
// samples/ray, 16384 samples/step from 4096 rays; box 800 px across, detail level 3: finest 2048, ...".
// config is resolved (resolve_config_from_scene).
std::string describe_training(const TrainConfig& config, const Scene& scene);

}  // namespace nerfcl

// The start line's description of a resolved run.
#include "nerfcl/train/run_description.h"

#include <sstream>

#include "nerfcl/train/scene_scale.h"

namespace nerfcl {

std::string describe_training(const TrainConfig& config, const Scene& scene) {
  std::ostringstream say;
  say << config.model << ", ";
  if (config.skip_empty)
    say << "empty-space skipping: " << config.occupancy_resolution << "^3 grid, step = box diagonal / "
        << config.march_samples
        << (config.march_refined_samples > 0 ? " (/ " + std::to_string(config.march_refined_samples) + " from step " +
                                                   std::to_string(config.march_refine_after) + ")"
                                             : std::string())
        << ", budget " << config.march_budget << " samples/ray, ";
  else
    say << (config.hierarchical ? "coarse + fine, " : "coarse only, ") << config.coarse_samples
        << (config.hierarchical ? "+" + std::to_string(config.fine_samples) : std::string()) << " samples/ray, ";
  say << config.batch_description();
  if (config.supersample > 1) say << ", " << config.supersample << "x" << config.supersample << " rays per pixel";
  if (config.model == "hash") say << "; " << describe_scene_scale(config, scene);
  return say.str();
}

}  // namespace nerfcl

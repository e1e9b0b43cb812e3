// Settings "by the scene's scale": the model's finest detail, its table, the occupancy grid, the march
// step and supersampling follow how many pixels the training views put across the model's box, so one
// preset trains a 100×100 render and an 800×800 one each at its own resolution.
#pragma once

#include <string>

#include "nerfcl/data/scene.h"
#include "nerfcl/train/config.h"

namespace nerfcl {

// A config field set to this is chosen by resolve_scene_scale.
constexpr int kByTheScene = -1;

// The box's size in training pixels: the median over training views of how many pixels the model's box
// (in the units the model covers) spans at the distance of its centre,
//   world:    E · f / d           E = the box's longest side, f = the view's focal (px), d = distance of
//                                 the camera from the box centre;
//   contract: 2 · (2 h) · f / d   the inner cube of half width h (the uncontracted half of the grid);
//   ndc:      (box width in x) · W / 2   NDC's x spans the image's W pixels over [-1, 1] at every depth;
// world and contract at most the view's longer side (a view resolves no more than its frame across the
// box; a capture's cameras stand inside or near it). For the bundled 100×100 lego this is 100 pixels
// (E f / d = 103), for its 800×800 original 800.
double box_pixels(const TrainConfig& config, const Scene& scene);

// The detail level of a box of that many pixels: round(log2(pixels / kReferenceBoxPixels)) in [0, 3],
// 0 for the 100×100 scenes the level-0 values were measured on.
constexpr double kReferenceBoxPixels = 103.0;
int detail_level(double pixels);

// What the level gives each field left at kByTheScene (fields given a value keep it):
//   hash_finest_resolution   256 · 2^level   (~2.5 finest cells per pixel across the box)
//   hash_log2_table_size     16 + level      (a level's table grows with the detail it must hold)
//   occupancy_resolution     64, 128 from level 2
//   march_refined_samples    256 · 2^min(level, 2)  (the step the model trains at, about a pixel)
//   render_march_samples     512 · 2^min(level, 1)
//   occupancy_update_interval 8, 16 with a grid of 128^3 or more
//   occupancy_probe_fraction  0.25, 0.25 / 8 with a grid of 128^3 or more
//   supersample              2 at level 0 (a 100-pixel image's box filter), else 1
//   render_supersample       3 at level 0, else 1
// Call with the box, near/far and the scene space resolved (resolve_scene_space, resolve_scene_box).
void resolve_scene_scale(TrainConfig& config, const Scene& scene);

// Everything a run resolves from its scene before a pipeline is built, in order: the space
// (resolve_scene_space), near/far (the scene's unless given), the box (resolve_scene_box), then the
// settings by the scale. Then config.validate().
void resolve_config_from_scene(TrainConfig& config, const Scene& scene);

// The resolved values in words, for the run's start line: "box 800 px, detail level 3: finest 2048, table
// 2^19, 128^3 grid, ...".
std::string describe_scene_scale(const TrainConfig& config, const Scene& scene);

}  // namespace nerfcl

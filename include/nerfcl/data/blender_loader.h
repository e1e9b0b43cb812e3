// Blender synthetic scenes (nerf_synthetic): transforms_{train,val,test}.json + PNG frames.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "nerfcl/data/scene.h"

namespace nerfcl {

struct BlenderFrame {
  std::string file_path;                   // as written in the JSON, e.g. "./train/r_0"
  std::array<float, 16> transform_matrix;  // camera-to-world, row-major
};
struct BlenderTransforms {
  double camera_angle_x = 0;  // horizontal field of view, radians, in (0, pi)
  std::vector<BlenderFrame> frames;
};

// Near/far and the scene box of the Blender synthetic scenes (the NeRF paper's values).
constexpr float kBlenderNear = 2.0f;
constexpr float kBlenderFar = 6.0f;
constexpr float kBlenderBoundsHalfExtent = 1.5f;

// Parses the text of a transforms_*.json. Throws Error (prefixed with `source`) for invalid JSON,
// nesting deeper than 64, a missing/non-numeric/non-positive camera_angle_x, missing or empty
// "frames", or a frame without a string file_path or a 4x4 numeric transform_matrix.
BlenderTransforms parse_blender_transforms(const std::string& text, const std::string& source = "transforms");
// The image file of a frame: folder / file_path, with ".png" appended when file_path has no image
// extension (.png, .jpg, .jpeg, .exr, .tif, .tiff).
std::string blender_image_path(const std::string& folder, const std::string& file_path);
// The view name of a frame: file_path without a leading "./" and without an image extension.
std::string blender_view_name(const std::string& file_path);

// True when folder holds transforms_train.json.
bool is_blender_scene(const std::string& folder);
Scene load_blender_scene(const std::string& folder, const LoadOptions& options);
SceneSummary inspect_blender_scene(const std::string& folder, const LoadOptions& options);

}  // namespace nerfcl

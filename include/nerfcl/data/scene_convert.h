// Writes a Blender scene in the formats users' captures come in: instant-ngp / nerfstudio transforms.json
// (fl_x-style intrinsics, the split kept as nerfstudio's file-name lists) or a COLMAP text model (one
// PINHOLE camera, world-to-camera poses in OpenCV axes, no points, the split kept as image folders).
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "nerfcl/data/transforms_loader.h"

namespace nerfcl {

enum class ConvertFormat { Transforms, ColmapText };

struct ConvertReport {
  int views_written = 0;
};

// Source must be a Blender scene folder. Images are copied byte for byte (train/r_0.png -> train/r_0.png for
// transforms.json, images/train/r_0.png for COLMAP); poses are written as the loaders read them back:
// transforms.json as written (scale and offset left at instant-ngp's defaults, so the world is unchanged),
// COLMAP as [R | t] = inverse of camera_to_world with the camera's y and z axes negated.
ConvertReport convert_blender_scene(const std::string& source, const std::string& out_dir, ConvertFormat format);

// The text of a transforms.json, the inverse of parse_transforms_json: the camera's keys that are set at the
// root, then each of `extra`'s keys (splits, aabb_scale, ...), then the frames (file_path, transform_matrix
// and their own camera keys that are set).
std::string transforms_json_text(const TransformsCamera& camera, const std::vector<TransformsFrame>& frames,
                                 const nlohmann::json& extra = nlohmann::json::object());

}  // namespace nerfcl

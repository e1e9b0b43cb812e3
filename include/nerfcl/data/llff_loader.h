// LLFF forward-facing scenes: poses_bounds.npy (N x 17 float64) + an images_<K>/ folder.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "nerfcl/data/npy.h"
#include "nerfcl/data/scene.h"

namespace nerfcl {

// One row of poses_bounds.npy, with the rotation already in nerfcl's convention.
struct LlffCamera {
  std::array<float, 16> camera_to_world;    // row-major, OpenGL axes ([c1, -c0, c2] of the file's columns)
  double height = 0, width = 0, focal = 0;  // of the FULL-resolution images
  double near_bound = 0, far_bound = 0;
};

// Fraction of the smallest near bound used as the near plane (NeRF's LLFF loader uses 0.9).
constexpr double kLlffNearScale = 0.9;
// Every kLlffTestEvery-th image (0, 8, 16, ...) is a test view, the rest train.
constexpr int kLlffTestEvery = 8;

// Parses poses_bounds: a float64 (or float32) array of shape (N, 17), N >= 1. Throws Error for another
// dtype or shape, non-finite values, non-positive H/W/focal, near <= 0 or far <= near.
std::vector<LlffCamera> parse_poses_bounds(const NpyArray& array, const std::string& source = "poses_bounds.npy");

// The image folder of a factor: "images" for 1, else "images_<factor>".
std::string llff_image_folder_name(int factor);
// Image files of a folder (.png/.jpg/.jpeg, any case) in sorted filename order.
std::vector<std::string> llff_image_files(const std::string& folder);

bool is_llff_scene(const std::string& folder);  // folder holds poses_bounds.npy
Scene load_llff_scene(const std::string& folder, const LoadOptions& options);
SceneSummary inspect_llff_scene(const std::string& folder, const LoadOptions& options);

}  // namespace nerfcl

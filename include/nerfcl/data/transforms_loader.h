// instant-ngp / nerfstudio scenes: one transforms.json (shared or per-frame intrinsics, PINHOLE or OPENCV
// lens) beside its images, as colmap2nerf.py and ns-process-data write them.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "nerfcl/data/scene.h"

namespace nerfcl {

// instant-ngp's defaults: its loader maps a file position p to s p + o with s = 0.33, o = (0.5, 0.5, 0.5),
// which puts the Blender box [-1.5, 1.5]^3 into its unit cube; rays start kNgpNearDistance (its units)
// from the camera.
constexpr double kNgpDefaultScale = 0.33;
constexpr double kNgpDefaultOffset = 0.5;
constexpr double kNgpNearDistance = 0.1;
// nerfstudio's split when the file names none: ceil(0.9 N) frames at floor(linspace(0, N - 1)) train.
constexpr double kNerfstudioTrainFraction = 0.9;

// Intrinsics as the file states them; an absent key stays empty (resolved with the image size).
struct TransformsCamera {
  std::optional<double> fl_x, fl_y, camera_angle_x, camera_angle_y, cx, cy, w, h;
  std::optional<double> k1, k2, k3, k4, p1, p2;
  std::optional<std::string> camera_model;
};
struct TransformsFrame {
  std::string file_path;                   // as written
  std::array<float, 16> transform_matrix;  // camera-to-world, row-major, OpenGL axes (as Blender)
  TransformsCamera camera;                 // per-frame keys (override the file's)
};
struct TransformsFile {
  TransformsCamera camera;  // keys at the root
  std::vector<TransformsFrame> frames;
  double scale = kNgpDefaultScale;
  std::array<double, 3> offset{kNgpDefaultOffset, kNgpDefaultOffset, kNgpDefaultOffset};
  double aabb_scale = 1;
  // nerfstudio's explicit split (train_filenames, val_filenames, test_filenames); empty = not given.
  std::vector<std::string> train_filenames, val_filenames, test_filenames;
};

// Parses the text of a transforms.json. Throws Error (prefixed with `source`) for invalid JSON, nesting
// deeper than 64, missing or empty "frames", a frame without a string file_path or a 4x4 numeric
// transform_matrix, a non-finite or non-numeric intrinsic, scale <= 0 or aabb_scale outside [1, 128].
TransformsFile parse_transforms_json(const std::string& text, const std::string& source = "transforms.json");

// Full-resolution intrinsics of a frame (its keys over the file's): fx = fl_x, else (w / 2) / tan(camera_angle_x
// / 2); fy = fl_y, else from camera_angle_y, else fx; cx, cy default to w / 2, h / 2; w, h default to the
// image's size. camera_model PINHOLE (lens keys ignored) or OPENCV (k1 k2 p1 p2; absent = OPENCV when any is
// given); k3 or k4 other than 0, or another model, is an error naming it.
Intrinsics transforms_intrinsics(const TransformsCamera& file, const TransformsCamera& frame, int image_width,
                                 int image_height, const std::string& where);

// The world position nerfcl uses for a file position p: instant-ngp's unit-cube position s p + o mapped back
// with its defaults, (s p + o - 0.5) / 0.33, so a file without scale/offset is read as written. The box
// instant-ngp renders, its unit cube scaled by aabb_scale about 0.5, becomes [-h, h]^3, h = aabb_scale / 0.66.
std::array<float, 16> transforms_pose_to_world(const std::array<float, 16>& pose, const TransformsFile& file);
double transforms_box_half_extent(const TransformsFile& file);

bool is_transforms_scene(const std::string& folder);  // folder holds transforms.json
Scene load_transforms_scene(const std::string& folder, const LoadOptions& options);
SceneSummary inspect_transforms_scene(const std::string& folder, const LoadOptions& options);

}  // namespace nerfcl

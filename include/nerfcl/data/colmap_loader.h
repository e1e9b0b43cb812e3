// COLMAP scenes: a sparse model (text or binary; see colmap_model.h) beside an images/ folder, turned into
// nerfcl's scene: OpenGL camera-to-world poses recentred and scaled by instant-ngp's colmap2nerf rule,
// near/far and the scene box from the sparse points, the split by nerfstudio's COLMAP rule.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "nerfcl/data/colmap_model.h"
#include "nerfcl/data/scene.h"

namespace nerfcl {

// The similarity colmap2nerf applies to COLMAP's world: p' = scale * R (p - centre), where
//   R      rotates the mean of the cameras' up axes onto +z,
//   centre is the weighted mean of the closest points of every pair of optical axes (each pair's two
//          points clamped to lie in front of their cameras, weight |d_a x d_b|^2, pairs under 1e-5 left
//          out; the mean camera centre when no pair counts),
//   scale  makes the mean distance of the camera centres from the centre kColmapMeanCameraDistance.
struct PoseNormalization {
  std::array<double, 9> rotation{1, 0, 0, 0, 1, 0, 0, 0, 1};  // row-major R
  std::array<double, 3> centre{};
  double scale = 1;
  std::array<double, 3> apply_point(const std::array<double, 3>& p) const;
  std::array<float, 16> apply_pose(const std::array<float, 16>& camera_to_world) const;
};
constexpr double kColmapMeanCameraDistance = 4.0;
// Depth percentiles of each image's observed points (LLFF's imgs2poses), and the box of all points.
constexpr double kColmapNearPercentile = 0.1, kColmapFarPercentile = 99.9;
constexpr double kColmapBoxPercentile = 1.0;  // per axis, [1st, 99th] percentile of the points ...
constexpr double kColmapBoxPadding = 0.1;     // ... widened by 10% of its extent on each side
// Every kColmapTestEvery-th image in name order (0, 8, 16, ...) is a test view (nerfstudio's "interval").
constexpr int kColmapTestEvery = 8;

// camera-to-world in nerfcl's convention of a COLMAP image: [R^T | -R^T t] with the camera's y and z axes
// negated (OpenCV x right, y down, z forward -> OpenGL x right, y up, z backward).
std::array<float, 16> colmap_camera_to_world(const ColmapImage& image);
// The normalisation of a set of OpenGL camera-to-world poses (throws Error for fewer than one).
PoseNormalization colmap2nerf_normalization(const std::vector<std::array<float, 16>>& camera_to_world);

// A model's images in name order, their camera-to-world poses and colmap2nerf's normalisation of them:
// the world the COLMAP loader reads a model into and `nerfcl process` writes transforms.json in.
struct ColmapPosesByName {
  std::vector<const ColmapImage*> images;    // into the model
  std::vector<std::array<float, 16>> poses;  // colmap_camera_to_world of each, before the normalisation
  PoseNormalization normalization;
};
ColmapPosesByName colmap_poses_by_name(const ColmapModel& model);

bool is_colmap_scene(const std::string& folder);  // find_colmap_model_folder finds a model
Scene load_colmap_scene(const std::string& folder, const LoadOptions& options);
SceneSummary inspect_colmap_scene(const std::string& folder, const LoadOptions& options);

}  // namespace nerfcl

// transforms.json of a COLMAP model (see capture_transforms.h).
#include "nerfcl/capture/capture_transforms.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "nerfcl/data/colmap_loader.h"
#include "nerfcl/data/scene_convert.h"
#include "nerfcl/data/transforms_loader.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

// The value at fraction q of the sorted values (nearest rank), for the points' central range.
double quantile(std::vector<double> values, double q) {
  const std::size_t k = static_cast<std::size_t>(std::lround(q * static_cast<double>(values.size() - 1)));
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(k), values.end());
  return values[k];
}

constexpr double kPointQuantile = 0.01;  // the points' 1st-99th percentiles per axis count for the box
constexpr int kMaxAabbScale = 128;       // instant-ngp's largest

}  // namespace

CaptureTransforms capture_transforms(const ColmapModel& model, const std::string& image_folder) {
  if (model.cameras.size() != 1)
    throw Error("COLMAP model '" + model.folder + "' has " + std::to_string(model.cameras.size()) +
                " cameras; a capture processed here has one");
  if (model.images.empty()) throw Error("COLMAP model '" + model.folder + "' has no images");
  const ColmapCamera& camera = model.cameras.front();
  const Intrinsics k = colmap_intrinsics(camera, model.folder);  // throws for a model nerfcl does not read

  const ColmapPosesByName by_name = colmap_poses_by_name(model);  // the world the COLMAP loader reads it into
  const std::vector<const ColmapImage*>& images = by_name.images;
  const std::vector<std::array<float, 16>>& poses = by_name.poses;
  const PoseNormalization& normalization = by_name.normalization;

  CaptureTransforms out;
  TransformsCamera keys;
  const bool lens = k.k1 != 0 || k.k2 != 0 || k.p1 != 0 || k.p2 != 0;
  out.camera_model = lens ? "OPENCV" : "PINHOLE";
  keys.camera_model = out.camera_model;
  keys.w = camera.width;
  keys.h = camera.height;
  keys.fl_x = k.fx;
  keys.fl_y = k.fy;
  keys.cx = k.cx;
  keys.cy = k.cy;
  if (lens) {
    keys.k1 = k.k1;
    keys.k2 = k.k2;
    keys.p1 = k.p1;
    keys.p2 = k.p2;
  }
  std::vector<TransformsFrame> frames;
  double reach = 0;  // the largest |coordinate| the box must hold
  for (std::size_t i = 0; i < images.size(); ++i) {
    const std::array<float, 16> pose = normalization.apply_pose(poses[i]);
    for (int a = 0; a < 3; ++a) reach = std::max(reach, std::fabs(double(pose[a * 4 + 3])));
    frames.push_back({image_folder + "/" + images[i]->name, pose, {}});
  }
  if (!model.points.empty()) {
    std::vector<double> axis[3];
    for (const ColmapPoint& point : model.points) {
      const std::array<double, 3> p = normalization.apply_point(point.position);
      for (int a = 0; a < 3; ++a) axis[a].push_back(p[a]);
    }
    for (int a = 0; a < 3; ++a)
      reach = std::max(
          {reach, std::fabs(quantile(axis[a], kPointQuantile)), std::fabs(quantile(axis[a], 1 - kPointQuantile))});
  }
  // The transforms loader's box half width is aabb_scale / (2 kNgpDefaultScale).
  out.aabb_scale = 1;
  while (out.aabb_scale < kMaxAabbScale && out.aabb_scale / (2 * kNgpDefaultScale) < reach) out.aabb_scale *= 2;
  out.frames = static_cast<int>(frames.size());
  out.text = transforms_json_text(keys, frames, {{"aabb_scale", out.aabb_scale}});
  return out;
}

}  // namespace nerfcl

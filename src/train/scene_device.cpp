// Uploading a split's cameras and images.
#include "nerfcl/train/scene_device.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "nerfcl/nn/pixels8.h"
#include "nerfcl/render/aabb.h"
#include "nerfcl/render/contraction.h"
#include "nerfcl/render/ndc.h"
#include "nerfcl/train/model_cameras.h"

namespace nerfcl {

nerfcl_camera camera_from_view(const std::array<float, 16>& c2w, const Intrinsics& intrinsics) {
  nerfcl_camera camera{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) camera.rotation[r * 3 + c] = c2w[static_cast<std::size_t>(r * 4 + c)];
    camera.origin[r] = c2w[static_cast<std::size_t>(r * 4 + 3)];
  }
  camera.fx = intrinsics.fx;
  camera.fy = intrinsics.fy;
  camera.cx = intrinsics.cx;
  camera.cy = intrinsics.cy;
  camera.width = intrinsics.width;
  camera.height = intrinsics.height;
  camera.k1 = intrinsics.k1;
  camera.k2 = intrinsics.k2;
  camera.p1 = intrinsics.p1;
  camera.p2 = intrinsics.p2;
  return camera;
}

std::vector<float> resolve_scene_box(const Scene& scene, float near_plane, float far_plane) {
  const Aabb b = scene_box(scene, near_plane, far_plane);
  return {b.lo[0], b.lo[1], b.lo[2], b.hi[0], b.hi[1], b.hi[2]};
}

namespace {
// "ndc", "contract" or "world" by the rule of resolve_scene_space.
std::string automatic_scene_space(const TrainConfig& config, const Scene& scene) {
  // Blender and the Tiny NeRF npz are synthetic objects in a box; LLFF, COLMAP and transforms.json hold
  // photographs, and LLFF and COLMAP near bounds are measured depths.
  const bool photographed = scene.format == SceneFormat::Llff || scene.format == SceneFormat::Colmap ||
                            scene.format == SceneFormat::Transforms;
  if (!photographed) return "world";
  const bool measured_depths = scene.format == SceneFormat::Llff || scene.format == SceneFormat::Colmap;
  const bool forward_facing = viewing_axis_spread_degrees(scene) <= kForwardFacingDegrees;
  if (measured_depths && forward_facing) return "ndc";
  const bool has_alpha = !scene.train.empty() && !scene.train.front().alpha.empty();
  return !forward_facing && !has_alpha && config.skip_empty ? "contract" : "world";
}
}  // namespace

void resolve_scene_space(TrainConfig& config, const Scene& scene) {
  if (config.scene_space == "auto") {
    config.scene_space = automatic_scene_space(config, scene);
    require(config.scene_space == "world" || config.scene_box.empty(),
            "scene_box was given, and this scene would train in " + config.scene_space +
                " space, where the box is in that space's units: say --scene-space world (a world box) or " +
                config.scene_space + " (a box in its units)");
  }
  if (config.occupancy_threshold < 0)
    config.occupancy_threshold = config.scene_space == "contract" ? kContractedOccupancyThreshold : kOccupancyThreshold;
  if (config.scene_space == "contract") {
    if (config.contract_frame.empty()) {
      // Centred where the training cameras look: the point nearest their optical axes (model_cameras.h).
      std::vector<std::array<float, 16>> poses;
      for (const View& view : scene.train) poses.push_back(view.camera_to_world);
      require(!poses.empty(), "a contracted scene needs training views");
      const OrbitFrame orbit = orbit_frame(poses, scene.near_plane, scene.far_plane);
      config.contract_frame = contraction_frame_around(scene, orbit.target, config.contract_inner_scale).to_values();
    }
    const ContractionFrame frame = ContractionFrame::from_values(config.contract_frame);
    if (config.near_plane < 0) config.near_plane = scene.near_plane;
    if (config.far_plane < 0) config.far_plane = kContractedFar / frame.unit;
    if (config.scene_box.empty())
      config.scene_box = {-kContractedHalfWidth, -kContractedHalfWidth, -kContractedHalfWidth,
                          kContractedHalfWidth,  kContractedHalfWidth,  kContractedHalfWidth};
    return;
  }
  if (config.scene_space != "ndc") return;
  if (config.ndc_frame.empty()) config.ndc_frame = ndc_space_of(scene).to_values();
  config.near_plane = 0;  // t in [0, 1] covers the near plane to infinity
  config.far_plane = 1;
  if (config.scene_box.empty())
    config.scene_box = {-kNdcBoxHalfWidth, -kNdcBoxHalfWidth, -1.0f, kNdcBoxHalfWidth, kNdcBoxHalfWidth, 1.0f};
}

bool DeviceSplit::upload_levels(Context& ctx, const std::vector<View>& split, const std::string& name) {
  const auto with_alpha = [](const View& view) { return !view.alpha.empty(); };
  const bool all_alpha = std::all_of(split.begin(), split.end(), with_alpha);
  if (!all_alpha && std::any_of(split.begin(), split.end(), with_alpha)) return false;
  const int channels = all_alpha ? 4 : 3;
  const std::size_t per_view = pixels_per_image() * static_cast<std::size_t>(channels);
  // Each view is encoded and uploaded in turn (no second copy of the split on the host); one view that is
  // not exactly 8-bit (a box-downscaled or float image) sends the whole split back to floats.
  for (std::size_t i = 0; i < views; ++i) {
    const std::optional<std::vector<std::uint8_t>> encoded = encode_levels(split[i], background);
    if (!encoded) {
      levels = DeviceBuffer<cl_uchar>();
      return false;
    }
    if (i == 0) levels = DeviceBuffer<cl_uchar>(ctx, per_view * views, name + ".levels");
    levels.upload(encoded->data(), encoded->size(), i * per_view);
  }
  level_channels = channels;
  level_values = DeviceBuffer<float>(ctx, level_table(), name + ".level_values");
  return true;
}

DeviceSplit::DeviceSplit(Context& ctx, const std::vector<View>& split, const std::string& name, bool upload_images,
                         const std::array<float, 3>& composited_background, bool allow_levels)
    : background(composited_background) {
  require(!split.empty(), "split '" + name + "' has no views");
  width = split.front().intrinsics.width;
  height = split.front().intrinsics.height;
  views = split.size();
  std::vector<nerfcl_camera> host_cameras;
  for (const View& view : split) {
    require(view.intrinsics.width == width && view.intrinsics.height == height,
            "view '" + view.name + "' differs in size from the first view of split '" + name + "'");
    host_cameras.push_back(camera_from_view(view.camera_to_world, view.intrinsics));
  }
  cameras = DeviceBuffer<nerfcl_camera>(ctx, host_cameras, name + ".cameras");
  if (upload_images && allow_levels && upload_levels(ctx, split, name)) return;
  if (upload_images) {
    images = DeviceBuffer<float>(ctx, total_pixels() * 3, name + ".images");
    for (std::size_t i = 0; i < views; ++i) images.upload(split[i].rgb, i * pixels_per_image() * 3);
    const bool all_alpha =
        std::all_of(split.begin(), split.end(), [](const View& view) { return !view.alpha.empty(); });
    if (all_alpha) {
      alpha = DeviceBuffer<float>(ctx, total_pixels(), name + ".alpha");
      for (std::size_t i = 0; i < views; ++i) alpha.upload(split[i].alpha, i * pixels_per_image());
    }
  }
}

}  // namespace nerfcl

// A split of a scene on the device: one camera struct per view and all images in one stack, indexed
// by the global pixel id p = image*(W*H) + row*W + col that rays_generate and gather_pixels use.
#pragma once

#include <array>
#include <vector>

#include "nerfcl/cl/context.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/shared/layout.h"
#include "nerfcl/train/config.h"

namespace nerfcl {

// Camera of a view in the layout the ray kernels read (rotation, origin, fx, fy, cx, cy, W, H).
nerfcl_camera camera_from_view(const std::array<float, 16>& camera_to_world, const Intrinsics& intrinsics);

// The world box a model covers (hash grid, occupancy grid): the dataset's bounds when it states them,
// else the hull of every camera frustum between near and far (render/aabb.h scene_box), which holds
// every sample of every ray for object-centric and forward-facing captures alike.
// Returned as [lo x y z, hi x y z].
std::vector<float> resolve_scene_box(const Scene& scene, float near_plane, float far_plane);
// Resolves config.scene_space "auto": "ndc" for a real forward-facing capture (an LLFF or COLMAP scene
// whose viewing axes all lie within kForwardFacingDegrees of their mean); "contract" for a photographed
// 360-degree capture (LLFF, COLMAP or transforms.json, not forward-facing, images without alpha: nothing
// bounds what they show) when skip_empty is on; else "world" (an object on a background: Blender, or any
// scene with alpha). For "ndc" fills the NDC frame, near/far 0/1 and the NDC box; for "contract" the
// contraction frame (render/contraction.h) about the point nearest the training cameras' optical axes
// (orbit_frame's target), the contracted cube as the box and far = kContractedFar inner
// half widths (near stays the scene's). A scene_box given with "auto" that resolves to either is refused
// (its units would be ambiguous). A negative occupancy_threshold (the default preset's "by the scene")
// becomes kContractedOccupancyThreshold in contracted space, kOccupancyThreshold in the others. Call before
// near/far and the box are resolved from the scene.
void resolve_scene_space(TrainConfig& config, const Scene& scene);
// The occupancy thresholds "by the scene" resolves to (opacity over one step of the initial march). A
// contracted capture's grid holds its whole surroundings; at 0.01 a third to a half of its cells stay
// occupied by faint density between the cameras and the surfaces, which every ray then samples.
constexpr float kOccupancyThreshold = 0.01f;
constexpr float kContractedOccupancyThreshold = 0.05f;

struct DeviceSplit {
  // background: Scene::background, the colour the views' images were composited over at load (random-
  // background training re-composites from it). Uploaded images are stored as 8-bit levels when every
  // view's pixels are exactly levels (nn/pixels8.h: an undownscaled 8-bit image) and allow_levels, else as
  // floats.
  DeviceSplit(Context& ctx, const std::vector<View>& views, const std::string& name, bool upload_images,
              const std::array<float, 3>& background, bool allow_levels = true);
  int width = 0, height = 0;
  std::size_t views = 0;
  std::size_t pixels_per_image() const { return static_cast<std::size_t>(width) * height; }
  std::size_t total_pixels() const { return pixels_per_image() * views; }
  DeviceBuffer<nerfcl_camera> cameras;  // [views]
  DeviceBuffer<float> images;           // [views*H*W*3] when uploaded as floats, else empty
  DeviceBuffer<float> alpha;            // [views*H*W] when uploaded as floats and every view has alpha, else empty
  DeviceBuffer<cl_uchar> levels;        // [views*H*W*level_channels] when uploaded as 8-bit levels, else empty
  int level_channels = 0;               // 4 (straight colour + alpha) or 3; 0: not stored as levels
  DeviceBuffer<float> level_values;     // [256] level_table() when stored as levels
  std::array<float, 3> background{};    // the colour the images were composited over (Scene::background)
  bool has_alpha() const { return alpha.size() > 0 || level_channels == 4; }
  bool stored_as_levels() const { return level_channels > 0; }
  std::size_t image_bytes() const { return images.bytes() + alpha.bytes() + levels.bytes(); }

 private:
  // Uploads the split as levels and returns true, or leaves nothing allocated and returns false.
  bool upload_levels(Context& ctx, const std::vector<View>& split, const std::string& name);
};

}  // namespace nerfcl

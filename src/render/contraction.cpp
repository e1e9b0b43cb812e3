// The normalisation of a contracted scene (see contraction.h).
#include "nerfcl/render/contraction.h"

#include <algorithm>
#include <cmath>

#include "nerfcl/render/aabb.h"
#include "nerfcl/util/error.h"

namespace nerfcl {

std::vector<float> ContractionFrame::to_values() const { return {centre[0], centre[1], centre[2], unit}; }

ContractionFrame ContractionFrame::from_values(const std::vector<float>& values) {
  require(values.size() == 4,
          "a contraction frame has 4 values (centre xyz, unit), got " + std::to_string(values.size()));
  for (float v : values) require(std::isfinite(v), "the contraction frame has a non-finite value");
  require(values[3] > 0, "the contraction frame's unit must be > 0");
  return {{values[0], values[1], values[2]}, values[3]};
}

ContractionFrame contraction_frame_around(const Scene& scene, const std::array<float, 3>& centre, float camera_scale) {
  // The training views, so held-out views (and how many a run loads) do not move the frame.
  const std::vector<View>& views = !scene.train.empty() ? scene.train : !scene.test.empty() ? scene.test : scene.val;
  require(!views.empty(), "contraction frame of a scene without views");
  for (float c : centre) require(std::isfinite(c), "contraction frame: the centre is not finite");
  require(camera_scale > 0 && std::isfinite(camera_scale), "contraction frame: the camera scale must be > 0");
  double half = 0;
  for (const View& view : views)
    for (int a = 0; a < 3; ++a)
      half = std::max(half, std::fabs(double(view.camera_to_world[static_cast<std::size_t>(a * 4 + 3)]) -
                                      centre[static_cast<std::size_t>(a)]));
  half *= camera_scale;
  if (!(half > 1e-6)) {
    const Aabb box = scene_box(scene, scene.near_plane, scene.far_plane);
    for (int a = 0; a < 3; ++a) half = std::max(half, 0.5 * (double(box.hi[a]) - box.lo[a]));
  }
  require(half > 0 && std::isfinite(half), "contraction frame: the cameras and the scene box have no extent");
  ContractionFrame frame;
  frame.centre = centre;
  frame.unit = static_cast<float>(1.0 / half);
  return frame;
}

}  // namespace nerfcl

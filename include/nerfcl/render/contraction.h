// The contraction of unbounded space for 360-degree captures (mip-NeRF 360; kernels/common/contraction.cl
// states the map): the marcher walks each ray in normalised space y = (x - centre) unit, the occupancy
// grid and the field live in contracted space, the cube [-2, 2]^3, whose inner half [-1, 1]^3 is the
// inner cube of the scene kept as it is and whose outer shell holds everything beyond, out to infinity.
#pragma once

#include <array>
#include <vector>

#include "nerfcl/data/scene.h"

namespace nerfcl {

// The normalisation of a contracted scene: the inner cube is centre +- 1 / unit in world units.
struct ContractionFrame {
  std::array<float, 3> centre{};
  float unit = 1;                                                         // 1 / the inner cube's half width
  std::vector<float> to_values() const;                                   // 4 floats: centre, unit
  static ContractionFrame from_values(const std::vector<float>& values);  // throws Error unless 4 finite, unit > 0
};

// The contracted cube the grid and the field cover, and the far plane of a contracted march in units
// of the inner half width: a ray has crossed all but the outermost 1e-4 of contracted space (rho =
// 2 - 1e-4) there, and beyond it one step of the march spans the rest.
constexpr float kContractedHalfWidth = 2.0f;
constexpr float kContractedFar = 1e4f;

// The inner cube of an unbounded capture, about a given centre (the caller's: resolve_scene_space takes the
// point nearest every training camera's optical axis, where a capture's cameras look, as colmap2nerf
// centres its scenes): half width = camera_scale times the largest |camera centre - centre|_inf over the
// training cameras. Above 1 every camera sits inside the uncontracted region (mip-NeRF 360's and
// nerfstudio's auto-scaling, e.g. 1.1); below 1 the inner cube holds what
// the cameras look at and the cameras sit in the contracted shell, as instant-ngp's unit cube holds the
// object with the cameras outside it: the object then gets more of the grid's cells, the field's
// resolution and the march's fine steps (train/config.h contract_inner_scale). A layout whose cameras all
// sit on the centre takes the half width of the scene's own box (render/aabb.h scene_box).
ContractionFrame contraction_frame_around(const Scene& scene, const std::array<float, 3>& centre, float camera_scale);

}  // namespace nerfcl

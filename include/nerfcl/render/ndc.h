// Normalised device coordinates for forward-facing scenes (nerf-pytorch's LLFF path): rays are re-expressed
// in the frame of the average camera and mapped so that depth from the near plane to infinity becomes
// z in [-1, 1] and t in [0, 1]; the occupancy grid, the hash grid and the samplers then work in that
// bounded space unchanged.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "nerfcl/data/scene.h"
#include "nerfcl/render/rays.h"

namespace nerfcl {

// The NDC frame: the average camera (LLFF's poses_avg: centre = mean camera centre, z = the normalised
// mean of the cameras' backward axes, x = up x z normalised with up the mean of their y axes, y = z x x),
// the near plane n along its -z, and the projection scales 2 fx / W, 2 fy / H of the first view.
struct NdcSpace {
  std::array<float, 9> rotation{};       // row-major; columns = the average camera's axes in world space
  std::array<float, 3> origin{};         // the average camera's centre
  float near = 1;                        // world units along the average camera's -z
  float scale_x = 1, scale_y = 1;        // 2 fx / W, 2 fy / H
  std::vector<float> to_values() const;  // 15 floats: rotation, origin, near, scale_x, scale_y
  static NdcSpace from_values(const std::vector<float>& values);  // throws Error unless 15 finite values
};

// nerf-pytorch's near plane: 0.75 (its bd_factor) of the smallest near bound. The loaders' near plane is
// kLlffNearScale = 0.9 of it, so n = 0.75 / 0.9 of Scene::near_plane.
constexpr double kNdcNearFraction = 0.75 / 0.9;
// A camera layout is forward-facing when every viewing axis lies within this angle of their mean.
constexpr double kForwardFacingDegrees = 40.0;
// The NDC box the grid and the hash grid cover: x, y beyond [-1, 1] for cameras off the average one.
constexpr float kNdcBoxHalfWidth = 1.5f;

// Both from the training views (all views when there are none), so the held-out views a run loads do not
// change them.
NdcSpace ndc_space_of(const Scene& scene);
// The largest angle (degrees) between a camera's viewing axis and the mean viewing axis; 180 when the axes
// cancel out (no mean: cameras all around).
double viewing_axis_spread_degrees(const Scene& scene);

// NDC rays of world rays, out of place (in and out may not alias). For the ray o + s d in the average
// camera's frame (o_l = R^T (o - c), d_l = R^T d), moved to the near plane, o_l += t d_l with
// t = -(n + o_l.z) / d_l.z:
//   o' = (-a o_x / o_z, -b o_y / o_z, 1 + 2 n / o_z),
//   d' = (-a (d_x / d_z - o_x / o_z), -b (d_y / d_z - o_y / o_z), -2 n / o_z),   a = scale_x, b = scale_y,
// so o' + t' d' is the NDC image of the world point at depth o_z / (1 - t'). A ray that never reaches the
// near plane in front of the average camera (d_l.z >= 0) becomes the point at infinity, o' = (0, 0, 1),
// d' = 0: its samples see only the far end. keys are copied.
void rays_to_ndc(Context& context, const RayBuffers& world, std::size_t rays, const NdcSpace& space, RayBuffers& out);

}  // namespace nerfcl

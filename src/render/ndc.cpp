// The NDC frame of a forward-facing scene and the host routine of kernels/render/ndc.cl.
#include "nerfcl/render/ndc.h"

#include <algorithm>
#include <cmath>

#include "nerfcl/data/conventions.h"
#include "render_checks.h"

namespace nerfcl {
namespace {

using Vec3 = std::array<double, 3>;

Vec3 normalized(const Vec3& v) {
  const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  require(n > 1e-12, "NDC frame: the cameras' mean axes cancel out (not a forward-facing layout)");
  return {v[0] / n, v[1] / n, v[2] / n};
}
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

// The training views: the frame must not depend on how many held-out views a run loads (--max-test-views
// is free to change on --resume); a scene loaded without a train split falls back to all its views.
std::vector<const View*> frame_views(const Scene& scene) {
  std::vector<const View*> views;
  for (const View& view : scene.train) views.push_back(&view);
  if (views.empty())
    for (const auto* split : {&scene.val, &scene.test})
      for (const View& view : *split) views.push_back(&view);
  require(!views.empty(), "NDC frame of a scene without views");
  return views;
}

// Sum over views of column c of camera_to_world, normalised.
Vec3 mean_axis(const std::vector<const View*>& views, int c) {
  Vec3 sum{0, 0, 0};
  for (const View* view : views)
    for (int r = 0; r < 3; ++r) sum[r] += view->camera_to_world[static_cast<std::size_t>(r * 4 + c)];
  return normalized(sum);
}

}  // namespace

std::vector<float> NdcSpace::to_values() const {
  std::vector<float> values(rotation.begin(), rotation.end());
  values.insert(values.end(), origin.begin(), origin.end());
  values.insert(values.end(), {near, scale_x, scale_y});
  return values;
}

NdcSpace NdcSpace::from_values(const std::vector<float>& values) {
  require(values.size() == 15, "an NDC frame has 15 values, got " + std::to_string(values.size()));
  for (float v : values) require(std::isfinite(v), "the NDC frame has a non-finite value");
  NdcSpace space;
  std::copy(values.begin(), values.begin() + 9, space.rotation.begin());
  std::copy(values.begin() + 9, values.begin() + 12, space.origin.begin());
  space.near = values[12];
  space.scale_x = values[13];
  space.scale_y = values[14];
  require(space.near > 0 && space.scale_x > 0 && space.scale_y > 0, "the NDC frame's near and scales must be positive");
  return space;
}

NdcSpace ndc_space_of(const Scene& scene) {
  const std::vector<const View*> views = frame_views(scene);
  const Vec3 z = mean_axis(views, 2), up = mean_axis(views, 1);
  const Vec3 x = normalized(cross(up, z)), y = cross(z, x);
  NdcSpace space;
  for (int r = 0; r < 3; ++r) {
    space.rotation[static_cast<std::size_t>(r * 3 + 0)] = static_cast<float>(x[r]);
    space.rotation[static_cast<std::size_t>(r * 3 + 1)] = static_cast<float>(y[r]);
    space.rotation[static_cast<std::size_t>(r * 3 + 2)] = static_cast<float>(z[r]);
  }
  Vec3 centre{0, 0, 0};
  for (const View* view : views) {
    const std::array<float, 3> c = camera_center(view->camera_to_world);
    for (int a = 0; a < 3; ++a) centre[a] += c[a] / static_cast<double>(views.size());
  }
  for (int a = 0; a < 3; ++a) space.origin[a] = static_cast<float>(centre[a]);
  require(scene.near_plane > 0, "NDC needs the scene's near bound (positive), got " + std::to_string(scene.near_plane));
  space.near = static_cast<float>(kNdcNearFraction * scene.near_plane);
  const Intrinsics& k = views.front()->intrinsics;
  space.scale_x = 2.0f * k.fx / static_cast<float>(k.width);
  space.scale_y = 2.0f * k.fy / static_cast<float>(k.height);
  return space;
}

double viewing_axis_spread_degrees(const Scene& scene) {
  const std::vector<const View*> views = frame_views(scene);
  Vec3 sum{0, 0, 0};
  for (const View* view : views)
    for (int r = 0; r < 3; ++r) sum[r] += view->camera_to_world[static_cast<std::size_t>(r * 4 + 2)];
  // Axes that cancel out (cameras all around a sphere) have no mean: as wide as a layout can be.
  if (std::sqrt(sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]) <= 1e-9 * views.size()) return 180.0;
  const Vec3 z = normalized(sum);
  double widest = 0;
  for (const View* view : views) {
    const Vec3 axis = normalized({view->camera_to_world[2], view->camera_to_world[6], view->camera_to_world[10]});
    const double c = std::clamp(axis[0] * z[0] + axis[1] * z[1] + axis[2] * z[2], -1.0, 1.0);
    widest = std::max(widest, std::acos(c) * 180.0 / M_PI);
  }
  return widest;
}

void rays_to_ndc(Context& context, const RayBuffers& world, std::size_t rays, const NdcSpace& s, RayBuffers& out) {
  const char* routine = "rays_to_ndc";
  const cl_uint n = detail::to_uint(routine, "rays", rays);
  detail::require_size(routine, world.origins, rays * 3);
  detail::require_size(routine, world.directions, rays * 3);
  detail::require_size(routine, world.keys, rays);
  detail::require_size(routine, out.origins, rays * 3);
  detail::require_size(routine, out.directions, rays * 3);
  detail::require_size(routine, out.keys, rays);
  require(&world.origins != &out.origins, std::string(routine) + ": input and output rays must differ");
  const auto& r = s.rotation;
  context.run(context.kernel("render/ndc.cl", "rays_to_ndc"), {rays, context.default_local_size()}, world.origins,
              world.directions, world.keys, n, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], s.origin[0],
              s.origin[1], s.origin[2], s.near, s.scale_x, s.scale_y, out.origins, out.directions, out.keys);
}

}  // namespace nerfcl

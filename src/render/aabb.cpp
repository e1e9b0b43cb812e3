// Scene boxes (dataset, frustum hull) and the host routine of rays_clip_box (kernels/render/march.cl).
#include "nerfcl/render/aabb.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "nerfcl/data/conventions.h"
#include "render_checks.h"

namespace nerfcl {

Aabb blender_box() {
  Aabb box;
  box.lo = {-1.5f, -1.5f, -1.5f};
  box.hi = {1.5f, 1.5f, 1.5f};
  return box;
}

float aabb_diagonal(const Aabb& box) {
  double sum = 0;
  for (int a = 0; a < 3; ++a) sum += double(box.hi[a] - box.lo[a]) * (box.hi[a] - box.lo[a]);
  return static_cast<float>(std::sqrt(sum));
}

void validate_box(const Aabb& box, const char* routine) {
  for (int a = 0; a < 3; ++a)
    require(std::isfinite(box.lo[a]) && std::isfinite(box.hi[a]) && box.lo[a] < box.hi[a],
            std::string(routine) + ": the box needs finite lo < hi on every axis, axis " + std::to_string(a) +
                " has [" + std::to_string(box.lo[a]) + ", " + std::to_string(box.hi[a]) + "]");
}

Aabb frustum_box(const std::vector<View>& views, float near, float far) {
  require(!views.empty(), "frustum_box: no views");
  require(std::isfinite(near) && std::isfinite(far) && 0 <= near && near <= far,
          "frustum_box: needs finite 0 <= near <= far");
  Aabb box;
  box.lo.fill(std::numeric_limits<float>::max());
  box.hi.fill(-std::numeric_limits<float>::max());
  for (const View& view : views) {
    const Intrinsics& k = view.intrinsics;
    const std::array<float, 3> centre = camera_center(view.camera_to_world);
    // The frustum between near and far is convex; its corners are the 4 image-corner rays at near and far.
    for (float u : {0.0f, float(k.width)}) {
      for (float v : {0.0f, float(k.height)}) {
        const std::array<float, 3> d =
            camera_to_world_direction(view.camera_to_world, image_to_camera_direction(u, v, k.fx, k.fy, k.cx, k.cy));
        for (float t : {near, far}) {
          for (int a = 0; a < 3; ++a) {
            const float p = centre[a] + t * d[a];
            box.lo[a] = std::min(box.lo[a], p);
            box.hi[a] = std::max(box.hi[a], p);
          }
        }
      }
    }
  }
  // A degenerate (flat) box gets a sliver of thickness so cells keep a positive size.
  for (int a = 0; a < 3; ++a) {
    if (box.hi[a] - box.lo[a] < 1e-6f * (1.0f + std::fabs(box.lo[a]))) {
      box.lo[a] -= 1e-3f;
      box.hi[a] += 1e-3f;
    }
  }
  return box;
}

Aabb scene_box(const Scene& scene, float near, float far) {
  if (scene.bounds) return *scene.bounds;
  std::vector<View> views;
  for (const std::vector<View>* split : {&scene.train, &scene.val, &scene.test})
    for (const View& view : *split) {
      View pose;  // poses and intrinsics only: the pixels are not needed
      pose.camera_to_world = view.camera_to_world;
      pose.intrinsics = view.intrinsics;
      views.push_back(std::move(pose));
    }
  return frustum_box(views, near, far);
}

void rays_clip_box(Context& context, const RayBuffers& rays_in, std::size_t rays, const Aabb& box, float near,
                   float far, DeviceBuffer<float>& t_near, DeviceBuffer<float>& t_far) {
  const char* routine = "rays_clip_box";
  const cl_uint n = detail::to_uint(routine, "rays", rays);
  validate_box(box, routine);
  require(std::isfinite(near) && std::isfinite(far) && 0 <= near && near <= far,
          std::string(routine) + ": needs finite 0 <= near <= far, got near = " + std::to_string(near) +
              ", far = " + std::to_string(far));
  detail::require_size(routine, rays_in.origins, rays * 3);
  detail::require_size(routine, rays_in.directions, rays * 3);
  detail::require_size(routine, t_near, rays);
  detail::require_size(routine, t_far, rays);
  context.run(context.kernel("render/march.cl", "rays_clip_box"), {rays, context.default_local_size()}, rays_in.origins,
              rays_in.directions, n, box.lo[0], box.lo[1], box.lo[2], box.hi[0], box.hi[1], box.hi[2], near, far,
              t_near, t_far);
}

}  // namespace nerfcl

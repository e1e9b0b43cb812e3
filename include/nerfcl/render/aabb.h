// Scene bounds for empty-space skipping: the axis-aligned box rays are clipped to (the dataset's, or
// one around every camera frustum between near and far) and the per-ray [t_near, t_far] inside it.
#pragma once

#include <cstddef>
#include <vector>

#include "nerfcl/data/scene.h"
#include "nerfcl/render/rays.h"

namespace nerfcl {

// The box of the Blender synthetic scenes, [-1.5, 1.5]^3 (what their loader states in Scene::bounds).
Aabb blender_box();

// Length of the box diagonal |hi - lo| (sqrt(3) * side for a cube), in world units.
float aabb_diagonal(const Aabb& box);

// Throws Error unless every bound is finite and lo < hi on every axis; routine names the caller.
void validate_box(const Aabb& box, const char* routine);

// Box around every point o + t d, t in [near, far], of every pixel ray of the views: the hull of each
// camera frustum is spanned by its 4 image-corner rays at near and at far (d unnormalised, z = -1 in
// camera space, as rays_generate). Throws Error when views is empty or near > far.
Aabb frustum_box(const std::vector<View>& views, float near, float far);

// The scene box: scene.bounds when the dataset states one, else frustum_box over all views of every
// split, between near and far.
Aabb scene_box(const Scene& scene, float near, float far);

// rays_clip_box: per ray r, the slab intersection of o + t d with the box, intersected with [near, far]:
//   t_near[r] = max(near, max_a min(t0_a, t1_a)),  t_far[r] = min(far, min_a max(t0_a, t1_a)),
//   t{0,1}_a = (lo_a | hi_a - o_a) / d_a; an axis with d_a = 0 puts no bound when lo_a <= o_a <= hi_a
// and empties the interval otherwise. Rays that miss (t_near >= t_far) get t_near = t_far = far, an
// empty interval. A NaN in o or d gives NaN bounds. t in units of the (unnormalised) d.
// Shapes: t_near, t_far [rays]. Requires finite 0 <= near <= far and a valid box.
void rays_clip_box(Context& context, const RayBuffers& rays_in, std::size_t rays, const Aabb& box, float near,
                   float far, DeviceBuffer<float>& t_near, DeviceBuffer<float>& t_far);

}  // namespace nerfcl

// Camera rays for a batch of pixels: origins, (unnormalised) directions and per-ray RNG keys.
// Conventions (OpenGL camera, pixel centres at +0.5) are those of nerfcl_camera in shared/layout.h.
#pragma once

#include <cstddef>
#include <string>

#include "nerfcl/cl/context.h"
#include "nerfcl/shared/layout.h"

namespace nerfcl {

// One batch of rays. Directions are NOT normalised: |d| scales the sample spacing into deltas.
struct RayBuffers {
  DeviceBuffer<float> origins;     // [R*3] world-space ray origins
  DeviceBuffer<float> directions;  // [R*3] world-space directions, d = R_cam * d_cam
  DeviceBuffer<cl_uint> keys;      // [R] RNG key of each ray: its global pixel id, so noise is batch-independent

  RayBuffers() = default;
  // Allocates buffers for up to capacity rays, named "<name>.origins" etc.
  RayBuffers(Context& context, std::size_t capacity, const std::string& name = "rays");
  // Number of rays every buffer can hold.
  std::size_t capacity() const;
};

// Rays of pixel_ids[0..rays): global pixel id p = image*(W*H) + row*W + col, where W, H are those of
// cameras[0] (all cameras of a split share them) and image indexes cameras. keys = p.
// An id past the last image gives a NaN ray, so the error surfaces in the loss.
void rays_generate(Context& context, const DeviceBuffer<nerfcl_camera>& cameras, const DeviceBuffer<cl_uint>& pixel_ids,
                   std::size_t rays, RayBuffers& out);

// rays_generate through a uniformly random point of each pixel (kernels/render/rays.cl): the offset is
// Philox (seed, NERFCL_STREAM_PIXEL_JITTER, step, first_ray + i), so ray i of a step's global batch gets
// the same point on any device, batch split or rank.
void rays_generate_jittered(Context& context, const DeviceBuffer<nerfcl_camera>& cameras,
                            const DeviceBuffer<cl_uint>& pixel_ids, std::size_t rays, cl_uint first_ray, cl_uint seed,
                            cl_uint step, RayBuffers& out);

// Supersampled training rays (kernels/render/rays.cl): side^2 rays per pixel of pixel_ids[0..pixels), ray
// side^2 q + i through a Philox point (seed, NERFCL_STREAM_SUBPIXEL, step, first_pixel + q, i) of sub-pixel cell
// i of pixel q, first_pixel being pixel 0's index in the step's global batch (any split draws the same rays).
// keys = side^2 p + i. side 1..kMaxSupersample (render/supersample.h). Without jitter every ray passes through its
// cell's centre (the rays rendering traces for those pixels).
void rays_generate_subpixels(Context& context, const DeviceBuffer<nerfcl_camera>& cameras,
                             const DeviceBuffer<cl_uint>& pixel_ids, std::size_t pixels, cl_uint side,
                             cl_uint first_pixel, cl_uint seed, cl_uint step, RayBuffers& out, bool jitter = true);

// Rays of the contiguous pixels first_pixel .. first_pixel+pixels-1 (row-major) of one camera, for
// rendering a full image in chunks: side^2 rays per pixel through the centres of its side x side sub-pixel
// cells (side 1: one ray through the pixel centre). keys = side^2 (camera_index*W*H + pixel) + i. Pixels
// past W*H give NaN rays.
void rays_generate_range(Context& context, const DeviceBuffer<nerfcl_camera>& cameras, cl_uint camera_index,
                         cl_uint first_pixel, std::size_t pixels, RayBuffers& out, cl_uint side = 1);

}  // namespace nerfcl

// The transforms.json `nerfcl process` writes beside its COLMAP model: nerfstudio's keys (camera_model,
// fl_x fl_y cx cy w h, the lens terms, frames[].file_path and OpenGL camera-to-world transform_matrix),
// the poses normalised by colmap2nerf's rule as instant-ngp writes them, and an aabb_scale that holds the
// cameras and the sparse points.
#pragma once

#include <string>

#include "nerfcl/data/colmap_model.h"

namespace nerfcl {

struct CaptureTransforms {
  std::string text;          // the file's contents
  int frames = 0;            // one per registered image, by name
  int aabb_scale = 1;        // power of two in [1, 128]
  std::string camera_model;  // PINHOLE, or OPENCV when the lens has distortion terms
};

// From a model with one camera (of a model nerfcl reads: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL,
// OPENCV; SIMPLE_RADIAL and RADIAL are OPENCV with the other terms 0) and its images, whose file paths
// become image_folder + "/" + name. Poses: colmap_camera_to_world, then colmap2nerf_normalization
// (data/colmap_loader.h), the same world nerfcl's COLMAP loader makes of the model. aabb_scale: the
// smallest power of two a with a / 0.66 (the half width of the box nerfcl's transforms loader reads from it)
// at least the largest |coordinate| of every camera centre and of the 1st-99th percentiles of the points
// per axis, at most 128. Throws Error for another camera count or model, or a model without images.
CaptureTransforms capture_transforms(const ColmapModel& model, const std::string& image_folder);

}  // namespace nerfcl

// A picture of a mesh without an external renderer: triangles rasterised with a z-buffer through a
// nerfcl camera (conventions.h), shaded by the angle between the face and the view ray.
#pragma once

#include <array>

#include "nerfcl/data/image_io.h"
#include "nerfcl/data/scene.h"
#include "nerfcl/mesh/triangle_mesh.h"

namespace nerfcl {

// RGB image of intrinsics.width x height: each pixel shows the nearest triangle through its centre, coloured
// by the vertex colours (grey when the mesh has none) times 0.25 + 0.75 |cos| of the angle between the
// face normal and the ray; background white. Distortion in intrinsics is ignored (pinhole).
Image render_mesh_preview(const TriangleMesh& mesh, const std::array<float, 16>& camera_to_world,
                          const Intrinsics& intrinsics);

}  // namespace nerfcl

// Isosurface of a density lattice, by OpenVDB's volume-to-mesh (tools/VolumeToMesh.h): the lattice becomes
// a sparse level set phi = threshold - sigma (negative inside), so the empty space the caller skipped costs
// nothing, and the surface phi = 0 comes out as quads and triangles, split here into triangles.
#pragma once

#include <vector>

#include "nerfcl/data/scene.h"
#include "nerfcl/mesh/triangle_mesh.h"

namespace nerfcl {

// sigma at lattice points (i, j, k) = box.lo + (i + 0.5, j + 0.5, k + 0.5) * spacing, spacing =
// (box.hi - box.lo) / (nx, ny, nz); index i + nx (j + ny k). Points never evaluated hold 0.
struct DensityLattice {
  Aabb box;
  int nx = 0, ny = 0, nz = 0;
  std::vector<float> sigma;
  std::array<double, 3> spacing() const;
  std::array<double, 3> point(int i, int j, int k) const;
};

// The surface sigma = threshold, in world units, oriented outward (towards sigma < threshold). Outside the
// lattice sigma counts as 0, so the mesh is closed where the object meets the lattice's border.
// Throws Error for a non-positive or non-finite threshold or a lattice whose size does not match.
TriangleMesh extract_isosurface(const DensityLattice& lattice, float threshold);

}  // namespace nerfcl

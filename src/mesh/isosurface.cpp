// The isosurface sigma = threshold of a density lattice through OpenVDB's volumeToMesh.
#include "nerfcl/mesh/isosurface.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <cmath>

#include "nerfcl/util/error.h"

namespace nerfcl {

std::array<double, 3> DensityLattice::spacing() const {
  return {(static_cast<double>(box.hi[0]) - box.lo[0]) / nx, (static_cast<double>(box.hi[1]) - box.lo[1]) / ny,
          (static_cast<double>(box.hi[2]) - box.lo[2]) / nz};
}

std::array<double, 3> DensityLattice::point(int i, int j, int k) const {
  const std::array<double, 3> h = spacing();
  return {box.lo[0] + (i + 0.5) * h[0], box.lo[1] + (j + 0.5) * h[1], box.lo[2] + (k + 0.5) * h[2]};
}

TriangleMesh extract_isosurface(const DensityLattice& lattice, float threshold) {
  if (!(std::isfinite(threshold) && threshold > 0))
    throw Error("isosurface threshold must be positive and finite, got " + std::to_string(threshold));
  require(lattice.nx > 0 && lattice.ny > 0 && lattice.nz > 0 &&
              lattice.sigma.size() == static_cast<std::size_t>(lattice.nx) * lattice.ny * lattice.nz,
          "density lattice size does not match its dimensions");
  openvdb::initialize();
  // phi = threshold - sigma: negative inside, the background (sigma = 0 everywhere not set) is outside.
  // Only points with sigma > 0 become active voxels: empty space stays a sparse background.
  openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(threshold);
  openvdb::FloatGrid::Accessor access = grid->getAccessor();
  for (int k = 0; k < lattice.nz; ++k)
    for (int j = 0; j < lattice.ny; ++j)
      for (int i = 0; i < lattice.nx; ++i) {
        const float s =
            lattice.sigma[static_cast<std::size_t>(i) + lattice.nx * (j + static_cast<std::size_t>(lattice.ny) * k)];
        if (std::isnan(s))
          throw Error("density lattice holds NaN at (" + std::to_string(i) + ", " + std::to_string(j) + ", " +
                      std::to_string(k) + ")");
        if (s > 0) access.setValue(openvdb::Coord(i, j, k), threshold - s);
      }
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> triangles;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*grid, points, triangles, quads, 0.0, 0.0);
  TriangleMesh mesh;
  const std::array<double, 3> h = lattice.spacing();
  mesh.vertices.reserve(points.size());
  for (const openvdb::Vec3s& p : points)  // index space (the grid's identity transform) -> world
    mesh.vertices.push_back({static_cast<float>(lattice.box.lo[0] + (p[0] + 0.5) * h[0]),
                             static_cast<float>(lattice.box.lo[1] + (p[1] + 0.5) * h[1]),
                             static_cast<float>(lattice.box.lo[2] + (p[2] + 0.5) * h[2])});
  for (const openvdb::Vec3I& t : triangles) mesh.triangles.push_back({t[0], t[1], t[2]});
  for (const openvdb::Vec4I& q : quads) {  // split along the 0-2 diagonal
    mesh.triangles.push_back({q[0], q[1], q[2]});
    mesh.triangles.push_back({q[0], q[2], q[3]});
  }
  // OpenVDB winds faces one way for every surface; make them face outward (positive signed volume).
  if (signed_volume(mesh) < 0)
    for (auto& t : mesh.triangles) std::swap(t[1], t[2]);
  return mesh;
}

}  // namespace nerfcl

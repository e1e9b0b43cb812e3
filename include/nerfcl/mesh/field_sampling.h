// What a mesh needs from a trained field: its density on a lattice (evaluated on the device in chunks,
// blocks the occupancy grid calls empty skipped) and colours at surface points.
#pragma once

#include <cstdint>
#include <vector>

#include "nerfcl/cl/context.h"
#include "nerfcl/mesh/isosurface.h"
#include "nerfcl/nn/field.h"
#include "nerfcl/render/composite.h"

namespace nerfcl {

// A grid of occupied cells over a box (OccupancyGrid's layout: cell x + R (y + R z)); empty = no skipping.
struct OccupancyMask {
  Aabb box;
  int resolution = 0;
  std::vector<std::uint8_t> occupied;
};

struct LatticeStats {
  std::size_t evaluated = 0, skipped = 0;  // lattice points the field was asked for / left at 0
  double seconds = 0;
};

// sigma = activation(raw) of the field at every lattice point, except where the point's occupancy cell and
// its 26 neighbours are all empty (the surface cannot pass there; the neighbours keep the lattice cells that
// straddle an occupied cell's border). Chunks of at most field.capacity() points.
DensityLattice sample_density(Context& ctx, RadianceField& field, DensityActivation activation, const Aabb& box,
                              int resolution, const OccupancyMask& mask, LatticeStats* stats = nullptr);

// Colour of each vertex as the field shows it to a camera looking at the surface along -normal (so the
// view direction is -normal), in chunks of field.capacity().
std::vector<std::array<float, 3>> sample_colors(Context& ctx, RadianceField& field,
                                                const std::vector<std::array<float, 3>>& points,
                                                const std::vector<std::array<float, 3>>& normals);

}  // namespace nerfcl

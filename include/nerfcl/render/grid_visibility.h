// Which occupancy-grid cells any training camera sees (instant-ngp's mark_untrained_density_grid,
// nerfacc's mark_invisible_cells): a cell no camera sees never gets a training ray, so whatever density
// the network leaves there is unconstrained fog; such cells stay empty for good.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "nerfcl/data/scene.h"
#include "nerfcl/render/contraction.h"

namespace nerfcl {

// Seen flags [R^3] (cell ix + R (iy + R iz)) of an R^3 grid over box: a cell is seen when one of its 8
// corners or its centre lies in front of a view's near plane (camera depth > near) and projects inside its
// image widened by kSeenMargin of its size on every side (pinhole: the lens terms, a few pixels at the
// border, are covered by the margin). With a contraction the box is contracted space and each point goes
// back to world first: y = c for |c|_inf <= 1, else y = c r / |c|_inf with r = 1 / (2 - |c|_inf)
// (|c|_inf capped at 2 - 1e-4, where the outer faces stand for infinity).
constexpr double kSeenMargin = 0.05;
std::vector<std::uint8_t> cells_seen(const std::vector<View>& views, const Aabb& box, int resolution, float near,
                                     const std::optional<ContractionFrame>& contraction);

}  // namespace nerfcl

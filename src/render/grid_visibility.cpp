// Grid cells the training cameras see (see grid_visibility.h).
#include "nerfcl/render/grid_visibility.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

using Point = std::array<double, 3>;

// World position of a grid point p (contracted coordinates when contracted).
Point to_world(const Point& p, const std::optional<ContractionFrame>& contraction) {
  if (!contraction) return p;
  const double rho = std::max({std::fabs(p[0]), std::fabs(p[1]), std::fabs(p[2])});
  const double capped = std::min(rho, 2.0 - 1e-4);
  const double scale = rho <= 1 ? 1.0 : (1.0 / (2.0 - capped)) / rho;  // y = c r / rho
  Point world;
  for (int a = 0; a < 3; ++a)
    world[a] = contraction->centre[static_cast<std::size_t>(a)] + p[a] * scale / contraction->unit;
  return world;
}

// Whether view sees x: OpenGL camera (looks down -z, y up), depth = -z_camera > near, pinhole projection
// u = cx + fx x_c / depth, v = cy - fy y_c / depth inside [-m W, (1 + m) W] x [-m H, (1 + m) H].
bool sees(const View& view, const Point& x, double near) {
  const auto& m = view.camera_to_world;
  const double d[3] = {x[0] - m[3], x[1] - m[7], x[2] - m[11]};
  double c[3];
  for (int k = 0; k < 3; ++k) c[k] = m[0 * 4 + k] * d[0] + m[1 * 4 + k] * d[1] + m[2 * 4 + k] * d[2];  // R^T d
  const double depth = -c[2];
  if (!(depth > near)) return false;
  const Intrinsics& k = view.intrinsics;
  const double u = k.cx + k.fx * c[0] / depth, v = k.cy - k.fy * c[1] / depth;
  return u >= -kSeenMargin * k.width && u <= (1 + kSeenMargin) * k.width && v >= -kSeenMargin * k.height &&
         v <= (1 + kSeenMargin) * k.height;
}

bool seen_by_any(const std::vector<View>& views, const Point& x, double near) {
  return std::any_of(views.begin(), views.end(), [&](const View& view) { return sees(view, x, near); });
}

}  // namespace

std::vector<std::uint8_t> cells_seen(const std::vector<View>& views, const Aabb& box, int resolution, float near,
                                     const std::optional<ContractionFrame>& contraction) {
  require(resolution > 0, "cells_seen: resolution must be > 0");
  require(!views.empty(), "cells_seen: no views");
  const std::size_t r = static_cast<std::size_t>(resolution), lattice = r + 1;
  const auto grid_point = [&](double i, double j, double k) {
    const double f[3] = {i / resolution, j / resolution, k / resolution};
    Point p;
    for (int a = 0; a < 3; ++a) p[a] = box.lo[a] + f[a] * (double(box.hi[a]) - box.lo[a]);
    return to_world(p, contraction);
  };
  // The corners once each ((R + 1)^3 lattice points), then each cell's 8 corners and its centre.
  std::vector<std::uint8_t> corner(lattice * lattice * lattice);
  for (std::size_t k = 0; k < lattice; ++k)
    for (std::size_t j = 0; j < lattice; ++j)
      for (std::size_t i = 0; i < lattice; ++i)
        corner[i + lattice * (j + lattice * k)] = seen_by_any(views, grid_point(i, j, k), near);
  std::vector<std::uint8_t> seen(r * r * r);
  for (std::size_t k = 0; k < r; ++k)
    for (std::size_t j = 0; j < r; ++j)
      for (std::size_t i = 0; i < r; ++i) {
        bool any = false;
        for (int c = 0; c < 8 && !any; ++c)
          any = corner[(i + (c & 1)) + lattice * ((j + ((c >> 1) & 1)) + lattice * (k + (c >> 2)))] != 0;
        if (!any) any = seen_by_any(views, grid_point(i + 0.5, j + 0.5, k + 0.5), near);
        seen[i + r * (j + r * k)] = any;
      }
  return seen;
}

}  // namespace nerfcl

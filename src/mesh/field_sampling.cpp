// Density lattices and vertex colours from a field, on the device in chunks.
#include "nerfcl/mesh/field_sampling.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

// Whether the cell holding p, or one of its 26 neighbours, is occupied.
bool near_occupied(const OccupancyMask& mask, const std::array<double, 3>& p) {
  const int r = mask.resolution;
  int cell[3];
  for (int a = 0; a < 3; ++a) {
    const double u = (p[a] - mask.box.lo[a]) / (static_cast<double>(mask.box.hi[a]) - mask.box.lo[a]) * r;
    cell[a] = static_cast<int>(std::floor(u));
  }
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int x = cell[0] + dx, y = cell[1] + dy, z = cell[2] + dz;
        if (x < 0 || y < 0 || z < 0 || x >= r || y >= r || z >= r) continue;
        if (mask.occupied[static_cast<std::size_t>(x) + r * (y + static_cast<std::size_t>(r) * z)]) return true;
      }
  return false;
}

}  // namespace

DensityLattice sample_density(Context& ctx, RadianceField& field, DensityActivation activation, const Aabb& box,
                              int resolution, const OccupancyMask& mask, LatticeStats* stats) {
  if (resolution < 8 || resolution > 1024)
    throw Error("mesh resolution must be in [8, 1024], got " + std::to_string(resolution));
  for (int a = 0; a < 3; ++a)
    require(std::isfinite(box.lo[a]) && std::isfinite(box.hi[a]) && box.hi[a] > box.lo[a], "mesh box is empty");
  require(mask.occupied.empty() ||
              mask.occupied.size() == static_cast<std::size_t>(mask.resolution) * mask.resolution * mask.resolution,
          "occupancy mask size does not match its resolution");
  const auto start = std::chrono::steady_clock::now();
  DensityLattice lattice;
  lattice.box = box;
  lattice.nx = lattice.ny = lattice.nz = resolution;
  const std::size_t total = static_cast<std::size_t>(resolution) * resolution * resolution;
  lattice.sigma.assign(total, 0.0f);
  // The points to evaluate, in lattice order.
  std::vector<std::uint32_t> wanted;
  for (int k = 0; k < resolution; ++k)
    for (int j = 0; j < resolution; ++j)
      for (int i = 0; i < resolution; ++i)
        if (mask.occupied.empty() || near_occupied(mask, lattice.point(i, j, k)))
          wanted.push_back(static_cast<std::uint32_t>(i + resolution * (j + static_cast<std::size_t>(resolution) * k)));
  const std::size_t chunk = std::min<std::size_t>(field.capacity(), std::max<std::size_t>(wanted.size(), 1));
  DeviceBuffer<float> points(ctx, chunk * 3, "mesh.points");
  DeviceBuffer<float> raw(ctx, chunk, "mesh.raw_sigma");
  std::vector<float> host_points(chunk * 3);
  for (std::size_t first = 0; first < wanted.size(); first += chunk) {
    const std::size_t n = std::min(chunk, wanted.size() - first);
    for (std::size_t q = 0; q < n; ++q) {
      const std::uint32_t index = wanted[first + q];
      const int i = static_cast<int>(index % resolution), j = static_cast<int>((index / resolution) % resolution),
                k = static_cast<int>(index / (static_cast<std::size_t>(resolution) * resolution));
      const std::array<double, 3> p = lattice.point(i, j, k);
      for (int a = 0; a < 3; ++a) host_points[3 * q + a] = static_cast<float>(p[a]);
    }
    points.upload(std::vector<float>(host_points.begin(), host_points.begin() + 3 * n));
    field.density(points, n, raw);
    const std::vector<float> values = raw.download();
    for (std::size_t q = 0; q < n; ++q)
      lattice.sigma[wanted[first + q]] = density_activation_host(values[q], activation);
  }
  if (stats) {
    stats->evaluated = wanted.size();
    stats->skipped = total - wanted.size();
    stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return lattice;
}

std::vector<std::array<float, 3>> sample_colors(Context& ctx, RadianceField& field,
                                                const std::vector<std::array<float, 3>>& points,
                                                const std::vector<std::array<float, 3>>& normals) {
  require(points.size() == normals.size(), "sample_colors: points and normals differ in count");
  std::vector<std::array<float, 3>> colors(points.size(), {0, 0, 0});
  if (points.empty()) return colors;
  const std::size_t chunk = std::min(field.capacity(), points.size());
  DeviceBuffer<float> at(ctx, chunk * 3, "mesh.color_points"), dirs(ctx, chunk * 3, "mesh.color_dirs");
  DeviceBuffer<float> raw(ctx, chunk, "mesh.color_sigma"), rgb(ctx, chunk * 3, "mesh.color_rgb");
  for (std::size_t first = 0; first < points.size(); first += chunk) {
    const std::size_t n = std::min(chunk, points.size() - first);
    std::vector<float> p(3 * n), d(3 * n);
    for (std::size_t q = 0; q < n; ++q)
      for (int a = 0; a < 3; ++a) {
        p[3 * q + a] = points[first + q][a];
        // A vertex with no normal (degenerate triangles only) is seen from straight above.
        const bool has_normal = normals[first + q][0] != 0 || normals[first + q][1] != 0 || normals[first + q][2] != 0;
        d[3 * q + a] = has_normal ? -normals[first + q][a] : (a == 2 ? -1.0f : 0.0f);
      }
    at.upload(p);
    dirs.upload(d);
    field.forward(at, dirs, n, raw, rgb);
    const std::vector<float> c = rgb.download();
    for (std::size_t q = 0; q < n; ++q)
      for (int a = 0; a < 3; ++a) colors[first + q][a] = c[3 * q + a];
  }
  return colors;
}

}  // namespace nerfcl

// Orbit poses (pose_spherical of the Tiny NeRF notebook).
#include "nerfcl/train/orbit.h"

#include <cmath>

namespace nerfcl {
namespace {
using Mat4 = std::array<double, 16>;
Mat4 multiply(const Mat4& a, const Mat4& b) {
  Mat4 c{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k) c[i * 4 + j] += a[i * 4 + k] * b[k * 4 + j];
  return c;
}
}  // namespace

std::array<float, 16> pose_spherical(float theta_deg, float phi_deg, float radius) {
  const double pi = 3.14159265358979323846;
  const double th = theta_deg / 180.0 * pi, ph = phi_deg / 180.0 * pi;
  const Mat4 translate = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, radius, 0, 0, 0, 1};
  const Mat4 rot_phi = {1, 0, 0, 0, 0, std::cos(ph), -std::sin(ph), 0, 0, std::sin(ph), std::cos(ph), 0, 0, 0, 0, 1};
  const Mat4 rot_theta = {std::cos(th), 0, -std::sin(th), 0, 0, 1, 0, 0, std::sin(th), 0, std::cos(th), 0, 0, 0, 0, 1};
  const Mat4 swap = {-1, 0, 0, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 1};
  const Mat4 c2w = multiply(swap, multiply(rot_theta, multiply(rot_phi, translate)));
  std::array<float, 16> out{};
  for (int i = 0; i < 16; ++i) out[i] = static_cast<float>(c2w[i]);
  return out;
}

std::vector<std::array<float, 16>> orbit_poses(const OrbitOptions& options) {
  std::vector<std::array<float, 16>> poses;
  for (int i = 0; i < options.frames; ++i) {
    const float theta = -180.0f + 360.0f * static_cast<float>(i) / static_cast<float>(options.frames);
    poses.push_back(pose_spherical(theta, options.elevation_deg, options.radius));
  }
  return poses;
}

}  // namespace nerfcl

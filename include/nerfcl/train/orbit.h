// Camera poses on the Tiny NeRF orbit (spherical camera looking at the origin), for 360° videos.
#pragma once

#include <array>
#include <vector>

namespace nerfcl {

struct OrbitOptions {
  int frames = 40;               // poses over one full azimuth sweep
  float elevation_deg = -30.0f;  // phi of the Tiny NeRF notebook
  float radius = 4.0f;           // distance from the origin
};

// Camera-to-world (row-major 4x4) for azimuth theta and elevation phi (degrees), as the notebook's
// pose_spherical: c2w = B · R_theta · R_phi · T(radius), with B = [[-1,0,0],[0,0,1],[0,1,0]] mapping its
// y-up camera space to the Blender world (z up). The camera looks at the origin.
std::array<float, 16> pose_spherical(float theta_deg, float phi_deg, float radius);

// frames poses with theta evenly spaced in [-180, 180).
std::vector<std::array<float, 16>> orbit_poses(const OrbitOptions& options);

}  // namespace nerfcl

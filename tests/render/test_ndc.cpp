// rays_to_ndc against a double reference that does not use the closed form: the NDC image of world points
// on the ray (their projection by the average camera), which must lie on o' + t' d' at t' = 1 - o_z / p_z;
// the NDC frame of a forward-facing layout; degenerate rays.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "nerfcl/data/conventions.h"
#include "nerfcl/render/ndc.h"
#include "render/reference.h"

using namespace nerfcl;
using namespace nerfcl::testing;

namespace {

// A forward-facing rig: cameras on a small grid around (0, 0, 0) looking down -z with a little yaw/pitch.
Scene forward_facing_scene(int n, double max_tilt) {
  Scene scene;
  scene.format = SceneFormat::Llff;
  scene.near_plane = 1.8f;
  scene.far_plane = 20.0f;
  std::mt19937 gen(5);
  std::uniform_real_distribution<double> unit(-1, 1);
  for (int i = 0; i < n; ++i) {
    const double yaw = max_tilt * unit(gen), pitch = max_tilt * unit(gen);
    const double cy = std::cos(yaw), sy = std::sin(yaw), cp = std::cos(pitch), sp = std::sin(pitch);
    // R = R_y(yaw) R_x(pitch), columns = camera axes.
    const double r[9] = {cy, sy * sp, sy * cp, 0, cp, -sp, -sy, cy * sp, cy * cp};
    View view;
    view.name = "v" + std::to_string(i);
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 3; ++col) view.camera_to_world[row * 4 + col] = static_cast<float>(r[row * 3 + col]);
    view.camera_to_world[3] = static_cast<float>(0.3 * unit(gen));
    view.camera_to_world[7] = static_cast<float>(0.2 * unit(gen));
    view.camera_to_world[11] = static_cast<float>(0.1 * unit(gen));
    view.camera_to_world[15] = 1;
    view.intrinsics = Intrinsics{60, 62, 40, 30, 80, 60};
    scene.train.push_back(view);
  }
  return scene;
}

}  // namespace

TEST_CASE("rays_to_ndc maps world points on each ray onto the NDC ray at t' = 1 - o_z / p_z", "[render][ndc]") {
  Context& ctx = test_context();
  const Scene scene = forward_facing_scene(12, 0.2);
  const NdcSpace space = ndc_space_of(scene);
  CHECK(space.near == Approx(kNdcNearFraction * 1.8).epsilon(1e-6));
  CHECK(space.scale_x == Approx(2 * 60.0 / 80));
  CHECK(viewing_axis_spread_degrees(scene) < kForwardFacingDegrees);
  // The frame is a rotation: orthonormal columns, determinant +1 (right-handed, as the cameras are).
  const auto& m = space.rotation;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      const double dot = double(m[a]) * m[b] + double(m[3 + a]) * m[3 + b] + double(m[6 + a]) * m[6 + b];
      CHECK(dot == Approx(a == b ? 1.0 : 0.0).margin(1e-6));
    }
  const double det = double(m[0]) * (double(m[4]) * m[8] - double(m[5]) * m[7]) -
                     double(m[1]) * (double(m[3]) * m[8] - double(m[5]) * m[6]) +
                     double(m[2]) * (double(m[3]) * m[7] - double(m[4]) * m[6]);
  CHECK(det == Approx(1.0).margin(1e-6));
  // Rays: every 7th pixel of every camera, through conventions.h.
  std::vector<float> o, d;
  std::vector<cl_uint> keys;
  for (const View& view : scene.train)
    for (int p = 0; p < 80 * 60; p += 7) {
      const std::array<float, 3> c = camera_center(view.camera_to_world);
      const std::array<float, 3> dir = camera_to_world_direction(
          view.camera_to_world, image_to_camera_direction(pixel_center(p % 80), pixel_center(p / 80), 60, 62, 40, 30));
      o.insert(o.end(), c.begin(), c.end());
      d.insert(d.end(), dir.begin(), dir.end());
      keys.push_back(static_cast<cl_uint>(keys.size() * 3 + 1));
    }
  const std::size_t n = keys.size();
  RayBuffers world(ctx, n, "test.world");
  world.origins.upload(o);
  world.directions.upload(d);
  world.keys.upload(keys);
  RayBuffers out;
  out.origins = poisoned_floats(ctx, 3 * n, "test.ndc_origins");
  out.directions = poisoned_floats(ctx, 3 * n, "test.ndc_directions");
  out.keys = poisoned_uints(ctx, n, "test.ndc_keys");
  rays_to_ndc(ctx, world, n, space, out);
  const std::vector<float> on = out.origins.download(), dn = out.directions.download();
  const std::vector<cl_uint> kn = out.keys.download();
  // Tolerance: float rotation (~4u of |o| <= 1), the shift to the near plane and the divisions (~10u of
  // terms <= scale * |x/z| ~ 3), so ~1e-5 absolute in NDC; points far along the ray (depth 200) enter
  // through o' + t' d' with |d'| ~ 3: 3e-5 covers both.
  double worst = 0;
  for (std::size_t i = 0; i < n; ++i) {
    INFO("ray " << i);
    REQUIRE(kn[i] == keys[i]);
    // The average camera's frame, in double.
    double ol[3] = {0, 0, 0}, dl[3] = {0, 0, 0};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        ol[a] += double(space.rotation[b * 3 + a]) * (o[3 * i + b] - double(space.origin[b]));
        dl[a] += double(space.rotation[b * 3 + a]) * d[3 * i + b];
      }
    REQUIRE(dl[2] < 0);
    const double s0 = -(space.near + ol[2]) / dl[2];  // where the ray meets the near plane
    for (const double depth_factor : {1.0, 1.7, 4.0, 30.0, 200.0}) {
      const double s = s0 + (depth_factor - 1.0) * space.near / -dl[2];
      const double p[3] = {ol[0] + s * dl[0], ol[1] + s * dl[1], ol[2] + s * dl[2]};
      // NDC image of p: the average camera's projection, z from the near plane (-1) to infinity (+1).
      const double ndc[3] = {-space.scale_x * p[0] / p[2], -space.scale_y * p[1] / p[2], 1 + 2 * space.near / p[2]};
      const double t = 1 - (-space.near) / p[2];
      for (int a = 0; a < 3; ++a) worst = std::max(worst, std::fabs(on[3 * i + a] + t * dn[3 * i + a] - ndc[a]));
    }
  }
  CHECK(worst < 3e-5);
  CHECK(guard_damage(on, 3 * n) == 0);
  CHECK(guard_damage(kn, n) == 0);
}

TEST_CASE("rays_to_ndc: a ray away from the near plane is the point at infinity, NaN stays NaN", "[render][ndc]") {
  Context& ctx = test_context();
  NdcSpace space;
  space.rotation = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  space.near = 1;
  RayBuffers world(ctx, 3, "test.world");
  world.origins.upload(std::vector<float>{0, 0, 0, 0, 0, 0, 0, 0, 0});
  world.directions.upload(std::vector<float>{0.1f, 0, 1, 1, 0, 0, 0, std::nanf(""), std::nanf("")});
  world.keys.upload(std::vector<cl_uint>{1, 2, 3});
  RayBuffers out(ctx, 3, "test.out");
  rays_to_ndc(ctx, world, 3, space, out);
  const std::vector<float> on = out.origins.download(), dn = out.directions.download();
  for (int r = 0; r < 2; ++r) {
    CHECK((on[3 * r] == 0 && on[3 * r + 1] == 0 && on[3 * r + 2] == 1));
    CHECK((dn[3 * r] == 0 && dn[3 * r + 1] == 0 && dn[3 * r + 2] == 0));
  }
  CHECK(std::isnan(on[6]));
  CHECK(std::isnan(dn[8]));
}

TEST_CASE("the forward-facing test: a 360-degree ring is not, a tilted rig is", "[render][ndc]") {
  CHECK(viewing_axis_spread_degrees(forward_facing_scene(20, 0.3)) < 25);
  Scene ring = forward_facing_scene(1, 0.0);
  ring.train.clear();
  for (int i = 0; i < 8; ++i) {
    const double a = 2 * M_PI * i / 8;
    View view;
    view.name = "ring";
    view.camera_to_world = {static_cast<float>(std::cos(a)),  0, static_cast<float>(std::sin(a)), 0, 0, 1, 0, 0,
                            static_cast<float>(-std::sin(a)), 0, static_cast<float>(std::cos(a)), 0, 0, 0, 0, 1};
    view.intrinsics = Intrinsics{60, 60, 40, 30, 80, 60};
    ring.train.push_back(view);
  }
  CHECK(viewing_axis_spread_degrees(ring) == 180.0);  // the eight axes cancel out: no mean, as wide as can be
  ring.train.resize(3);                               // three cameras 0, 45, 90 degrees: spread 45
  CHECK(viewing_axis_spread_degrees(ring) == Approx(45.0).margin(1e-3));
  const NdcSpace s = NdcSpace::from_values(ndc_space_of(forward_facing_scene(4, 0.1)).to_values());
  CHECK(s.near > 0);
  CHECK_THROWS_WITH(NdcSpace::from_values({1, 2, 3}), Catch::Contains("15 values"));
}

// The model folder's cameras file (round trip, malformed files) and the orbit frame a viewer starts
// from, against poses whose answer is known in closed form.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "nerfcl/train/model_cameras.h"
#include "nerfcl/util/error.h"

using namespace nerfcl;
namespace fs = std::filesystem;

namespace {
using Vec3 = std::array<double, 3>;
Vec3 normalized(Vec3 v) {
  const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  return {v[0] / n, v[1] / n, v[2] / n};
}
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
// Camera-to-world (OpenGL: looks down -z) at position, looking at target, with world up z.
std::array<float, 16> look_at(const Vec3& position, const Vec3& target) {
  const Vec3 forward = normalized({target[0] - position[0], target[1] - position[1], target[2] - position[2]});
  const Vec3 right = normalized(cross(forward, {0, 0, 1}));
  const Vec3 up = cross(right, forward);
  std::array<float, 16> m{};
  for (int r = 0; r < 3; ++r) {
    m[r * 4 + 0] = float(right[r]);
    m[r * 4 + 1] = float(up[r]);
    m[r * 4 + 2] = float(-forward[r]);
    m[r * 4 + 3] = float(position[r]);
  }
  m[15] = 1;
  return m;
}
fs::path temp_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("nerfcl_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}
}  // namespace

TEST_CASE("orbit frame: cameras on a sphere looking at a point", "[train][cameras]") {
  // Two rings (elevation 20 and 50 degrees, 8 azimuths each) of radius 3 around (0.5, -0.2, 1): every
  // optical axis passes through the centre, so the least-squares point is the centre (float rounding of
  // the poses, ~1e-7 relative, bounds the error); the ring's up vectors cancel sideways, so up = +z.
  const Vec3 centre = {0.5, -0.2, 1.0};
  std::vector<std::array<float, 16>> poses;
  for (double elevation : {20.0, 50.0})
    for (int i = 0; i < 8; ++i) {
      const double az = i * 3.14159265358979323846 / 4, el = elevation * 3.14159265358979323846 / 180;
      poses.push_back(look_at({centre[0] + 3 * std::cos(el) * std::cos(az), centre[1] + 3 * std::cos(el) * std::sin(az),
                               centre[2] + 3 * std::sin(el)},
                              centre));
    }
  const OrbitFrame frame = orbit_frame(poses, 2.0f, 6.0f);
  for (int i = 0; i < 3; ++i) CHECK(frame.target[i] == Approx(centre[i]).margin(1e-5));
  CHECK(frame.up[0] == Approx(0).margin(1e-6));
  CHECK(frame.up[1] == Approx(0).margin(1e-6));
  CHECK(frame.up[2] == Approx(1).margin(1e-6));
  CHECK(frame.radius == Approx(3).epsilon(1e-6));
}

TEST_CASE("orbit frame: parallel axes (forward-facing) fall back to the mean camera and mid depth",
          "[train][cameras]") {
  // A 3x3 grid of cameras in the plane y = -5 looking along +y: the axes never meet (the normal matrix
  // has a zero eigenvalue along y), so target = mean centre + y (near + far) / 2 = (0, -5 + 3, 0).
  std::vector<std::array<float, 16>> poses;
  for (int i = -1; i <= 1; ++i)
    for (int j = -1; j <= 1; ++j) poses.push_back(look_at({0.3 * i, -5, 0.2 * j}, {0.3 * i, 0, 0.2 * j}));
  const OrbitFrame frame = orbit_frame(poses, 1.0f, 5.0f);
  CHECK(frame.target[0] == Approx(0).margin(1e-6));
  CHECK(frame.target[1] == Approx(-2).margin(1e-6));
  CHECK(frame.target[2] == Approx(0).margin(1e-6));
  CHECK(frame.up[2] == Approx(1).margin(1e-6));
  CHECK_THROWS_WITH(orbit_frame({}, 1, 2), Catch::Contains("no camera poses"));
}

TEST_CASE("orbit frame of the bundled lego: the origin, z up, radius 4.03", "[train][cameras]") {
  LoadOptions options;
  options.splits = {"train", "test"};
  options.downscale = 4;
  const Scene scene = load_scene(std::string(NERFCL_SOURCE_DIR) + "/data/lego_100", options);
  const ModelCameras cameras = model_cameras_from_scene(scene, 2.0f, 6.0f);
  CHECK(cameras.views.size() == scene.train.size() + scene.test.size());
  CHECK(cameras.views.front().name == scene.train.front().name);
  // The Blender cameras all look at the origin from 4.03 units (their poses are stored with 6 digits).
  for (int i = 0; i < 3; ++i) CHECK(std::fabs(cameras.orbit.target[i]) < 0.02f);
  // Their mean up is 5.3 degrees off +z (the views are not spread evenly): snapped to +z.
  CHECK(cameras.orbit.up == std::array<float, 3>{0, 0, 1});
  CHECK(cameras.orbit.radius == Approx(4.031).margin(0.01));
}

TEST_CASE("cameras.json round-trips exactly and malformed files are named", "[train][cameras]") {
  const fs::path dir = temp_dir("model_cameras");
  CHECK_FALSE(read_model_cameras(dir.string()).has_value());
  ModelCameras cameras;
  cameras.background = {1, 0.5f, 0.25f};
  cameras.near_plane = 2;
  cameras.far_plane = 6;
  cameras.orbit = {{0.1f, 0.2f, 0.3f}, {0, 0, 1}, 4.0311f};
  ModelCamera view{"test/r_0", look_at({1.234567, -3.1, 2.2}, {0, 0, 0}), {}};
  view.intrinsics = {138.88778f, 138.88778f, 50, 50, 100, 100};
  ModelCamera lens = view;  // an OpenCV lens, as the fox's
  lens.name = "train/fox";
  lens.intrinsics.k1 = -0.0213f, lens.intrinsics.k2 = 0.0043f, lens.intrinsics.p1 = 1.2e-4f,
  lens.intrinsics.p2 = -7e-5f;
  cameras.views = {view, lens};
  write_model_cameras(dir.string(), cameras);
  const auto back = read_model_cameras(dir.string());
  REQUIRE(back.has_value());
  CHECK(back->background == cameras.background);
  CHECK(back->orbit.target == cameras.orbit.target);
  CHECK(back->orbit.radius == cameras.orbit.radius);
  REQUIRE(back->views.size() == 2);
  CHECK(back->views[0].name == "test/r_0");
  CHECK(back->views[0].camera_to_world == view.camera_to_world);  // bit-exact floats
  CHECK(back->views[0].intrinsics.fx == view.intrinsics.fx);
  CHECK(back->views[0].intrinsics.k1 == 0.0f);
  const Intrinsics& k = back->views[1].intrinsics;
  CHECK((k.k1 == lens.intrinsics.k1 && k.k2 == lens.intrinsics.k2 && k.p1 == lens.intrinsics.p1 &&
         k.p2 == lens.intrinsics.p2));

  const auto write = [&](const std::string& text) { std::ofstream(dir / kCamerasFile) << text; };
  write("{not json");
  CHECK_THROWS_WITH(read_model_cameras(dir.string()), Catch::Contains("cameras.json is malformed"));
  write(R"({"background": [1, 1, 1], "near": 2, "far": 6, "views": []})");
  CHECK_THROWS_WITH(read_model_cameras(dir.string()), Catch::Contains("orbit"));
  write(R"({"background": [1, 1], "near": 2, "far": 6, "orbit": {}, "views": []})");
  CHECK_THROWS_WITH(read_model_cameras(dir.string()), Catch::Contains("background must be an array of 3"));
  write(R"({"background": [1, 1, 1], "near": 2, "far": 6, "orbit": {"target": [0, 0, 0], "up": [0, 0, 1],
            "radius": 4}, "views": [{"name": "v", "camera_to_world": [0,0,0,0, 0,0,0,0, 0,0,0,0, 0,0,0,1],
            "width": 10, "height": 10, "fx": 5, "fy": 5, "cx": 5, "cy": 5}]})");
  CHECK_THROWS_WITH(read_model_cameras(dir.string()), Catch::Contains("'v'"));
  write(R"({"background": [1, 1, 1], "near": 2, "far": 6, "orbit": {"target": [0, 0, 0], "up": [0, 0, 1],
            "radius": 4}, "views": [{"name": "w", "camera_to_world": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1],
            "width": -3, "height": 10, "fx": 5, "fy": 5, "cx": 5, "cy": 5}]})");
  CHECK_THROWS_WITH(read_model_cameras(dir.string()), Catch::Contains("invalid intrinsics"));
  // A file from before lenses (no k1 .. p2) reads as pinhole cameras.
  write(R"({"background": [1, 1, 1], "near": 2, "far": 6, "orbit": {"target": [0, 0, 0], "up": [0, 0, 1],
            "radius": 4}, "views": [{"name": "w", "camera_to_world": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1],
            "width": 10, "height": 10, "fx": 5, "fy": 5, "cx": 5, "cy": 5}]})");
  const auto old = read_model_cameras(dir.string());
  REQUIRE(old.has_value());
  CHECK((old->views[0].intrinsics.k1 == 0.0f && old->views[0].intrinsics.p2 == 0.0f));
  fs::remove_all(dir);
}

TEST_CASE("orbit frames of scenes the rule was not fitted on: chair (object) and fern (forward-facing)",
          "[train][cameras]") {
  LoadOptions options;
  options.splits = {"train", "test"};
  options.downscale = 4;
  // The chair's cameras look at the origin like the lego's: the axes meet there, up is +z.
  const Scene chair = load_scene(std::string(NERFCL_SOURCE_DIR) + "/data/chair_100", options);
  const ModelCameras a = model_cameras_from_scene(chair, 2.0f, 6.0f);
  for (int i = 0; i < 3; ++i) CHECK(std::fabs(a.orbit.target[i]) < 0.05f);
  CHECK(a.orbit.up == std::array<float, 3>{0, 0, 1});
  // Fern: near-parallel axes, so the fallback: the target lies in front of every camera, about mid-depth.
  LoadOptions llff;
  llff.splits = {"train", "test"};
  const Scene fern = load_scene(std::string(NERFCL_SOURCE_DIR) + "/data/fern", llff);
  const ModelCameras b = model_cameras_from_scene(fern, fern.near_plane, fern.far_plane);
  INFO("fern target " << b.orbit.target[0] << " " << b.orbit.target[1] << " " << b.orbit.target[2] << " radius "
                      << b.orbit.radius << " near " << fern.near_plane << " far " << fern.far_plane);
  for (const ModelCamera& view : b.views) {
    const auto& m = view.camera_to_world;
    const double depth =
        -(m[2] * (b.orbit.target[0] - m[3]) + m[6] * (b.orbit.target[1] - m[7]) + m[10] * (b.orbit.target[2] - m[11]));
    CHECK(depth > fern.near_plane);
  }
  CHECK(b.orbit.radius > fern.near_plane);
  CHECK(b.orbit.radius < fern.far_plane);
}

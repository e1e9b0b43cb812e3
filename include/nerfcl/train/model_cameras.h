// DIR/cameras.json of a model folder: the training scene's cameras (poses and intrinsics of the train
// and test views), its background and an orbit frame, so a viewer needs the model folder alone.
#pragma once

#include <array>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "nerfcl/data/scene.h"

namespace nerfcl {

constexpr const char* kCamerasFile = "cameras.json";

struct ModelCamera {
  std::string name;                         // "train/r_0", "test/r_12", ...
  std::array<float, 16> camera_to_world{};  // row-major, OpenGL convention (data/conventions.h)
  Intrinsics intrinsics;
};

// The frame a viewer orbits in: a point the cameras look at, the scene's up direction and the cameras'
// mean distance from that point.
struct OrbitFrame {
  std::array<float, 3> target{};
  std::array<float, 3> up{0, 0, 1};
  float radius = 4;
};

struct ModelCameras {
  std::array<float, 3> background{};  // the colour behind every ray (Scene::background)
  float near_plane = 0, far_plane = 0;
  std::vector<ModelCamera> views;  // train views, then test views
  OrbitFrame orbit;
};

// Orbit frame of a set of camera poses (camera-to-world, OpenGL convention):
//   up = normalise(sum_i y_i), y_i the camera's up axis (column 1), snapped to the nearest world axis
//        when within 10 degrees of it;
//   target = argmin_p sum_i |(I - f_i f_i^T)(p - o_i)|^2, the point nearest every optical axis
//            (o_i the centre, f_i = -z_i the viewing direction), solved from the 3x3 normal equations
//            sum_i (I - f_i f_i^T) p = sum_i (I - f_i f_i^T) o_i;
//   when the axes are near parallel (forward-facing captures: smallest eigenvalue of the normal matrix
//   under 1% of the view count), target = mean(o_i) + mean(f_i) * (near + far) / 2 instead;
//   radius = mean_i |o_i - target|.
// Throws Error for no poses.
OrbitFrame orbit_frame(const std::vector<std::array<float, 16>>& camera_to_world, float near_plane, float far_plane);

// The cameras of a loaded scene's train and test splits.
ModelCameras model_cameras_from_scene(const Scene& scene, float near_plane, float far_plane);

// The JSON form of cameras (what cameras.json holds and what the viewer's /api/info serves): background,
// near, far, orbit {target, up, radius}, views [{name, camera_to_world, width, height, fx, fy, cx, cy, k1, k2,
// p1, p2}] (the lens terms are read as 0 when absent).
nlohmann::json model_cameras_json(const ModelCameras& cameras);
// Written durably (write_file_atomic) to DIR/cameras.json; read back exactly (floats round-trip).
void write_model_cameras(const std::string& model_dir, const ModelCameras& cameras);
// nullopt when DIR/cameras.json does not exist; Error naming the file and field when it is malformed.
std::optional<ModelCameras> read_model_cameras(const std::string& model_dir);

}  // namespace nerfcl

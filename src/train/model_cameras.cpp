// The cameras file of a model folder, and the orbit frame a viewer starts from.
#include "nerfcl/train/model_cameras.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "nerfcl/train/checkpoint.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {
using Vec3 = std::array<double, 3>;
using Mat3 = std::array<double, 9>;  // row-major

Vec3 column(const std::array<float, 16>& m, int c) { return {m[c], m[4 + c], m[8 + c]}; }
double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3 normalized(const Vec3& v) {
  const double n = std::sqrt(dot(v, v));
  return n > 0 ? Vec3{v[0] / n, v[1] / n, v[2] / n} : Vec3{0, 0, 1};
}
double determinant(const Mat3& a) {
  return a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) + a[2] * (a[3] * a[7] - a[4] * a[6]);
}

// Eigenvalues of a symmetric 3x3 matrix, smallest first (the trigonometric closed form: with
// q = tr/3 and B = (A - qI)/p, p = sqrt(tr((A - qI)^2)/6), the eigenvalues are q + 2p cos(phi + 2k pi/3),
// phi = acos(det(B)/2)/3).
double smallest_eigenvalue(const Mat3& a) {
  const double off = a[1] * a[1] + a[2] * a[2] + a[5] * a[5];
  if (off == 0) return std::min({a[0], a[4], a[8]});
  const double q = (a[0] + a[4] + a[8]) / 3;
  const double p2 = (a[0] - q) * (a[0] - q) + (a[4] - q) * (a[4] - q) + (a[8] - q) * (a[8] - q) + 2 * off;
  const double p = std::sqrt(p2 / 6);
  Mat3 b = a;
  for (int i : {0, 4, 8}) b[i] -= q;
  for (double& v : b) v /= p;
  const double r = std::clamp(determinant(b) / 2, -1.0, 1.0);
  const double phi = std::acos(r) / 3;
  return q + 2 * p * std::cos(phi + 2 * 3.14159265358979323846 / 3);
}

// Solves a x = b for symmetric positive definite a (Cramer's rule; a is well conditioned when called).
Vec3 solve(const Mat3& a, const Vec3& b) {
  const double det = determinant(a);
  Vec3 x{};
  for (int c = 0; c < 3; ++c) {
    Mat3 m = a;
    for (int r = 0; r < 3; ++r) m[r * 3 + c] = b[r];
    x[c] = determinant(m) / det;
  }
  return x;
}

nlohmann::json floats(const float* values, int count) {
  nlohmann::json out = nlohmann::json::array();
  for (int i = 0; i < count; ++i) out.push_back(values[i]);
  return out;
}

template <std::size_t N>
std::array<float, N> read_floats(const nlohmann::json& json, const std::string& what) {
  require(json.is_array() && json.size() == N, what + " must be an array of " + std::to_string(N) + " numbers");
  std::array<float, N> out{};
  for (std::size_t i = 0; i < N; ++i) {
    require(json[i].is_number(), what + " must hold numbers only");
    out[i] = json[i].get<float>();
    require(std::isfinite(out[i]), what + " holds a non-finite number");
  }
  return out;
}
}  // namespace

OrbitFrame orbit_frame(const std::vector<std::array<float, 16>>& poses, float near_plane, float far_plane) {
  require(!poses.empty(), "orbit_frame: no camera poses");
  Vec3 up{}, mean_origin{}, mean_forward{}, rhs{};
  Mat3 normal{};
  for (const auto& pose : poses) {
    const Vec3 y = column(pose, 1), origin = column(pose, 3), forward = normalized(column(pose, 2));
    for (int i = 0; i < 3; ++i) {
      up[i] += y[i];
      mean_origin[i] += origin[i] / double(poses.size());
      mean_forward[i] -= forward[i] / double(poses.size());  // the camera looks down -z
    }
    // Projector onto the plane normal to the axis, I - f f^T (the sign of f does not matter).
    Mat3 projector{};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) projector[r * 3 + c] = (r == c ? 1.0 : 0.0) - forward[r] * forward[c];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        normal[r * 3 + c] += projector[r * 3 + c];
        rhs[r] += projector[r * 3 + c] * origin[c];
      }
  }
  OrbitFrame frame;
  Vec3 unit_up = normalized(up);
  // Captures are nearly always axis-aligned after loading (Blender: z up; LLFF: y up); a mean within
  // 10 degrees of a world axis is taken as that axis, so the orbit does not wobble by the cameras' spread.
  for (int axis = 0; axis < 3; ++axis)
    if (std::fabs(unit_up[axis]) > std::cos(10.0 * 3.14159265358979323846 / 180)) {
      const double sign = unit_up[axis] > 0 ? 1.0 : -1.0;
      unit_up = {0, 0, 0};
      unit_up[axis] = sign;
    }
  Vec3 target{};
  if (smallest_eigenvalue(normal) > 0.05 * double(poses.size())) {
    target = solve(normal, rhs);
  } else {
    const Vec3 forward = normalized(mean_forward);
    const double depth = 0.5 * (double(near_plane) + double(far_plane));
    for (int i = 0; i < 3; ++i) target[i] = mean_origin[i] + forward[i] * depth;
  }
  double radius = 0;
  for (const auto& pose : poses) {
    const Vec3 origin = column(pose, 3);
    const Vec3 d{origin[0] - target[0], origin[1] - target[1], origin[2] - target[2]};
    radius += std::sqrt(dot(d, d)) / double(poses.size());
  }
  for (int i = 0; i < 3; ++i) {
    frame.target[i] = static_cast<float>(target[i]);
    frame.up[i] = static_cast<float>(unit_up[i]);
  }
  frame.radius = static_cast<float>(radius > 0 ? radius : 1.0);
  return frame;
}

ModelCameras model_cameras_from_scene(const Scene& scene, float near_plane, float far_plane) {
  ModelCameras cameras;
  cameras.background = scene.background;
  cameras.near_plane = near_plane;
  cameras.far_plane = far_plane;
  std::vector<std::array<float, 16>> poses;
  for (const auto* split : {&scene.train, &scene.test})
    for (const View& view : *split) {
      cameras.views.push_back({view.name, view.camera_to_world, view.intrinsics});
      poses.push_back(view.camera_to_world);
    }
  cameras.orbit = orbit_frame(poses, near_plane, far_plane);
  return cameras;
}

nlohmann::json model_cameras_json(const ModelCameras& cameras) {
  nlohmann::json json;
  json["background"] = floats(cameras.background.data(), 3);
  json["near"] = cameras.near_plane;
  json["far"] = cameras.far_plane;
  json["orbit"] = {{"target", floats(cameras.orbit.target.data(), 3)},
                   {"up", floats(cameras.orbit.up.data(), 3)},
                   {"radius", cameras.orbit.radius}};
  json["views"] = nlohmann::json::array();
  for (const ModelCamera& view : cameras.views) {
    const Intrinsics& k = view.intrinsics;
    json["views"].push_back({{"name", view.name},
                             {"camera_to_world", floats(view.camera_to_world.data(), 16)},
                             {"width", k.width},
                             {"height", k.height},
                             {"fx", k.fx},
                             {"fy", k.fy},
                             {"cx", k.cx},
                             {"cy", k.cy},
                             {"k1", k.k1},
                             {"k2", k.k2},
                             {"p1", k.p1},
                             {"p2", k.p2}});
  }
  return json;
}

void write_model_cameras(const std::string& model_dir, const ModelCameras& cameras) {
  write_file_atomic((std::filesystem::path(model_dir) / kCamerasFile).string(),
                    model_cameras_json(cameras).dump(1) + "\n");
}

std::optional<ModelCameras> read_model_cameras(const std::string& model_dir) {
  const std::string path = (std::filesystem::path(model_dir) / kCamerasFile).string();
  std::ifstream in(path);
  if (!in) {
    require(!std::filesystem::exists(path), "cannot read " + path);
    return std::nullopt;
  }
  try {
    const nlohmann::json json = nlohmann::json::parse(in);
    ModelCameras cameras;
    cameras.background = read_floats<3>(json.at("background"), path + ": background");
    cameras.near_plane = json.at("near").get<float>();
    cameras.far_plane = json.at("far").get<float>();
    const nlohmann::json& orbit = json.at("orbit");
    cameras.orbit.target = read_floats<3>(orbit.at("target"), path + ": orbit.target");
    cameras.orbit.up = read_floats<3>(orbit.at("up"), path + ": orbit.up");
    cameras.orbit.radius = orbit.at("radius").get<float>();
    require(std::isfinite(cameras.orbit.radius) && cameras.orbit.radius > 0, path + ": orbit.radius must be positive");
    for (const nlohmann::json& item : json.at("views")) {
      ModelCamera view;
      view.name = item.at("name").get<std::string>();
      const std::string what = path + ": view '" + view.name + "'";
      view.camera_to_world = read_floats<16>(item.at("camera_to_world"), what + " camera_to_world");
      view.intrinsics.width = item.at("width").get<int>();
      view.intrinsics.height = item.at("height").get<int>();
      view.intrinsics.fx = item.at("fx").get<float>();
      view.intrinsics.fy = item.at("fy").get<float>();
      view.intrinsics.cx = item.at("cx").get<float>();
      view.intrinsics.cy = item.at("cy").get<float>();
      // The OpenCV lens (absent in files from before lenses: a pinhole).
      view.intrinsics.k1 = item.value("k1", 0.0f);
      view.intrinsics.k2 = item.value("k2", 0.0f);
      view.intrinsics.p1 = item.value("p1", 0.0f);
      view.intrinsics.p2 = item.value("p2", 0.0f);
      const Intrinsics& k = view.intrinsics;
      require(k.width > 0 && k.height > 0 && std::isfinite(k.fx) && k.fx > 0 && std::isfinite(k.fy) && k.fy > 0 &&
                  std::isfinite(k.cx) && std::isfinite(k.cy) && std::isfinite(k.k1) && std::isfinite(k.k2) &&
                  std::isfinite(k.p1) && std::isfinite(k.p2),
              what + " has invalid intrinsics");
      validate_camera_to_world(view.camera_to_world, what);
      cameras.views.push_back(std::move(view));
    }
    return cameras;
  } catch (const nlohmann::json::exception& error) {
    throw Error(path + " is malformed: " + error.what());
  }
}

}  // namespace nerfcl

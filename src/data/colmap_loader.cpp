// COLMAP scene loader: model -> OpenGL poses -> colmap2nerf normalisation -> near/far and box from the
// sparse points -> split -> indexed images.
#include "nerfcl/data/colmap_loader.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>

#include "loader_common.h"
#include "nerfcl/data/conventions.h"
#include "nerfcl/data/llff_loader.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

namespace fs = std::filesystem;
using Vec3 = std::array<double, 3>;

Vec3 sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 add_scaled(const Vec3& a, const Vec3& b, double s) { return {a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]}; }
double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double norm(const Vec3& a) { return std::sqrt(dot(a, a)); }
Vec3 column(const std::array<float, 16>& m, int c) { return {m[c], m[4 + c], m[8 + c]}; }
Vec3 centre_of(const std::array<float, 16>& m) { return column(m, 3); }

// Rotation taking unit vector a onto unit vector b (Rodrigues): R = I + [v]x + [v]x^2 (1 - c) / |v|^2 with
// v = a x b, c = a . b; a half turn about an axis perpendicular to a when b = -a.
std::array<double, 9> rotation_between(const Vec3& a, const Vec3& b) {
  const Vec3 v = cross(a, b);
  const double c = dot(a, b), s2 = dot(v, v);
  if (s2 < 1e-20) {
    if (c > 0) return {1, 0, 0, 0, 1, 0, 0, 0, 1};
    const Vec3 axis = std::fabs(a[0]) < 0.9 ? cross(a, {1, 0, 0}) : cross(a, {0, 1, 0});
    const double n = norm(axis);
    const Vec3 u{axis[0] / n, axis[1] / n, axis[2] / n};  // R = 2 u u^T - I
    std::array<double, 9> r{};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) r[i * 3 + j] = 2 * u[i] * u[j] - (i == j ? 1 : 0);
    return r;
  }
  const std::array<double, 9> k{0, -v[2], v[1], v[2], 0, -v[0], -v[1], v[0], 0};
  std::array<double, 9> r{1, 0, 0, 0, 1, 0, 0, 0, 1};
  const double f = (1 - c) / s2;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double kk = 0;
      for (int m = 0; m < 3; ++m) kk += k[i * 3 + m] * k[m * 3 + j];
      r[i * 3 + j] += k[i * 3 + j] + f * kk;
    }
  return r;
}

Vec3 rotate(const std::array<double, 9>& r, const Vec3& p) {
  return {r[0] * p[0] + r[1] * p[1] + r[2] * p[2], r[3] * p[0] + r[4] * p[1] + r[5] * p[2],
          r[6] * p[0] + r[7] * p[1] + r[8] * p[2]};
}

// numpy's default percentile: linear interpolation between the order statistics around q/100 (n - 1).
double percentile(std::vector<double> values, double q) {
  std::sort(values.begin(), values.end());
  const double position = q / 100.0 * static_cast<double>(values.size() - 1);
  const std::size_t below = static_cast<std::size_t>(std::floor(position));
  const std::size_t above = std::min(below + 1, values.size() - 1);
  return values[below] + (position - static_cast<double>(below)) * (values[above] - values[below]);
}

// The first folder component of an image name when it is a split name ("train/r_0.png" -> "train").
std::string split_folder(const std::string& name) {
  const std::size_t slash = name.find('/');
  const std::string head = slash == std::string::npos ? "" : name.substr(0, slash);
  return head == "train" || head == "val" || head == "test" ? head : "";
}

std::string view_name_of(const std::string& image_name) {
  const fs::path path(image_name);
  return (path.parent_path() / path.stem()).generic_string();
}

detail::SceneIndex index_colmap(const std::string& folder) {
  const std::string model_folder = find_colmap_model_folder(folder);
  if (model_folder.empty()) throw Error("'" + folder + "' holds no COLMAP model (sparse/0/cameras.bin or .txt)");
  const ColmapModel model = read_colmap_model(model_folder);
  const std::string images_folder = (fs::path(folder) / "images").string();
  std::error_code ec;
  if (!fs::is_directory(images_folder, ec))
    throw Error("COLMAP scene '" + folder + "' has no images/ folder beside its model");

  std::map<std::int64_t, const ColmapCamera*> cameras;
  for (const ColmapCamera& camera : model.cameras) cameras[camera.id] = &camera;
  const ColmapPosesByName by_name = colmap_poses_by_name(model);
  const std::vector<const ColmapImage*>& images = by_name.images;
  const std::vector<std::array<float, 16>>& poses = by_name.poses;
  const PoseNormalization& normalization = by_name.normalization;

  detail::SceneIndex index;
  index.format = SceneFormat::Colmap;
  const bool named_splits = std::all_of(images.begin(), images.end(),
                                        [](const ColmapImage* image) { return !split_folder(image->name).empty(); });
  std::map<std::int64_t, std::size_t> slot;  // image id -> index.views position
  for (std::size_t i = 0; i < images.size(); ++i) {
    const ColmapImage& image = *images[i];
    detail::IndexedView view;
    view.name = view_name_of(image.name);
    view.image_path = (fs::path(images_folder) / image.name).string();
    view.camera_to_world = normalization.apply_pose(poses[i]);
    validate_camera_to_world(view.camera_to_world, view.name);
    view.full = colmap_intrinsics(*cameras.at(image.camera_id), model.folder);
    validate_distortion(view.full, view.name);
    view.split = named_splits ? split_folder(image.name) : i % kColmapTestEvery == 0 ? "test" : "train";
    slot[image.id] = index.views.size();
    index.views.push_back(std::move(view));
  }
  index.notes.push_back(
      "poses: colmap2nerf's rule (up axis to +z, centre where the optical axes meet, mean camera "
      "distance " +
      std::to_string(kColmapMeanCameraDistance) + "), scale " + std::to_string(normalization.scale));
  index.notes.push_back(named_splits ? "split: the images' train/ val/ test/ folders"
                                     : "split: nerfstudio's COLMAP rule, every " + std::to_string(kColmapTestEvery) +
                                           "th image by name (0, 8, ...) test");

  // Depth of each observed point along its image's viewing axis (-z of the OpenGL camera).
  std::vector<std::vector<double>> depths(index.views.size());
  std::vector<double> axis_values[3];
  for (const ColmapPoint& point : model.points) {
    const Vec3 p = normalization.apply_point(point.position);
    for (int a = 0; a < 3; ++a) axis_values[a].push_back(p[a]);
    for (const std::int64_t id : point.image_ids) {
      const auto it = slot.find(id);
      if (it == slot.end()) continue;
      const std::array<float, 16>& c2w = index.views[it->second].camera_to_world;
      const double depth = -dot(column(c2w, 2), sub(p, centre_of(c2w)));
      if (depth > 0) depths[it->second].push_back(depth);
    }
  }
  double near = std::numeric_limits<double>::infinity(), far = 0;
  for (const std::vector<double>& d : depths) {
    if (d.empty()) continue;
    near = std::min(near, percentile(d, kColmapNearPercentile));
    far = std::max(far, percentile(d, kColmapFarPercentile));
  }
  if (far > near && near > 0) {
    index.near_plane = static_cast<float>(kLlffNearScale * near);
    index.far_plane = static_cast<float>(far);
    Aabb box;
    for (int a = 0; a < 3; ++a) {
      const double lo = percentile(axis_values[a], kColmapBoxPercentile);
      const double hi = percentile(axis_values[a], 100.0 - kColmapBoxPercentile);
      const double pad = kColmapBoxPadding * std::max(hi - lo, 1e-6);
      box.lo[a] = static_cast<float>(lo - pad);
      box.hi[a] = static_cast<float>(hi + pad);
    }
    index.bounds = box;
    index.notes.push_back("near/far: " + std::to_string(kLlffNearScale) + " x the smallest 0.1th and the largest " +
                          "99.9th percentile of the images' point depths; box: the points' 1st-99th percentiles " +
                          "per axis, 10% wider each side (" + std::to_string(model.points.size()) + " points)");
  } else {
    // No sparse points to measure the scene: the object a capture is centred on must lie in every view,
    // so the box is the cube around the ball every camera sees whole about the centre (radius r = min over
    // cameras of |c| sin(half the narrower field of view)); near/far reach the cube's corners (sqrt(3) r).
    double radius = std::numeric_limits<double>::infinity(), nearest = radius, farthest = 0;
    for (const detail::IndexedView& view : index.views) {
      const double distance = norm(centre_of(view.camera_to_world));
      const double half_fov =
          std::min(std::atan(0.5 * view.full.width / view.full.fx), std::atan(0.5 * view.full.height / view.full.fy));
      radius = std::min(radius, distance * std::sin(half_fov));
      nearest = std::min(nearest, distance);
      farthest = std::max(farthest, distance);
    }
    const float half = static_cast<float>(radius);
    index.bounds = Aabb{{-half, -half, -half}, {half, half, half}};
    index.near_plane = static_cast<float>(std::max(0.05 * nearest, nearest - std::sqrt(3.0) * radius));
    index.far_plane = static_cast<float>(farthest + std::sqrt(3.0) * radius);
    index.notes.push_back(
        std::string(model.has_points ? "the points3D file has no usable points" : "no points3D file") +
        ": box around the ball every camera sees whole (radius " + std::to_string(radius) +
        "), near/far to its corners");
  }
  return index;
}

}  // namespace

std::array<double, 3> PoseNormalization::apply_point(const std::array<double, 3>& p) const {
  const Vec3 r = rotate(rotation, sub(p, centre));
  return {scale * r[0], scale * r[1], scale * r[2]};
}

std::array<float, 16> PoseNormalization::apply_pose(const std::array<float, 16>& m) const {
  std::array<float, 16> out = m;
  for (int c = 0; c < 3; ++c) {
    const Vec3 axis = rotate(rotation, column(m, c));
    for (int r = 0; r < 3; ++r) out[static_cast<std::size_t>(r * 4 + c)] = static_cast<float>(axis[r]);
  }
  const Vec3 t = apply_point(centre_of(m));
  for (int r = 0; r < 3; ++r) out[static_cast<std::size_t>(r * 4 + 3)] = static_cast<float>(t[r]);
  return out;
}

std::array<float, 16> colmap_camera_to_world(const ColmapImage& image) {
  const double w = image.rotation[0], x = image.rotation[1], y = image.rotation[2], z = image.rotation[3];
  const double n = std::sqrt(w * w + x * x + y * y + z * z);
  const double qw = w / n, qx = x / n, qy = y / n, qz = z / n;
  // World-to-camera rotation of a unit quaternion (w, x, y, z).
  const std::array<double, 9> r{1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz),     2 * (qx * qz + qw * qy),
                                2 * (qx * qy + qw * qz),     1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx),
                                2 * (qx * qz - qw * qy),     2 * (qy * qz + qw * qx),     1 - 2 * (qx * qx + qy * qy)};
  const Vec3& t = image.translation;
  std::array<float, 16> c2w{};
  for (int row = 0; row < 3; ++row) {
    // R^T's row `row` is R's column; OpenCV -> OpenGL negates the camera's y and z columns.
    c2w[static_cast<std::size_t>(row * 4 + 0)] = static_cast<float>(r[0 * 3 + row]);
    c2w[static_cast<std::size_t>(row * 4 + 1)] = static_cast<float>(-r[1 * 3 + row]);
    c2w[static_cast<std::size_t>(row * 4 + 2)] = static_cast<float>(-r[2 * 3 + row]);
    c2w[static_cast<std::size_t>(row * 4 + 3)] =
        static_cast<float>(-(r[0 * 3 + row] * t[0] + r[1 * 3 + row] * t[1] + r[2 * 3 + row] * t[2]));
  }
  c2w[15] = 1;
  return c2w;
}

ColmapPosesByName colmap_poses_by_name(const ColmapModel& model) {
  ColmapPosesByName out;
  for (const ColmapImage& image : model.images) out.images.push_back(&image);
  std::sort(out.images.begin(), out.images.end(),
            [](const ColmapImage* a, const ColmapImage* b) { return a->name < b->name; });
  for (const ColmapImage* image : out.images) out.poses.push_back(colmap_camera_to_world(*image));
  out.normalization = colmap2nerf_normalization(out.poses);
  return out;
}

PoseNormalization colmap2nerf_normalization(const std::vector<std::array<float, 16>>& poses) {
  require(!poses.empty(), "pose normalisation of no cameras");
  PoseNormalization out;
  Vec3 up{0, 0, 0};
  for (const auto& pose : poses) up = add_scaled(up, column(pose, 1), 1.0);
  const double up_norm = norm(up);
  if (up_norm > 1e-12) out.rotation = rotation_between({up[0] / up_norm, up[1] / up_norm, up[2] / up_norm}, {0, 0, 1});

  // Optical axis of a camera: o + t f with f = -z (it looks down -z); points in front have t >= 0.
  Vec3 weighted{0, 0, 0}, mean{0, 0, 0};
  double total = 0;
  for (const auto& pose : poses) mean = add_scaled(mean, centre_of(pose), 1.0 / static_cast<double>(poses.size()));
  for (std::size_t a = 0; a < poses.size(); ++a)
    for (std::size_t b = a + 1; b < poses.size(); ++b) {
      const Vec3 oa = centre_of(poses[a]), ob = centre_of(poses[b]);
      Vec3 fa = column(poses[a], 2), fb = column(poses[b], 2);
      const double na = norm(fa), nb = norm(fb);
      for (int k = 0; k < 3; ++k) {
        fa[k] /= -na;
        fb[k] /= -nb;
      }
      const Vec3 n = cross(fa, fb);
      const double weight = dot(n, n);
      if (!(weight > 1e-5)) continue;
      // Closest points oa + s fa and ob + u fb: s = ((ob - oa) x fb) . n / |n|^2, u = ((ob - oa) x fa) . n / |n|^2.
      const Vec3 d = sub(ob, oa);
      const double s = std::max(0.0, dot(cross(d, fb), n) / weight);
      const double u = std::max(0.0, dot(cross(d, fa), n) / weight);
      const Vec3 pa = add_scaled(oa, fa, s), pb = add_scaled(ob, fb, u);
      for (int k = 0; k < 3; ++k) weighted[k] += weight * 0.5 * (pa[k] + pb[k]);
      total += weight;
    }
  out.centre = total > 0 ? Vec3{weighted[0] / total, weighted[1] / total, weighted[2] / total} : mean;
  double distance = 0;
  for (const auto& pose : poses) distance += norm(sub(centre_of(pose), out.centre)) / static_cast<double>(poses.size());
  out.scale = distance > 1e-12 ? kColmapMeanCameraDistance / distance : 1.0;
  return out;
}

bool is_colmap_scene(const std::string& folder) { return !find_colmap_model_folder(folder).empty(); }

Scene load_colmap_scene(const std::string& folder, const LoadOptions& options) {
  return detail::load_indexed_scene(folder, index_colmap(folder), options);
}

SceneSummary inspect_colmap_scene(const std::string& folder, const LoadOptions& options) {
  return detail::summarize_indexed_scene(folder, index_colmap(folder), options);
}

}  // namespace nerfcl

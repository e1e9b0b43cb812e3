// Scene model helpers, validation shared by every loader, and load_scene()/inspect_scene(), which pick
// the loader from what the path holds.
#include "nerfcl/data/scene.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "loader_common.h"
#include "nerfcl/data/blender_loader.h"
#include "nerfcl/data/colmap_loader.h"
#include "nerfcl/data/conventions.h"
#include "nerfcl/data/llff_loader.h"
#include "nerfcl/data/tiny_npz_loader.h"
#include "nerfcl/data/transforms_loader.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

namespace fs = std::filesystem;

enum class PathKind { TinyNpz, Blender, Transforms, Colmap, Llff };

PathKind classify(const std::string& path) {
  std::error_code ec;
  if (path.empty()) throw Error("no scene path given");
  if (!fs::exists(path, ec)) throw Error("scene path '" + path + "' does not exist");
  if (fs::is_directory(path, ec)) {
    // A folder may hold several descriptions of one capture (COLMAP's model and LLFF's poses_bounds.npy
    // made from it): the most complete one wins, in this order.
    if (is_blender_scene(path)) return PathKind::Blender;
    if (is_transforms_scene(path)) return PathKind::Transforms;
    if (is_colmap_scene(path)) return PathKind::Colmap;
    if (is_llff_scene(path)) return PathKind::Llff;
    throw Error("'" + path +
                "' is not a scene folder: expected transforms_train.json (Blender synthetic), transforms.json "
                "(instant-ngp / nerfstudio), a COLMAP model (sparse/0/cameras.bin or .txt, or cameras.* in the "
                "folder) or poses_bounds.npy (LLFF)");
  }
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".npz") return PathKind::TinyNpz;
  throw Error("'" + path +
              "' is not a scene: expected an .npz file or a scene folder (Blender, transforms.json, COLMAP, LLFF)");
}

}  // namespace

const char* scene_format_name(SceneFormat format) {
  switch (format) {
    case SceneFormat::TinyNpz:
      return "tiny-npz";
    case SceneFormat::Blender:
      return "blender";
    case SceneFormat::Llff:
      return "llff";
    case SceneFormat::Transforms:
      return "transforms-json";
    case SceneFormat::Colmap:
      return "colmap";
  }
  return "unknown";
}

const std::vector<View>& Scene::split(const std::string& name) const {
  if (name == "train") return train;
  if (name == "val") return val;
  if (name == "test") return test;
  throw Error("unknown split '" + name + "' (train, val or test)");
}

std::vector<View>& Scene::split(const std::string& name) {
  return const_cast<std::vector<View>&>(static_cast<const Scene&>(*this).split(name));
}

std::array<float, 3> default_background(SceneFormat format) {
  // NeRF trains the Blender scenes on white (a transforms.json with RGBA frames is one of them, converted);
  // the tiny npz has a black background baked in; real captures are RGB and never composite.
  return format == SceneFormat::Blender || format == SceneFormat::Transforms ? std::array<float, 3>{1, 1, 1}
                                                                             : std::array<float, 3>{0, 0, 0};
}

std::array<float, 3> parse_background(const std::string& text) {
  if (text == "white") return {1, 1, 1};
  if (text == "black") return {0, 0, 0};
  std::vector<float> values;
  std::size_t begin = 0;
  while (begin <= text.size()) {
    const std::size_t end = std::min(text.find(',', begin), text.size());
    const std::string item = text.substr(begin, end - begin);
    char* stop = nullptr;
    const float v = std::strtof(item.c_str(), &stop);
    if (item.empty() || stop != item.c_str() + item.size() || !(v >= 0.0f && v <= 1.0f))
      throw Error("background '" + text + "': expected white, black, a gray level or r,g,b with values in [0, 1]");
    values.push_back(v);
    begin = end + 1;
  }
  if (values.size() == 1) return {values[0], values[0], values[0]};
  if (values.size() == 3) return {values[0], values[1], values[2]};
  throw Error("background '" + text + "': expected white, black, a gray level or r,g,b with values in [0, 1]");
}

void validate_load_options(const LoadOptions& options) {
  if (options.downscale < 1 || options.downscale > kMaxDownscale)
    throw Error("downscale must be in [1, " + std::to_string(kMaxDownscale) + "], got " +
                std::to_string(options.downscale));
  if (options.splits.empty()) throw Error("no splits requested (train, val, test)");
  for (const std::string& split : options.splits)
    if (split != "train" && split != "val" && split != "test")
      throw Error("unknown split '" + split + "' (train, val or test)");
  if (options.max_views_per_split < 0)
    throw Error("max_views_per_split must be >= 0, got " + std::to_string(options.max_views_per_split));
  if (options.view_every < 1) throw Error("view_every must be >= 1, got " + std::to_string(options.view_every));
  if (options.llff_factor < 1 || options.llff_factor > 64)
    throw Error("llff_factor must be in [1, 64], got " + std::to_string(options.llff_factor));
  if (options.threads < 0) throw Error("threads must be >= 0, got " + std::to_string(options.threads));
  if (options.background)
    for (float v : *options.background)
      if (!(v >= 0.0f && v <= 1.0f)) throw Error("background components must lie in [0, 1]");
}

void validate_camera_to_world(const std::array<float, 16>& m, const std::string& view_name) {
  for (float v : m)
    if (!std::isfinite(v)) throw Error("view '" + view_name + "': camera_to_world has a non-finite entry");
  const float kTolerance = 1e-5f;
  if (std::fabs(m[12]) > kTolerance || std::fabs(m[13]) > kTolerance || std::fabs(m[14]) > kTolerance ||
      std::fabs(m[15] - 1.0f) > kTolerance)
    throw Error("view '" + view_name + "': camera_to_world's last row is [" + std::to_string(m[12]) + ", " +
                std::to_string(m[13]) + ", " + std::to_string(m[14]) + ", " + std::to_string(m[15]) +
                "], expected [0, 0, 0, 1]");
  const double det =
      static_cast<double>(m[0]) * (static_cast<double>(m[5]) * m[10] - static_cast<double>(m[6]) * m[9]) -
      static_cast<double>(m[1]) * (static_cast<double>(m[4]) * m[10] - static_cast<double>(m[6]) * m[8]) +
      static_cast<double>(m[2]) * (static_cast<double>(m[4]) * m[9] - static_cast<double>(m[5]) * m[8]);
  if (!(std::fabs(det) > 1e-6))
    throw Error("view '" + view_name + "': camera_to_world is singular (rotation determinant " + std::to_string(det) +
                ")");
}

void validate_view(const View& view) {
  if (view.name.empty()) throw Error("a view has no name");
  const Intrinsics& k = view.intrinsics;
  if (k.width < 1 || k.height < 1)
    throw Error("view '" + view.name + "': invalid image size " + std::to_string(k.width) + "x" +
                std::to_string(k.height));
  if (!(std::isfinite(k.fx) && k.fx > 0.0f && std::isfinite(k.fy) && k.fy > 0.0f))
    throw Error("view '" + view.name + "': focal length must be positive and finite (fx " + std::to_string(k.fx) +
                ", fy " + std::to_string(k.fy) + ")");
  if (!std::isfinite(k.cx) || !std::isfinite(k.cy))
    throw Error("view '" + view.name + "': principal point is not finite");
  const std::size_t expected = static_cast<std::size_t>(k.width) * k.height * 3;
  if (view.rgb.size() != expected)
    throw Error("view '" + view.name + "': rgb holds " + std::to_string(view.rgb.size()) + " values, " +
                std::to_string(expected) + " expected");
  for (std::size_t i = 0; i < view.rgb.size(); ++i)
    if (!(view.rgb[i] >= 0.0f && view.rgb[i] <= 1.0f))
      throw Error("view '" + view.name + "': pixel value " + std::to_string(view.rgb[i]) + " at index " +
                  std::to_string(i) + " is not a finite value in [0, 1]");
  if (!view.alpha.empty() && view.alpha.size() != expected / 3)
    throw Error("view '" + view.name + "': alpha holds " + std::to_string(view.alpha.size()) + " values, " +
                std::to_string(expected / 3) + " expected");
  for (std::size_t i = 0; i < view.alpha.size(); ++i)
    if (!(view.alpha[i] >= 0.0f && view.alpha[i] <= 1.0f))
      throw Error("view '" + view.name + "': alpha " + std::to_string(view.alpha[i]) + " at pixel " +
                  std::to_string(i) + " is not a finite value in [0, 1]");
  validate_camera_to_world(view.camera_to_world, view.name);
  validate_distortion(k, view.name);
}

void validate_distortion(const Intrinsics& k, const std::string& view_name) {
  const Distortion lens{k.k1, k.k2, k.p1, k.p2};
  if (lens.none()) return;
  for (const double c : {lens.k1, lens.k2, lens.p1, lens.p2})
    if (!(std::isfinite(c) && std::fabs(c) <= kMaxDistortionCoefficient))
      throw Error("view '" + view_name + "': distortion coefficient " + std::to_string(c) + " is not finite or above " +
                  std::to_string(kMaxDistortionCoefficient) + " in magnitude");
  // The ray kernel inverts the lens by a fixed 10 Newton steps; every pixel must have one ray, reached within
  // that budget. Checked on a 65 x 65 lattice over the image including its border with the kernel's step
  // count: converged to 1e-9 (double) after at most 10 steps, with a positive Jacobian all the way (the fold
  // of a lens, where the map stops being invertible and Newton slows, lies outward of where it starts, so a
  // lattice reaching the corners catches it).
  constexpr int kLattice = 64;
  for (int a = 0; a <= kLattice; ++a)
    for (int b = 0; b <= kLattice; ++b) {
      const double u = static_cast<double>(k.width) * a / kLattice, v = static_cast<double>(k.height) * b / kLattice;
      double x = 0, y = 0;
      if (!undistort_normalized((u - k.cx) / k.fx, (v - k.cy) / k.fy, lens, &x, &y, kLensNewtonSteps, 1e-9))
        throw Error("view '" + view_name + "': the lens distortion (k1 " + std::to_string(lens.k1) + ", k2 " +
                    std::to_string(lens.k2) + ", p1 " + std::to_string(lens.p1) + ", p2 " + std::to_string(lens.p2) +
                    ") cannot be inverted at pixel (" + std::to_string(u) + ", " + std::to_string(v) +
                    "): no unique ray there");
    }
}

Aabb camera_bounds(const Scene& scene) {
  std::vector<std::array<float, 16>> poses;
  for (const auto* split : {&scene.train, &scene.val, &scene.test})
    for (const View& view : *split) poses.push_back(view.camera_to_world);
  if (poses.empty()) throw Error("camera bounds of scene '" + scene.path + "': it has no views");
  return detail::bounds_of_centers(poses);
}

Scene load_scene(const std::string& path, const LoadOptions& options) {
  validate_load_options(options);
  Scene scene;
  switch (classify(path)) {
    case PathKind::TinyNpz:
      scene = load_tiny_npz_scene(path, options);
      break;
    case PathKind::Blender:
      scene = load_blender_scene(path, options);
      break;
    case PathKind::Llff:
      scene = load_llff_scene(path, options);
      break;
    case PathKind::Transforms:
      scene = load_transforms_scene(path, options);
      break;
    case PathKind::Colmap:
      scene = load_colmap_scene(path, options);
      break;
  }
  if (detail::split_requested(options, "train") && scene.train.empty())
    throw Error("scene '" + path + "': the train split is empty");
  return scene;
}

SceneSummary inspect_scene(const std::string& path, const LoadOptions& options) {
  validate_load_options(options);
  switch (classify(path)) {
    case PathKind::TinyNpz:
      return inspect_tiny_npz_scene(path, options);
    case PathKind::Blender:
      return inspect_blender_scene(path, options);
    case PathKind::Llff:
      return inspect_llff_scene(path, options);
    case PathKind::Transforms:
      return inspect_transforms_scene(path, options);
    case PathKind::Colmap:
      return inspect_colmap_scene(path, options);
  }
  throw Error("unreachable");
}

}  // namespace nerfcl

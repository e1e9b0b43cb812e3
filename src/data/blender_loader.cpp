// Blender synthetic loader: parses transforms_<split>.json (camera_angle_x + frames), decodes the
// frames' PNGs in parallel and composites their straight alpha over the background.
#include "nerfcl/data/blender_loader.h"

#include <cctype>
#include <cfloat>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "loader_common.h"
#include "nerfcl/data/conventions.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const char* const kSplits[] = {"train", "val", "test"};

bool has_image_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".exr" || ext == ".tif" || ext == ".tiff";
}

std::string transforms_path(const std::string& folder, const std::string& split) {
  return (fs::path(folder) / ("transforms_" + split + ".json")).string();
}

BlenderTransforms read_transforms(const std::string& path) {
  return parse_blender_transforms(detail::read_file_text(path, "transforms file"), path);
}

// Full-resolution intrinsics of a split from the reference image width and its camera_angle_x.
Intrinsics split_intrinsics(const BlenderTransforms& transforms, int width, int height) {
  return detail::centered_intrinsics(width, height, focal_from_camera_angle_x(width, transforms.camera_angle_x));
}

}  // namespace

BlenderTransforms parse_blender_transforms(const std::string& text, const std::string& source) {
  const json root = detail::parse_json_object(text, source);
  BlenderTransforms transforms;
  const auto angle = root.find("camera_angle_x");
  if (angle == root.end()) throw Error(source + ": missing \"camera_angle_x\"");
  if (!angle->is_number()) throw Error(source + ": \"camera_angle_x\" is not a number");
  transforms.camera_angle_x = angle->get<double>();
  if (!(transforms.camera_angle_x > 0.0 && transforms.camera_angle_x < M_PI))
    throw Error(source + ": \"camera_angle_x\" must be in (0, pi) radians, got " +
                std::to_string(transforms.camera_angle_x));
  const json& frames = detail::json_frames(root, source, " (an empty split)");
  for (std::size_t i = 0; i < frames.size(); ++i) {
    BlenderFrame out;
    detail::read_frame_pose(frames[i], source + ": frame " + std::to_string(i), &out.file_path, &out.transform_matrix);
    validate_camera_to_world(out.transform_matrix, blender_view_name(out.file_path) + "' of '" + source);
    transforms.frames.push_back(std::move(out));
  }
  return transforms;
}

std::string blender_view_name(const std::string& file_path) {
  std::string name = file_path;
  while (name.size() >= 2 && name.compare(0, 2, "./") == 0) name = name.substr(2);
  if (has_image_extension(name)) name = name.substr(0, name.size() - fs::path(name).extension().string().size());
  return name;
}

std::string blender_image_path(const std::string& folder, const std::string& file_path) {
  std::string path = (fs::path(folder) / file_path).lexically_normal().string();
  if (!has_image_extension(file_path)) path += ".png";  // nerf_synthetic writes "./train/r_0"
  return path;
}

bool is_blender_scene(const std::string& folder) {
  std::error_code ec;
  return fs::is_regular_file(transforms_path(folder, "train"), ec);
}

Scene load_blender_scene(const std::string& folder, const LoadOptions& options) {
  Scene scene;
  scene.path = folder;
  scene.format = SceneFormat::Blender;
  scene.near_plane = kBlenderNear;
  scene.far_plane = kBlenderFar;
  scene.background = detail::resolve_background(options, SceneFormat::Blender);
  scene.bounds = Aabb{{-kBlenderBoundsHalfExtent, -kBlenderBoundsHalfExtent, -kBlenderBoundsHalfExtent},
                      {kBlenderBoundsHalfExtent, kBlenderBoundsHalfExtent, kBlenderBoundsHalfExtent}};
  std::error_code ec;
  int reference_width = 0, reference_height = 0;
  std::string reference_name;
  for (const char* split : kSplits) {
    const std::string json_path = transforms_path(folder, split);
    if (!detail::split_requested(options, split) || !fs::exists(json_path, ec)) continue;
    const BlenderTransforms transforms = read_transforms(json_path);
    const std::vector<std::size_t> kept = detail::views_kept(options, transforms.frames.size());
    if (reference_name.empty()) {
      // The first image fixes the scene's size; every other frame must match it.
      const ImageHeader header = read_image_header(blender_image_path(folder, transforms.frames[0].file_path));
      reference_width = header.width;
      reference_height = header.height;
      reference_name = blender_view_name(transforms.frames[0].file_path);
    }
    const Intrinsics full = split_intrinsics(transforms, reference_width, reference_height);
    detail::downscaled_intrinsics(full, options.downscale, "scene '" + folder + "'");  // fail before decoding
    std::vector<View>& views = scene.split(split);
    views.resize(kept.size());
    detail::parallel_for(kept.size(), options.threads, [&](std::size_t i) {
      const BlenderFrame& frame = transforms.frames[kept[i]];
      const Image image = read_image(blender_image_path(folder, frame.file_path));
      views[i] = detail::make_view(blender_view_name(frame.file_path), frame.transform_matrix, full, image,
                                   scene.background, options.downscale, reference_name);
    });
  }
  return scene;
}

SceneSummary inspect_blender_scene(const std::string& folder, const LoadOptions& options) {
  SceneSummary summary;
  summary.path = folder;
  summary.format = SceneFormat::Blender;
  summary.downscale = options.downscale;
  summary.near_plane = kBlenderNear;
  summary.far_plane = kBlenderFar;
  summary.background = detail::resolve_background(options, SceneFormat::Blender);
  summary.bounds = Aabb{{-kBlenderBoundsHalfExtent, -kBlenderBoundsHalfExtent, -kBlenderBoundsHalfExtent},
                        {kBlenderBoundsHalfExtent, kBlenderBoundsHalfExtent, kBlenderBoundsHalfExtent}};
  std::vector<std::array<float, 16>> poses;
  std::error_code ec;
  std::string reference_name;
  int reference_width = 0, reference_height = 0;
  for (const char* split : kSplits) {
    SplitSummary out;
    out.name = split;
    const std::string json_path = transforms_path(folder, split);
    if (fs::exists(json_path, ec)) {
      const BlenderTransforms transforms = read_transforms(json_path);
      out.present = true;
      out.views = static_cast<int>(transforms.frames.size());
      for (const BlenderFrame& frame : transforms.frames) {
        const std::string name = blender_view_name(frame.file_path);
        const ImageHeader header = read_image_header(blender_image_path(folder, frame.file_path));
        if (reference_name.empty()) {
          reference_name = name;
          reference_width = header.width;
          reference_height = header.height;
          summary.image_channels = header.channels;
        }
        detail::require_same_size(name, header.width, header.height, reference_name, reference_width, reference_height);
        poses.push_back(frame.transform_matrix);
      }
      out.intrinsics = detail::downscaled_intrinsics(split_intrinsics(transforms, reference_width, reference_height),
                                                     options.downscale, "scene '" + folder + "'");
    }
    summary.splits.push_back(out);
  }
  summary.camera_bounds = detail::bounds_of_centers(poses);
  return summary;
}

}  // namespace nerfcl

// LLFF forward-facing loader: poses_bounds.npy rows (3x5 pose+hwf, near, far) matched in sorted
// filename order to the images of images_<K>/. Raw poses and bounds are used (no recentring, no NDC).
#include "nerfcl/data/llff_loader.h"

#include <algorithm>
#include <cctype>
#include <cfloat>
#include <cmath>
#include <filesystem>

#include "loader_common.h"
#include "nerfcl/data/conventions.h"
#include "nerfcl/data/image_io.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

namespace fs = std::filesystem;

constexpr int kRowLength = 17;
constexpr double kAspectTolerance = 0.02;  // images_K may round odd sizes; 2% still means "same camera"

std::string poses_path(const std::string& folder) { return (fs::path(folder) / "poses_bounds.npy").string(); }

// Everything both load and inspect need: cameras, image files, per-view full-resolution intrinsics.
struct LlffIndex {
  std::vector<LlffCamera> cameras;
  std::string image_folder_name;
  std::vector<std::string> files;
  std::vector<Intrinsics> full;  // per view, in pixels of the images_K files
  ImageHeader reference;
  float near_plane = 0, far_plane = 0;
};

LlffIndex index_llff(const std::string& folder, const LoadOptions& options) {
  LlffIndex index;
  index.cameras = parse_poses_bounds(read_npy_file(poses_path(folder)), poses_path(folder));
  index.image_folder_name = llff_image_folder_name(options.llff_factor);
  const fs::path images = fs::path(folder) / index.image_folder_name;
  std::error_code ec;
  if (!fs::is_directory(images, ec)) {
    std::string available;
    for (const auto& entry : fs::directory_iterator(folder, ec)) {
      const std::string name = entry.path().filename().string();
      if (entry.is_directory(ec) && name.compare(0, 6, "images") == 0)
        available += (available.empty() ? "" : ", ") + name;
    }
    throw Error("LLFF scene '" + folder + "' has no " + index.image_folder_name + "/ folder (factor " +
                std::to_string(options.llff_factor) + "); present: " + (available.empty() ? "none" : available));
  }
  index.files = llff_image_files(images.string());
  if (index.files.size() != index.cameras.size())
    throw Error("LLFF scene '" + folder + "': poses_bounds.npy has " + std::to_string(index.cameras.size()) +
                " rows but " + index.image_folder_name + "/ holds " + std::to_string(index.files.size()) + " images");
  index.reference = read_image_header(index.files[0]);
  double near_min = index.cameras[0].near_bound, far_max = index.cameras[0].far_bound;
  for (const LlffCamera& camera : index.cameras) {
    // H, W, focal in the file describe the full-resolution images; scale to the images we read.
    const double scale = index.reference.width / camera.width;
    const double scale_y = index.reference.height / camera.height;
    if (std::fabs(scale_y - scale) > kAspectTolerance * scale)
      throw Error("LLFF scene '" + folder + "': " + index.image_folder_name + " images are " +
                  std::to_string(index.reference.width) + "x" + std::to_string(index.reference.height) +
                  " but poses_bounds.npy states " + std::to_string(camera.width) + "x" + std::to_string(camera.height) +
                  " (different aspect ratio)");
    index.full.push_back(
        detail::centered_intrinsics(index.reference.width, index.reference.height, camera.focal * scale));
    near_min = std::min(near_min, camera.near_bound);
    far_max = std::max(far_max, camera.far_bound);
  }
  index.near_plane = static_cast<float>(kLlffNearScale * near_min);
  index.far_plane = static_cast<float>(far_max);
  return index;
}

std::string view_name(const LlffIndex& index, std::size_t i) {
  return index.image_folder_name + "/" + fs::path(index.files[i]).stem().string();
}

bool is_test_index(std::size_t i) { return i % kLlffTestEvery == 0; }

}  // namespace

std::vector<LlffCamera> parse_poses_bounds(const NpyArray& array, const std::string& source) {
  if (array.shape.size() != 2 || array.shape[1] != kRowLength || array.shape[0] < 1)
    throw Error(source + ": shape " + array.shape_string() + ", expected (N, 17) with N >= 1");
  const std::vector<double> values = npy_to_double(array, source);
  std::vector<LlffCamera> cameras;
  for (std::size_t n = 0; n < array.shape[0]; ++n) {
    const double* row = &values[n * kRowLength];
    const std::string where = source + ": row " + std::to_string(n);
    for (int k = 0; k < kRowLength; ++k)
      if (!std::isfinite(row[k]) || std::fabs(row[k]) > FLT_MAX) throw Error(where + " has a non-finite value");
    // Row-major 3x5: [R | t | hwf].
    std::array<double, 9> rotation{};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) rotation[r * 3 + c] = row[r * 5 + c];
    rotation = llff_to_opengl_rotation(rotation);
    LlffCamera camera;
    camera.camera_to_world.fill(0.0f);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) camera.camera_to_world[r * 4 + c] = static_cast<float>(rotation[r * 3 + c]);
      camera.camera_to_world[r * 4 + 3] = static_cast<float>(row[r * 5 + 3]);
    }
    camera.camera_to_world[15] = 1.0f;
    camera.height = row[4];
    camera.width = row[9];
    camera.focal = row[14];
    camera.near_bound = row[15];
    camera.far_bound = row[16];
    if (!(camera.height >= 1.0 && camera.width >= 1.0))
      throw Error(where + ": image size " + std::to_string(camera.width) + "x" + std::to_string(camera.height) +
                  " is not positive");
    if (!(camera.focal > 0.0)) throw Error(where + ": focal " + std::to_string(camera.focal) + " is not positive");
    if (!(camera.near_bound > 0.0 && camera.far_bound > camera.near_bound))
      throw Error(where + ": bounds near " + std::to_string(camera.near_bound) + ", far " +
                  std::to_string(camera.far_bound) + " (need 0 < near < far)");
    validate_camera_to_world(camera.camera_to_world, "row " + std::to_string(n) + "' of '" + source);
    cameras.push_back(camera);
  }
  return cameras;
}

std::string llff_image_folder_name(int factor) { return factor == 1 ? "images" : "images_" + std::to_string(factor); }

std::vector<std::string> llff_image_files(const std::string& folder) {
  std::vector<std::string> files;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(folder, ec)) {
    if (!entry.is_regular_file(ec)) continue;
    std::string ext = entry.path().extension().string();
    for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") files.push_back(entry.path().string());
  }
  if (ec) throw Error("cannot list image folder '" + folder + "': " + ec.message());
  std::sort(files.begin(), files.end());
  return files;
}

bool is_llff_scene(const std::string& folder) {
  std::error_code ec;
  return fs::is_regular_file(poses_path(folder), ec);
}

Scene load_llff_scene(const std::string& folder, const LoadOptions& options) {
  const LlffIndex index = index_llff(folder, options);
  Scene scene;
  scene.path = folder;
  scene.format = SceneFormat::Llff;
  scene.near_plane = index.near_plane;
  scene.far_plane = index.far_plane;
  scene.background = detail::resolve_background(options, SceneFormat::Llff);
  detail::downscaled_intrinsics(index.full[0], options.downscale, "scene '" + folder + "'");  // fail early
  for (const char* split : {"train", "test"}) {
    if (!detail::split_requested(options, split)) continue;
    std::vector<std::size_t> members;
    for (std::size_t i = 0; i < index.files.size(); ++i)
      if (is_test_index(i) == (std::string(split) == "test")) members.push_back(i);
    std::vector<std::size_t> all = std::move(members);
    members.clear();
    for (std::size_t k : detail::views_kept(options, all.size())) members.push_back(all[k]);
    std::vector<View>& views = scene.split(split);
    views.resize(members.size());
    const std::string reference_name = view_name(index, 0);
    detail::parallel_for(members.size(), options.threads, [&](std::size_t k) {
      const std::size_t i = members[k];
      const Image image = read_image(index.files[i]);
      views[k] = detail::make_view(view_name(index, i), index.cameras[i].camera_to_world, index.full[i], image,
                                   scene.background, options.downscale, reference_name);
    });
  }
  return scene;
}

SceneSummary inspect_llff_scene(const std::string& folder, const LoadOptions& options) {
  const LlffIndex index = index_llff(folder, options);
  SceneSummary summary;
  summary.path = folder;
  summary.format = SceneFormat::Llff;
  summary.downscale = options.downscale;
  summary.near_plane = index.near_plane;
  summary.far_plane = index.far_plane;
  summary.background = detail::resolve_background(options, SceneFormat::Llff);
  summary.image_channels = index.reference.channels;
  summary.image_folder = index.image_folder_name;
  std::vector<std::array<float, 16>> poses;
  for (std::size_t i = 0; i < index.files.size(); ++i) {
    const ImageHeader header = read_image_header(index.files[i]);
    detail::require_same_size(view_name(index, i), header.width, header.height, view_name(index, 0),
                              index.reference.width, index.reference.height);
    poses.push_back(index.cameras[i].camera_to_world);
  }
  for (const char* split : {"train", "val", "test"}) {
    SplitSummary out;
    out.name = split;
    for (std::size_t i = 0; i < index.files.size(); ++i) {
      const bool member =
          std::string(split) == "test" ? is_test_index(i) : std::string(split) == "train" && !is_test_index(i);
      if (!member) continue;
      if (out.views == 0)
        out.intrinsics = detail::downscaled_intrinsics(index.full[i], options.downscale, "scene '" + folder + "'");
      ++out.views;
    }
    out.present = out.views > 0;
    summary.splits.push_back(out);
  }
  summary.camera_bounds = detail::bounds_of_centers(poses);
  return summary;
}

}  // namespace nerfcl

// Tiny NeRF .npz loader: validates the three arrays (images, poses, focal) against each other and
// slices images into views; the first 100 are train, the rest test.
#include "nerfcl/data/tiny_npz_loader.h"

#include <cfloat>
#include <cmath>

#include "loader_common.h"
#include "nerfcl/data/image_ops.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {

struct TinyIndex {
  std::size_t count = 0;
  int height = 0, width = 0;
  double focal = 0;
  std::vector<std::array<float, 16>> poses;
};

// Checks the images shape (from its header alone) and reads poses and focal in full (they are small).
TinyIndex index_tiny(const NpzArchive& archive, const std::string& path, const std::vector<std::size_t>& image_shape,
                     char image_kind, int image_item_size, const std::string& image_descr) {
  TinyIndex index;
  if (image_shape.size() != 4 || image_shape[3] != 3)
    throw Error("npz '" + path + "': 'images' has shape " + npy_shape_string(image_shape) + ", expected (N, H, W, 3)");
  if (!(image_kind == 'f' && (image_item_size == 4 || image_item_size == 8)))
    throw Error("npz '" + path + "': 'images' has dtype '" + image_descr + "'; float32 expected");
  if (image_shape[1] < 1 || image_shape[2] < 1 ||
      static_cast<double>(image_shape[1]) * static_cast<double>(image_shape[2]) > static_cast<double>(kMaxImagePixels))
    throw Error("npz '" + path + "': 'images' has an invalid image size " + std::to_string(image_shape[2]) + "x" +
                std::to_string(image_shape[1]));
  if (image_shape[0] > 1000000) throw Error("npz '" + path + "': 'images' holds an implausible number of images");
  index.count = image_shape[0];
  index.height = static_cast<int>(image_shape[1]);
  index.width = static_cast<int>(image_shape[2]);
  tiny_train_count(static_cast<int>(index.count));  // needs >= 2 images

  const NpyArray poses = archive.array("poses");
  if (poses.shape.size() != 3 || poses.shape[1] != 4 || poses.shape[2] != 4)
    throw Error("npz '" + path + "': 'poses' has shape " + poses.shape_string() + ", expected (N, 4, 4)");
  if (poses.shape[0] != index.count)
    throw Error("npz '" + path + "': 'poses' holds " + std::to_string(poses.shape[0]) + " poses but 'images' holds " +
                std::to_string(index.count) + " images");
  const std::vector<double> pose_values = npy_to_double(poses, "npz '" + path + "': 'poses'");
  for (std::size_t n = 0; n < index.count; ++n) {
    std::array<float, 16> pose{};
    for (int k = 0; k < 16; ++k) {
      const double v = pose_values[n * 16 + static_cast<std::size_t>(k)];
      if (!std::isfinite(v) || std::fabs(v) > FLT_MAX)
        throw Error("npz '" + path + "': pose " + std::to_string(n) + " has a non-finite entry");
      pose[static_cast<std::size_t>(k)] = static_cast<float>(v);
    }
    validate_camera_to_world(pose, "images[" + std::to_string(n) + "]' of '" + path);
    index.poses.push_back(pose);
  }

  const NpyArray focal = archive.array("focal");
  if (focal.element_count() != 1 || focal.shape.size() > 1)
    throw Error("npz '" + path + "': 'focal' has shape " + focal.shape_string() + ", expected a scalar");
  index.focal = npy_to_double(focal, "npz '" + path + "': 'focal'")[0];
  if (!(std::isfinite(index.focal) && index.focal > 0.0 && index.focal < FLT_MAX))
    throw Error("npz '" + path + "': focal " + std::to_string(index.focal) + " must be positive and finite");
  return index;
}

std::string view_name(std::size_t i) { return "images[" + std::to_string(i) + "]"; }

}  // namespace

int tiny_train_count(int image_count) {
  if (image_count < 2)
    throw Error("a Tiny NeRF npz needs at least 2 images (train and test), got " + std::to_string(image_count));
  return image_count > kTinyTrainViews ? kTinyTrainViews : image_count - 1;
}

Scene load_tiny_npz_archive(const NpzArchive& archive, const std::string& path, const LoadOptions& options) {
  validate_load_options(options);
  const NpyArray images = archive.array("images");
  const TinyIndex index = index_tiny(archive, path, images.shape, images.kind, images.item_size, images.descr);
  const std::vector<float> pixels = npy_to_float(images, "npz '" + path + "': 'images'");
  Scene scene;
  scene.path = path;
  scene.format = SceneFormat::TinyNpz;
  scene.near_plane = kTinyNear;
  scene.far_plane = kTinyFar;
  scene.background = detail::resolve_background(options, SceneFormat::TinyNpz);  // RGB data: not used
  const Intrinsics full = detail::centered_intrinsics(index.width, index.height, index.focal);
  detail::downscaled_intrinsics(full, options.downscale, "npz '" + path + "'");
  const std::size_t train = static_cast<std::size_t>(tiny_train_count(static_cast<int>(index.count)));
  const std::size_t per_image = static_cast<std::size_t>(index.width) * index.height * 3;
  for (const char* split : {"train", "test"}) {
    if (!detail::split_requested(options, split)) continue;
    const bool is_train = std::string(split) == "train";
    const std::size_t first = is_train ? 0 : train;
    const std::size_t available = is_train ? train : index.count - train;
    const std::vector<std::size_t> kept = detail::views_kept(options, available);
    std::vector<View>& views = scene.split(split);
    views.resize(kept.size());
    detail::parallel_for(kept.size(), options.threads, [&](std::size_t k) {
      const std::size_t i = first + kept[k];
      Image image;
      image.width = index.width;
      image.height = index.height;
      image.channels = 3;
      image.data.assign(pixels.begin() + static_cast<std::ptrdiff_t>(i * per_image),
                        pixels.begin() + static_cast<std::ptrdiff_t>((i + 1) * per_image));
      views[k] = detail::make_view(view_name(i), index.poses[i], full, image, scene.background, options.downscale,
                                   view_name(0));
    });
  }
  return scene;
}

Scene load_tiny_npz_scene(const std::string& path, const LoadOptions& options) {
  return load_tiny_npz_archive(NpzArchive::open_file(path), path, options);
}

SceneSummary inspect_tiny_npz_scene(const std::string& path, const LoadOptions& options) {
  const NpzArchive archive = NpzArchive::open_file(path);
  const NpyHeader images = archive.header("images");
  const TinyIndex index = index_tiny(archive, path, images.shape, images.kind, images.item_size, images.descr);
  SceneSummary summary;
  summary.path = path;
  summary.format = SceneFormat::TinyNpz;
  summary.downscale = options.downscale;
  summary.near_plane = kTinyNear;
  summary.far_plane = kTinyFar;
  summary.background = detail::resolve_background(options, SceneFormat::TinyNpz);
  summary.image_channels = 3;
  const Intrinsics intrinsics = detail::downscaled_intrinsics(
      detail::centered_intrinsics(index.width, index.height, index.focal), options.downscale, "npz '" + path + "'");
  const int train = tiny_train_count(static_cast<int>(index.count));
  summary.splits = {SplitSummary{"train", true, train, intrinsics}, SplitSummary{"val", false, 0, {}},
                    SplitSummary{"test", true, static_cast<int>(index.count) - train, intrinsics}};
  summary.camera_bounds = detail::bounds_of_centers(index.poses);
  return summary;
}

}  // namespace nerfcl

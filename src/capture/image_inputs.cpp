// Capture photos in, staged and downscaled (see image_inputs.h).
#include "nerfcl/capture/image_inputs.h"

#include <algorithm>
#include <cctype>
#include <filesystem>

#include "../data/loader_common.h"
#include "nerfcl/data/image_ops.h"
#include "nerfcl/train/checkpoint.h"
#include "nerfcl/util/error.h"

namespace nerfcl {
namespace {
namespace fs = std::filesystem;

std::string lower_extension(const std::string& name) {
  std::string ext = fs::path(name).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

constexpr int kJpegQuality = 95;  // downscaled copies of JPEG photos: visually lossless at this level

void make_folder(const std::string& folder) {
  std::error_code ec;
  fs::create_directories(folder, ec);
  if (ec) throw Error("cannot create '" + folder + "': " + ec.message());
}

}  // namespace

bool is_capture_image_name(const std::string& name) {
  const std::string ext = lower_extension(name);
  return ext == ".jpg" || ext == ".jpeg" || ext == ".png";
}

std::vector<std::string> list_capture_images(const std::string& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw Error("the image folder '" + folder + "' does not exist");
  std::vector<std::string> names;
  for (const fs::directory_entry& entry : fs::directory_iterator(folder, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.empty() || name[0] == '.' || entry.is_directory(ec)) continue;
    if (!is_capture_image_name(name))
      throw Error("'" + entry.path().string() + "' is not an image (photos are .jpg, .jpeg or .png): move it out of " +
                  folder);
    names.push_back(name);
  }
  if (ec) throw Error("cannot list the image folder '" + folder + "': " + ec.message());
  std::sort(names.begin(), names.end());
  if (static_cast<int>(names.size()) < kMinCaptureImages)
    throw Error("'" + folder + "' holds " + std::to_string(names.size()) + " photos; a capture needs at least " +
                std::to_string(kMinCaptureImages) + " (a few dozen, overlapping, for a good one)");
  return names;
}

ImageHeader check_capture_images(const std::string& folder, const std::vector<std::string>& names, int threads) {
  std::vector<ImageHeader> sizes(names.size());
  detail::parallel_for(names.size(), threads, [&](std::size_t i) {
    const std::string path = (fs::path(folder) / names[i]).string();
    try {
      const Image image = read_image(path);
      sizes[i] = {image.width, image.height, image.channels};
    } catch (const Error& error) {
      throw Error("'" + path + "' is not an image nerfcl can read: " + error.what());
    }
  });
  for (std::size_t i = 1; i < names.size(); ++i)
    if (sizes[i].width != sizes[0].width || sizes[i].height != sizes[0].height)
      throw Error("the photos differ in size: '" + names[i] + "' is " + std::to_string(sizes[i].width) + "x" +
                  std::to_string(sizes[i].height) + ", '" + names[0] + "' " + std::to_string(sizes[0].width) + "x" +
                  std::to_string(sizes[0].height) + " (one camera, one size)");
  return sizes[0];
}

int factor_for_max_size(int width, int height, int max_size) {
  const int side = std::max(width, height);
  if (max_size <= 0 || side <= max_size) return 1;
  return (side + max_size - 1) / max_size;  // ceil(side / max_size): the smallest K with side / K <= max_size
}

Image crop_and_downscale(const Image& image, int factor, const std::string& what) {
  require(factor >= 1, what + ": downscale factor must be at least 1");
  const int width = image.width / factor * factor, height = image.height / factor * factor;
  require(width > 0 && height > 0, what + ": " + std::to_string(image.width) + "x" + std::to_string(image.height) +
                                       " is smaller than the downscale factor " + std::to_string(factor));
  if (width == image.width && height == image.height) return downscale_box(image, factor, what);
  Image cropped;
  cropped.width = width;
  cropped.height = height;
  cropped.channels = image.channels;
  const std::size_t row = static_cast<std::size_t>(width) * image.channels;
  cropped.data.resize(row * height);
  for (int y = 0; y < height; ++y)
    std::copy_n(
        image.data.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(y) * image.width * image.channels),
        row, cropped.data.begin() + static_cast<std::ptrdiff_t>(y * row));
  return downscale_box(cropped, factor, what);
}

void write_capture_image(const std::string& path, const Image& image) {
  const std::string ext = lower_extension(path);
  require(ext == ".jpg" || ext == ".jpeg" || ext == ".png",
          "cannot write '" + path + "': photos are written as .jpg, .jpeg or .png");
  write_file_atomic(path, encode_image(image, ext == ".png" ? "png" : "jpg", kJpegQuality));
}

void stage_capture_images(const std::string& folder, const std::vector<std::string>& names,
                          const std::string& out_folder, int factor, int threads) {
  make_folder(out_folder);
  detail::parallel_for(names.size(), threads, [&](std::size_t i) {
    const std::string from = (fs::path(folder) / names[i]).string(), to = (fs::path(out_folder) / names[i]).string();
    if (factor == 1) {
      const std::vector<std::uint8_t> bytes = detail::read_file_bytes(from, "photo");
      write_file_atomic(to, std::string(bytes.begin(), bytes.end()));
    } else {
      write_capture_image(to, crop_and_downscale(read_image(from), factor, from));
    }
  });
}

std::vector<std::string> write_downscaled_copies(const std::string& scene, const std::vector<std::string>& names,
                                                 int levels, int threads) {
  std::vector<std::string> folders;
  for (int level = 1; level <= levels; ++level) {
    const std::string folder = "images_" + std::to_string(1 << level);
    make_folder((fs::path(scene) / folder).string());
    folders.push_back(folder);
  }
  // Each photo decoded once; every level is cropped and downscaled from the full image.
  detail::parallel_for(names.size(), threads, [&](std::size_t i) {
    const std::string from = (fs::path(scene) / "images" / names[i]).string();
    const Image image = read_image(from);
    for (int level = 1; level <= levels; ++level)
      write_capture_image((fs::path(scene) / folders[level - 1] / names[i]).string(),
                          crop_and_downscale(image, 1 << level, from));
  });
  return folders;
}

}  // namespace nerfcl
